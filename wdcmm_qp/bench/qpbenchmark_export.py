"""The benchmark's problem sets as a `qpbenchmark <https://github.com/qpsolvers/qpbenchmark>`_ test set.

Importing this module imports qpbenchmark (an optional dependency: ``pip install qpbenchmark``
or the ``test`` extra); nothing else in wdcmm_qp does. :class:`WdcmmQpSets` yields every problem of
every saved set (``<out>/sets/*.npz``, checksums verified) as a ``qpbenchmark.Problem`` named
``<set>-<variant>_<index>``, with qpbenchmark's own settings and tolerances (default,
high/mid/low accuracy). :func:`write_test_set_file` writes the small ``.py`` file that the
qpbenchmark command line loads::

    wdcmm-qp bench --quick --out out/bench --export-qpbenchmark
    qpbenchmark out/bench/qpbenchmark/wdcmm_qp_sets.py --results-path out/bench/qpbenchmark/results.csv \
        run --solver daqp --settings high_accuracy --author NAME
"""

from __future__ import annotations

import os
from collections.abc import Iterator
from pathlib import Path

import qpbenchmark

from ..errors import ConfigError
from ..infra.files import atomic_write_text
from .problem_set import load_set


class WdcmmQpSets(qpbenchmark.TestSet):
    """Every problem of the saved sets in ``sets_dir`` (default: ``$WDCMM_QP_SETS_DIR`` or
    ``out/bench/sets``); ``names``: only these set files (``<set>-<variant>`` stems)."""

    def __init__(self, sets_dir: str | Path | None = None, names: list[str] | None = None) -> None:
        d = sets_dir or os.environ.get("WDCMM_QP_SETS_DIR") or "out/bench/sets"
        self.sets_dir = Path(d)
        files = sorted(self.sets_dir.glob("*.npz"))
        if names is not None:
            files = [f for f in files if f.stem in names]
        if not files:
            raise ConfigError(f"no saved problem sets in {str(self.sets_dir)!r}; run `wdcmm-qp bench` first",
                              name="sets_dir", value=str(self.sets_dir))
        self.files = files
        super().__init__()

    @property
    def title(self) -> str:
        return "WDCMM control-step QPs (paper eq. (4), circle and V tasks)"

    @property
    def description(self) -> str:
        return ("Dense 8-variable QPs min 1/2 x^T H x + f^T x (box bounds for the limited sets) met at every "
                "control step of a wheeled mobile manipulator under the WDCMM law; cond(H) ~ 1e5 for Scheme 2.")

    @property
    def sparse_only(self) -> bool:
        return False

    def __iter__(self) -> Iterator[qpbenchmark.Problem]:
        for f in self.files:
            ps = load_set(f)
            for i in range(len(ps)):
                p = ps.problem(i)
                yield qpbenchmark.Problem(p.H, p.f, None, None, None, None, p.lb, p.ub, name=f"{f.stem}_{i:05d}")


TEMPLATE = '''"""qpbenchmark test set of the wdcmm-qp benchmark sets in {sets_dir!r} (written by wdcmm-qp bench)."""

from wdcmm_qp.bench.qpbenchmark_export import WdcmmQpSets as _Base


class WdcmmQpSets(_Base):
    def __init__(self):
        super().__init__(sets_dir={sets_dir!r})
'''


def write_test_set_file(out: str | Path) -> Path:
    """Write ``<out>/qpbenchmark/wdcmm_qp_sets.py`` (class ``WdcmmQpSets``, as qpbenchmark expects)."""
    out = Path(out)
    sets_dir = (out / "sets").resolve()
    path = out / "qpbenchmark" / "wdcmm_qp_sets.py"
    return atomic_write_text(path, TEMPLATE.format(sets_dir=str(sets_dir)))
