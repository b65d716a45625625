"""Formulations: the scheme variants of paper eq. (2)/(4), as declarative TOML files.

A formulation names a *law* and its parameters. The shipped ones live in the repository's
``formulations/`` folder (installed as the package ``wdcmm_qp.formulations``) and are loaded by
name (``"wdcmm"``) or by path (``"my/variant.toml"``). File layout::

    name = "wdcmm"
    description = "Scheme 2 of the paper (Table I)"
    law = "wdcmm"                # mvn | gradient_projection | wdcmm | qp | clipped | acc_wdcmm | acc_qp | mpc
    [parameters]
    nu = 6.0                     # null-space gain nu of eq. (2)/(4) [-]
    eta = 0.01                   # damping coefficient eta of eq. (3)/(4) [-]
    lambda_p = 20.0              # position feedback gain lambda_p of eq. (4) [1/s]
    Lambda = "arm"               # diag of Lambda: "arm" = diag(0, 0, 1, ..., 1), "limits" = 1 / the
                                 # [limits] velocity limits [s/rad], or a list

Tables other than ``[parameters]`` (``[solver]``, ``[limits]``, ``[fallback]``) are kept in
:attr:`Formulation.tables` for the layers that use them (the QP layer). The acceleration-level
laws (``acc_wdcmm``, ``acc_qp``) take their gains from ``[acceleration]`` and no ``lambda_p``;
their tables are validated on loading (:mod:`wdcmm_qp.acc_spec`). The predictive law
(``mpc``) reads ``[mpc]`` and ``[limits]`` (:mod:`wdcmm_qp.mpc_spec`).
"""

from __future__ import annotations

import math
import tomllib
from dataclasses import dataclass, field, replace
from importlib import resources
from pathlib import Path
from typing import Any

import numpy as np

from .errors import ConfigError
from .infra.suggest import closest, did_you_mean, unknown_name

LAWS = ("mvn", "gradient_projection", "wdcmm", "qp", "clipped", "acc_wdcmm", "acc_qp", "mpc")
#: The acceleration-level laws (:mod:`wdcmm_qp.acceleration`).
ACCELERATION_LAWS = ("acc_wdcmm", "acc_qp")
#: The names of ``[parameters]`` (paper eq. (4), Table I); the one list every entry point checks against.
PARAMETERS = ("nu", "eta", "lambda_p", "Lambda")
#: Those of an acceleration-level law (its task feedback gains are ``[acceleration]`` kp, kv).
ACCELERATION_PARAMETERS = ("nu", "eta", "Lambda")
#: The tables each law reads; any other table is an error (a misspelt ``[limitz]`` never runs silently).
LAW_TABLES = {
    "mvn": (), "gradient_projection": (), "wdcmm": (), "clipped": ("limits",),
    "qp": ("qp", "solver", "limits", "damper", "fallback", "certificate"),
    "acc_wdcmm": ("acceleration",), "acc_qp": ("acceleration", "solver", "limits", "fallback", "certificate"),
    "mpc": ("mpc", "limits"),
}

#: Keys of a table that must be tables themselves.
SUBTABLES = {"solver": ("settings",)}


def _check_tables(law: str, tables: Any) -> None:
    """Every table is one the law reads, and a table (closest valid name in the message)."""
    if not isinstance(tables, dict):
        raise ConfigError(f"tables must be a mapping, got {tables!r}", name="tables", value=tables)
    allowed = LAW_TABLES.get(law, ())
    for key, value in tables.items():
        if key not in allowed:
            every = sorted({t for ts in LAW_TABLES.values() for t in ts})
            close = closest(key, every)
            hint = f"; did you mean [{close}]?" if close in allowed else ""
            why = (f"law {law!r} reads {['[' + t + ']' for t in allowed]}" if allowed
                   else f"law {law!r} reads no table")
            raise ConfigError(f"formulation table or key {key!r} is not used: {why}{hint}", name=str(key),
                              value=value)
        if not isinstance(value, dict):
            raise ConfigError(f"[{key}] must be a table, got {value!r}", name=str(key), value=value)
        for sub in SUBTABLES.get(key, ()):
            if sub in value and not isinstance(value[sub], dict):
                raise ConfigError(f"[{key}] {sub} must be a table, got {value[sub]!r}", name=f"{key}.{sub}",
                                  value=value[sub])


def formulations_dir() -> Path:
    """Folder of the shipped formulation files (installed package, or the source tree's ``formulations/``)."""
    try:
        return Path(str(resources.files("wdcmm_qp.formulations")))
    except ModuleNotFoundError:  # imported from a source checkout that was not installed
        return Path(__file__).resolve().parent.parent / "formulations"


def available_formulations() -> list[str]:
    """Names of the shipped formulations."""
    return sorted(f.stem for f in formulations_dir().glob("*.toml"))


