"""One control step of a closed-form law as one compiled call: kinematics + paper eq. (4).

``CompiledClosedForm(robot, formulation).step(p, r_d, rdot_d)`` returns qdot [rad/s] at the state
p = [x_C, y_C, phi, theta] for the desired position r_d [m] and velocity rdot_d [m/s], with
``r' = rdot_d + lambda_p (r_d - g(p))``; :attr:`position`, :attr:`w`, :attr:`w_arm` then hold g(p),
det(J J^T) and det(J_arm J_arm^T) of the same call. At a degenerate state of the partitioned
eq. (4) (wheel columns parallel) the step is recomputed by the SVD law of :mod:`wdcmm_qp.laws`
and :attr:`fallbacks` counts it.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from ..formulation import Formulation, load_formulation
from ..kinematics import Kinematics
from ..laws import ClosedFormLaw
from ..robot import Robot, load_robot
from .buffer import Buffered, input_error
from .closed_form import structure
from .functions import law_kernel


class CompiledClosedForm:
    """A closed-form formulation's control step through its compiled kernel (see module docstring).

    Args:
        robot: robot or shipped name.
        formulation: formulation, shipped name or path.
        cache: kernel cache directory (default: :func:`wdcmm_qp.kernels.cache.cache_dir`).

    Raises:
        ConfigError: not a closed-form formulation, or more than two undamped coordinates.
    """

    def __init__(self, robot: Robot | str = "wmsdm", formulation: Formulation | str = "wdcmm", *,
                 cache: str | Path | None = None) -> None:
        self.robot = load_robot(robot) if isinstance(robot, str) else robot
        self.formulation = load_formulation(formulation)
        self.n_q = self.robot.n_q
        free, law_prm = structure(self.formulation, self.n_q)
        self.kernel = law_kernel(self.robot, free, cache=cache)
        self._call = Buffered(self.kernel.function)
        self._p, self._ref, prm = self._call.inputs
        prm[:] = np.r_[self.formulation.lambda_p, law_prm]
        self._out = self._call.outputs[0]
        self._eval = self._call.eval
        self._qdot = self._out[5:5 + self.n_q]
        self.fallbacks = 0
        self._svd: tuple[Kinematics, ClosedFormLaw] | None = None

    @property
    def compiled(self) -> bool:
        """True when the kernel runs generated C (False: CasADi graph fallback)."""
        return self.kernel.compiled

    def step(self, p: np.ndarray, r_d: np.ndarray, rdot_d: np.ndarray) -> np.ndarray:
        """qdot [rad/s] of one control step (a new array).

        Raises:
            ConfigError: an input of the wrong size or not numbers.
        """
        try:
            self._p[:] = p
            self._ref[:3] = r_d
            self._ref[3:] = rdot_d
        except (ValueError, TypeError) as exc:
            raise input_error(exc, p=p, r_d=r_d, rdot_d=rdot_d,
                              sizes={"p": self._p.size, "r_d": 3, "rdot_d": 3}) from None
        self._eval()
        if self._out[-1] != 0.0:
            return self._svd_step(np.asarray(p, dtype=float))
        return self._qdot.copy()

    @property
    def position(self) -> np.ndarray:
        """g(p) of the last step [m]."""
        return self._out[:3].copy()

    @property
    def w(self) -> float:
        return float(self._out[3])

    @property
    def w_arm(self) -> float:
        return float(self._out[4])

    def _svd_step(self, p: np.ndarray) -> np.ndarray:
        if self._svd is None:
            self._svd = (Kinematics(self.robot), ClosedFormLaw(self.formulation, self.n_q))
        kin, law = self._svd
        self.fallbacks += 1
        ks = kin.evaluate(p)
        rp = self._ref[3:] + self.formulation.lambda_p * (self._ref[:3] - ks.position)
        return law(ks, rp)
