"""Call a CasADi function in place through its buffer interface (no per-call allocation).

The inputs and outputs are numpy arrays owned by the :class:`Buffered` object (dense,
column-major as CasADi stores them); fill :attr:`inputs`, call :meth:`eval`, read :attr:`outputs`.
``FunctionBuffer.set_arg`` / ``set_res`` are used in their two-argument form (the form with a
size argument crashes in CasADi 3.8).
"""

from __future__ import annotations

from typing import Any

import casadi as ca
import numpy as np

from ..errors import ConfigError


def input_error(exc: Exception, *, sizes: dict[str, int], **values: Any) -> ConfigError:
    """The :class:`ConfigError` of a step input that does not fit its buffer (``exc``: what numpy
    said), naming the first input of the wrong size or kind."""
    for name, v in values.items():
        if v is None:
            continue
        try:
            a = np.asarray(v, dtype=float)
        except (ValueError, TypeError):
            return ConfigError(f"step input {name} must be numbers, got {v!r}", name=name, value=v)
        if a.size != sizes[name]:
            return ConfigError(f"step input {name} must have {sizes[name]} entries, got shape {a.shape}",
                               name=name, value=v)
    return ConfigError(f"a step input does not fit: {exc}", name="input", value=None)


class Buffered:
    """In-place evaluation of ``f`` (any number of dense inputs and outputs).

    Attributes:
        inputs: one float array per input, of ``f.nnz_in(i)`` entries.
        outputs: one float array per output, of ``f.nnz_out(i)`` entries.
    """

    def __init__(self, f: ca.Function) -> None:
        self.f = f
        for i in range(f.n_in()):
            if not f.sparsity_in(i).is_dense():
                raise ValueError(f"input {i} of {f.name()} is sparse")
        self.inputs = [np.zeros(f.nnz_in(i)) for i in range(f.n_in())]
        self.outputs = [np.zeros(f.nnz_out(i)) for i in range(f.n_out())]
        self._buf, self.eval = f.buffer()
        for i, a in enumerate(self.inputs):
            self._buf.set_arg(i, memoryview(a))  # type: ignore[arg-type, call-arg]
        for i, a in enumerate(self.outputs):
            self._buf.set_res(i, memoryview(a))  # type: ignore[arg-type, call-arg]

    def __call__(self, *args: np.ndarray) -> list[np.ndarray]:
        """Copy ``args`` into the inputs, evaluate, return the output arrays (not copies)."""
        for a, x in zip(self.inputs, args, strict=True):
            a[:] = np.ravel(x, order="F")
        self.eval()
        return self.outputs
