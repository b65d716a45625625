"""The record of one simulation and how it is written to disk (``<run>.npz`` + ``<run>.json``)."""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from .errors import NonFiniteMetrics, OutputError
from .infra.files import atomic_path, atomic_write_text, ensure_out_dir, json_text, plain_name
from .infra.inputs import read_input_text
from .infra.manifest import check_target
from .metrics import compute_metrics, nonfinite_metrics

__all__ = ["SimulationResult", "ensure_out_dir"]


@dataclass
class SimulationResult:
    """Arrays recorded at every step t_k (N rows) and the parameters that produced them.

    Attributes:
        t: (N,) time [s].
        q: (N, 2+n) wheel angles and arm joints [rad].
        pose: (N, 3) platform pose x_C [m], y_C [m], phi [rad].
        qdot: (N, 2+n) the law's output at the recorded state [rad/s].
        r: (N, 3) end-effector position g(p) [m].
        r_d: (N, 3) desired position [m].
        w: (N,) det(J J^T).
        w_arm: (N,) det(J_arm J_arm^T).
        compute_time: (N,) wall time of the law (kinematics + resolution) at the recorded state [s].
        extra: further per-step arrays (solver status, timings, ...; ``qddot`` (N, 2+n) [rad/s^2] for
            acceleration-level runs), same first dimension.
        params: everything that produced the run (JSON-ready).
        events: counters (fallbacks used, ...) and the error that stopped the run, if any.
    """

    t: np.ndarray
    q: np.ndarray
    pose: np.ndarray
    qdot: np.ndarray
    r: np.ndarray
    r_d: np.ndarray
    w: np.ndarray
    w_arm: np.ndarray
    compute_time: np.ndarray
    extra: dict[str, np.ndarray] = field(default_factory=dict)
    params: dict[str, Any] = field(default_factory=dict)
    events: dict[str, Any] = field(default_factory=dict)

    @property
    def position_error(self) -> np.ndarray:
        """|r_d - r| per step [m]."""
        return np.linalg.norm(self.r_d - self.r, axis=1)

    @property
    def nonfinite(self) -> list[str]:
        """The metrics of :func:`~wdcmm_qp.metrics.compute_metrics` that are not finite (empty for a sound run)."""
        with np.errstate(all="ignore"):
            return nonfinite_metrics(compute_metrics(self.t, self.qdot, self.r, self.r_d, self.w, self.w_arm))

    @property
    def complete(self) -> bool:
        """True if the run reached the task's end with finite metrics."""
        return "error" not in self.events and not self.nonfinite

    def checked(self) -> SimulationResult:
        """This result, if its metrics are finite.

        Raises:
            NonFiniteMetrics: (a :class:`~wdcmm_qp.errors.SimulationError`) a metric is NaN or
                infinite (samples so large that a difference or a square overflows, e.g. positions
                of 1e300 m); ``err.result`` is this result, its events holding the error.
        """
        bad = self.nonfinite
        if bad and "error" not in self.events:
            t_end = float(self.t[-1]) if len(self.t) else 0.0
            msg = (f"the run's metrics are not finite ({', '.join(bad[:4])}): its values left the range of "
                   "floating-point numbers")
            self.events["error"] = msg
            raise NonFiniteMetrics(msg, result=self, step=max(0, len(self.t) - 1), time=t_end)
        return self

    @property
    def metrics(self) -> dict[str, Any]:
        """The run metrics (see :mod:`wdcmm_qp.metrics`), plus the law's compute time [us]."""
        with np.errstate(all="ignore"):
            m = compute_metrics(self.t, self.qdot, self.r, self.r_d, self.w, self.w_arm)
        if len(self.compute_time):
            ct = self.compute_time * 1e6
            m["law_time_median_us"] = float(np.median(ct))
            m["law_time_p95_us"] = float(np.percentile(ct, 95))
        for key in ("build_time", "setup_time", "solve_time"):  # NaN where not measured (compiled QP loop)
            if key in self.extra and len(self.extra[key]) and not np.isnan(self.extra[key]).all():
                v = self.extra[key] * 1e6
                m[f"{key}_median_us"] = float(np.nanmedian(v))
                m[f"{key}_p95_us"] = float(np.nanpercentile(v, 95))
        if "bound_violation" in self.extra and len(self.extra["bound_violation"]):
            m["max_bound_violation"] = float(np.nanmax(self.extra["bound_violation"]))
        if "qddot" in self.extra and len(self.extra["qddot"]):  # acceleration-level runs [rad/s^2]
            qdd = np.abs(self.extra["qddot"])
            m["max_abs_theta_ddot_rad_s2"] = float(qdd[:, 2:].max())
            m["max_abs_phi_ddot_rad_s2"] = float(qdd[:, :2].max())
        if "solver_success" in self.extra and len(self.extra["solver_success"]):
            m["solver_success_rate"] = float(np.nanmean(self.extra["solver_success"]))
        m["complete"] = self.complete
        m.update({k: v for k, v in self.events.items() if k != "error"})
        return m

    def arrays(self) -> dict[str, np.ndarray]:
        """All per-step arrays by name (the ``.npz`` content)."""
        d = {"t": self.t, "q": self.q, "pose": self.pose, "qdot": self.qdot, "r": self.r,
             "r_d": self.r_d, "w": self.w, "w_arm": self.w_arm, "compute_time": self.compute_time}
        d.update(self.extra)
        return d

    def save(self, out_dir: str | Path, name: str) -> tuple[Path, Path]:
        """Write ``<name>.npz`` (arrays) and ``<name>.json`` (params, version, metrics).

        ``name`` is a plain file name; existing files are replaced only if wdcmm-qp wrote them
        (:mod:`wdcmm_qp.infra.manifest`).

        Raises:
            ConfigError: ``name`` is not a plain file name.
            OutputError: the directory or files cannot be written, or a target is refused.
        """
        from .version import __version__

        plain_name(name, "run name")
        d = ensure_out_dir(out_dir)
        npz, js = d / f"{name}.npz", d / f"{name}.json"
        check_target(npz)
        check_target(js)  # both refused before either is written
        doc = {"name": name, "version": __version__, "params": self.params, "metrics": self.metrics,
               "events": self.events}
        try:
            with atomic_path(npz) as tmp, open(tmp, "wb") as fh:
                np.savez_compressed(fh, **self.arrays())  # type: ignore[arg-type]
            atomic_write_text(js, json_text(doc, indent=2))
        except OSError as exc:
            if isinstance(exc, OutputError):
                raise
            raise OutputError(f"cannot write run {name!r} to {str(d)!r}: {exc}") from exc
        return npz, js

    @classmethod
    def load(cls, npz_path: str | Path) -> SimulationResult:
        """Read a run written by :meth:`save` (the ``.json`` beside it is read if present).

        Raises:
            ValueError: the ``.json`` is not an object. ConfigError: it is not a readable regular file.
        """
        p = Path(npz_path)
        with np.load(p) as z:
            arr = {k: z[k] for k in z.files}
        js = p.with_suffix(".json")
        doc = json.loads(read_input_text(js, what="run JSON")) if js.exists() else {}
        if not isinstance(doc, dict):
            what = {list: "a list", str: "a string", type(None): "null"}.get(type(doc), type(doc).__name__)
            raise ValueError(f"{str(js)!r} holds {what}, not the JSON object of a run")
        base = ["t", "q", "pose", "qdot", "r", "r_d", "w", "w_arm", "compute_time"]
        t, q, pose, qdot, r, r_d, w, w_arm, ct = (arr.pop(k) for k in base)
        return cls(t, q, pose, qdot, r, r_d, w, w_arm, ct, extra=arr, params=doc.get("params", {}),
                   events=doc.get("events", {}))