def _nonneg(name: str, value: Any) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value) or value < 0:
        raise ConfigError(f"{name} must be a finite number >= 0, got {value!r}", name=name, value=value)
    return float(value)


#: Named diagonals of Lambda: "arm" = diag(0, 0, 1, ..., 1) (the paper's), "limits" = each coordinate's
#: 1 / its velocity limit [s/rad] from the formulation's own [limits] table (damping by capacity).
LAMBDA_NAMES = ("arm", "limits")


def capacity_Lambda(limits: Any, n_q: int | None, name: str = "") -> np.ndarray:
    """diag(Lambda) = 1 / velocity limit per coordinate [s/rad]: ``[limits] wheel_velocity`` for the two
    wheels, ``joint_velocity`` for the n joints (each a number or a list); ``n_q = None`` checks the
    numbers only and returns an empty array.

    Raises:
        ConfigError: no [limits] table, a velocity limit missing or not numbers > 0 ("urdf" included:
            give the numbers), or a list of the wrong length.
    """
    what = f"formulation {name!r}: " if name else ""
    table = limits if isinstance(limits, dict) else {}
    parts = []
    for key, size in (("wheel_velocity", 2), ("joint_velocity", None if n_q is None else n_q - 2)):
        v = table.get(key)
        vals = [v] if isinstance(v, (int, float)) and not isinstance(v, bool) else v
        ok = isinstance(vals, (list, tuple)) and len(vals) > 0 and all(
            isinstance(x, (int, float)) and not isinstance(x, bool) and math.isfinite(x) and x > 0 for x in vals)
        if not ok:
            raise ConfigError(f"{what}Lambda = 'limits' weights each coordinate by 1 / its velocity limit: give "
                              f"[limits] {key} as a number or a list of numbers > 0 [rad/s], got {v!r}",
                              name="Lambda", value=v)
        assert isinstance(vals, (list, tuple))
        if size is not None and len(vals) not in (1, size):
            raise ConfigError(f"{what}[limits] {key} has {len(vals)} entries, expected {size}", name="Lambda",
                              value=list(vals))
        parts.append(np.full(size, float(vals[0])) if size is not None and len(vals) == 1 else
                     np.array(vals, dtype=float))
    return 1.0 / np.concatenate(parts) if n_q is not None else np.zeros(0)


@dataclass(frozen=True)
class Formulation:
    """A redundancy-resolution scheme and its parameters (paper eq. (2)/(4), Table I).

    Attributes:
        name: label.
        law: ``mvn`` (J^+ r'), ``gradient_projection`` (eq. (2)), ``wdcmm`` (eq. (4), closed form),
            ``qp`` (eq. (4) as a QP, with optional limits), ``clipped`` (eq. (4) clipped to the limits),
            the acceleration-level ``acc_wdcmm`` / ``acc_qp`` (formulations/acc_derivation.md), or
            the predictive ``mpc`` (formulations/mpc_derivation.md).
        nu: null-space gain nu [-].
        eta: damping coefficient eta [-] (0 gives Scheme 1).
        lambda_p: position feedback gain lambda_p [1/s].
        Lambda: diagonal of the weighted damping matrix Lambda, ``"arm"`` for diag(0, 0, 1, ..., 1), or
            ``"limits"`` for 1 / each coordinate's velocity limit (:func:`capacity_Lambda`).
        description: free text.
        tables: the other TOML tables (``solver``, ``limits``, ``fallback``), uninterpreted here.
        source: file it was loaded from, if any.
    """

    name: str
    law: str = "wdcmm"
    nu: float = 6.0
    eta: float = 0.01
    lambda_p: float = 20.0
    Lambda: str | tuple[float, ...] = "arm"
    description: str = ""
    tables: dict[str, Any] = field(default_factory=dict)
    source: str | None = None

    def __post_init__(self) -> None:
        if self.law not in LAWS:
            raise ConfigError(f"unknown law {self.law!r}; known laws: {list(LAWS)}", name="law", value=self.law)
        _check_tables(self.law, self.tables)
        for k in ("nu", "eta", "lambda_p"):
            object.__setattr__(self, k, _nonneg(k, getattr(self, k)))
        if not isinstance(self.name, str) or not isinstance(self.description, str):
            bad = self.name if not isinstance(self.name, str) else self.description
            raise ConfigError(f"formulation name and description must be strings, got {bad!r}", name="name",
                              value=bad)
        if isinstance(self.Lambda, str):
            if self.Lambda not in LAMBDA_NAMES:
                raise ConfigError(f"Lambda must be one of {list(LAMBDA_NAMES)} or a list of numbers, got "
                                  f"{self.Lambda!r}", name="Lambda", value=self.Lambda)
            if self.Lambda == "limits":
                capacity_Lambda(self.tables.get("limits"), None, self.name)
        elif isinstance(self.Lambda, (list, tuple, np.ndarray)):
            vals = tuple(_nonneg("Lambda entry", v) for v in self.Lambda)
            object.__setattr__(self, "Lambda", vals)
        else:
            raise ConfigError(f"Lambda must be 'arm' or a list of numbers, got {self.Lambda!r}", name="Lambda",
                              value=self.Lambda)
        if self.law in ACCELERATION_LAWS:
            from .acc_spec import check_formulation

            check_formulation(self)
        elif self.law == "mpc":
            from .mpc_spec import check_formulation as check_mpc

            check_mpc(self)

    def Lambda_diag(self, n_q: int) -> np.ndarray:
        """diag(Lambda) for 2 + n = ``n_q`` coordinates.

        Raises:
            ConfigError: an explicit Lambda of the wrong length.
        """
        if self.Lambda == "limits":
            return capacity_Lambda(self.tables.get("limits"), n_q, self.name)
        if isinstance(self.Lambda, str):
            return np.r_[0.0, 0.0, np.ones(n_q - 2)]
        if len(self.Lambda) != n_q:
            raise ConfigError(f"Lambda has {len(self.Lambda)} entries but the robot has 2+n = {n_q} "
                              "coordinates", name="Lambda", value=list(self.Lambda))
        return np.array(self.Lambda, dtype=float)

    def with_params(self, **kw: Any) -> Formulation:
        """A copy with some of ``nu``, ``eta``, ``lambda_p``, ``Lambda`` (and other fields) replaced, validated again.

        Raises:
            ConfigError: an unknown field (the closest known name suggested) or a bad value.
        """
        fields = set(self.__dataclass_fields__)
        for key in kw:
            if key not in fields:
                raise ConfigError(f"unknown formulation parameter {key!r}{did_you_mean(key, fields)}; known: "
                                  f"{list(PARAMETERS)}", name=str(key), value=kw[key])
        return replace(self, **kw)

    def to_dict(self) -> dict[str, Any]:
        """Everything that defines the formulation, JSON-ready."""
        return {
            "name": self.name, "law": self.law, "nu": self.nu, "eta": self.eta,
            "lambda_p": self.lambda_p,
            "Lambda": self.Lambda if isinstance(self.Lambda, str) else list(self.Lambda),
            "description": self.description, "tables": self.tables, "source": self.source,
        }


def load_formulation(name_or_path: str | Path | Formulation) -> Formulation:
    """Load a formulation by shipped name (``"mvn"``, ``"scheme1"``, ``"wdcmm"``, ...) or TOML path.

    Raises:
        ConfigError: unknown name, unreadable, malformed or empty file, bad parameter value.
    """
    if isinstance(name_or_path, Formulation):
        return name_or_path
    s = str(name_or_path)
    path = Path(s)
    if not (s.endswith(".toml") or path.is_file()):
        path = formulations_dir() / f"{s}.toml"
        if not path.is_file():
            raise unknown_name("formulation", s, available_formulations(), listed="shipped",
                               where="wdcmm_qp.available_formulations()", tail=", or give a .toml path")
    from .infra.inputs import read_input_text

    text = read_input_text(path, what="formulation file")
    try:
        data = tomllib.loads(text)
    except (tomllib.TOMLDecodeError, RecursionError) as exc:
        raise ConfigError(f"formulation file {str(path)!r} is not valid TOML: {exc}",
                          name="formulation", value=s) from None
    if not data:
        raise ConfigError(f"formulation file {str(path)!r} is empty: give at least law = \"...\"",
                          name="formulation", value=s)
    params = data.pop("parameters", {})
    if not isinstance(params, dict):
        raise ConfigError(f"formulation {str(path)!r}: [parameters] must be a table, got {params!r}",
                          name="parameters", value=params)
    name, law, description = data.pop("name", path.stem), data.pop("law", "wdcmm"), data.pop("description", "")
    for key, v in (("name", name), ("law", law), ("description", description)):
        if not isinstance(v, str):
            raise ConfigError(f"formulation {str(path)!r}: {key} must be a string, got {v!r}", name=key, value=v)
    known = ACCELERATION_PARAMETERS if law in ACCELERATION_LAWS else PARAMETERS
    unknown = sorted(set(params) - set(known))
    if unknown:
        hint = " (the acceleration-level feedback gains are [acceleration] kp, kv)" if law in ACCELERATION_LAWS else ""
        raise ConfigError(f"formulation {str(path)!r}: unknown parameters {unknown}{did_you_mean(unknown[0], known)}; "
                          f"known: {list(known)}{hint}", name="parameters", value=unknown)
    tables = {k: v for k, v in data.items()}
    return Formulation(name=name, law=law, description=description, tables=tables,
                       source=str(path), **params)
