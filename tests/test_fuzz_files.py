"""Fuzz: random formulation and robot files (wrong types, unknown keys and tables, bad encodings,
deep nesting). Each file is loaded and its law built and called once; the outcome must be a typed
error, or a law whose step is finite and inside its velocity limits. A file the rules below call
bad (written from the file format's documentation, not from the loader) must be refused.

Fast profile in the default suite; ``-m fuzz`` runs the long one (tests/fuzz_support.py).
"""

from __future__ import annotations

import math
import tomllib
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from fuzz_support import fail, profiles, require_finite, run_one, toml_text
from hypothesis import strategies as st

from wdcmm_qp import Kinematics, load_formulation, load_robot, make_law

ROBOT = load_robot("wmsdm")
KS = Kinematics(ROBOT).evaluate(np.r_[0.0, 0.0, 0.0, 0.3, -0.4, 0.5, 0.1, 0.6, -0.2])
Q0 = np.r_[0.0, 0.0, 0.3, -0.4, 0.5, 0.1, 0.6, -0.2]
R_PRIME = np.array([0.2, -0.1, 0.05])

# the documented file format (docs/formulations): laws and the tables each reads
LAWS = {"mvn": (), "gradient_projection": (), "wdcmm": (), "clipped": ("limits",),
        "qp": ("qp", "solver", "limits", "damper", "fallback", "certificate")}
OBJECTIVES = ("weighted", "tracking_first", "time_scaled")
POLICIES = ("raise", "clip", "zero")

numbers = st.one_of(st.floats(0, 50), st.floats(-5, 0, exclude_max=True), st.sampled_from([math.nan, math.inf, 0.0]),
                    st.integers(-3, 30), st.booleans())
junk = st.one_of(st.integers(-5, 5), st.text(max_size=5), st.booleans(), st.lists(st.integers(0, 3), max_size=3),
                 st.floats(allow_nan=True), st.dictionaries(st.text(max_size=3), st.integers(), max_size=2))


def _nonneg(v: Any) -> bool:
    return not isinstance(v, bool) and isinstance(v, (int, float)) and math.isfinite(v) and v >= 0


def _bad_formulation(doc: dict[str, Any]) -> str | None:
    """Why the formulation document breaks a documented rule, or None if no rule says so."""
    law = doc.get("law", "wdcmm")
    if not isinstance(law, str) or law not in LAWS:
        return f"unknown law {law!r}"
    for key in ("name", "description"):
        if key in doc and not isinstance(doc[key], str):
            return f"{key} is not a string"
    params = doc.get("parameters", {})
    if not isinstance(params, dict):
        return "[parameters] is not a table"
    for k, v in params.items():
        if k not in ("nu", "eta", "lambda_p", "Lambda"):
            return f"unknown parameter {k!r}"
        if k != "Lambda" and not _nonneg(v):
            return f"{k} = {v!r}"
        if k == "Lambda" and v != "arm" and not (isinstance(v, list) and len(v) == ROBOT.n_q
                                                 and all(_nonneg(x) for x in v)):
            return f"Lambda = {v!r}"
    for k, v in doc.items():
        if k in ("name", "description", "law", "parameters"):
            continue
        if k not in LAWS[law]:
            return f"table [{k}] not read by law {law!r}"
        if not isinstance(v, dict):
            return f"[{k}] is not a table"
    if law == "qp":
        s = doc.get("solver", {})
        if "name" not in s:
            return "no solver named"
        if set(s) - {"name", "warm_start", "settings"}:
            return "unknown [solver] key"
        if s["name"] not in ("daqp", "osqp", "proxqp", "quadprog"):
            return f"solver {s['name']!r}"
        if "warm_start" in s and not isinstance(s["warm_start"], bool):
            return "warm_start is not a boolean"
        if "settings" in s and not isinstance(s["settings"], dict):
            return "settings is not a table"
        fb = doc.get("fallback", {})
        if set(fb) - {"policy"} or ("policy" in fb and fb["policy"] not in POLICIES):
            return f"[fallback] {fb!r}"
        obj = doc.get("qp", {}).get("objective", "weighted")
        if obj not in OBJECTIVES:
            return f"objective {obj!r}"
    return None


@st.composite
def formulation_docs(draw: Any) -> dict[str, Any]:
    """A valid-looking document of a random law, then 0-3 random mutations (wrong types, unknown
    keys and tables, bad values)."""
    law = draw(st.sampled_from([*LAWS, "qp", "qp", "clipped"]))
    doc: dict[str, Any] = {"law": law}
    if draw(st.booleans()):
        doc["name"] = draw(st.text(max_size=8))
    if draw(st.booleans()):
        doc["parameters"] = {"nu": draw(st.floats(0, 12)), "eta": draw(st.sampled_from([0.0, 1e-3, 0.01, 1.0]))}
    if law == "qp":
        doc["solver"] = {"name": draw(st.sampled_from(["daqp", "daqp", "osqp", "proxqp"]))}
    for t in LAWS[law]:
        if draw(st.booleans()):
            doc.setdefault(t, {}).update(draw(_table(t, valid=True)))
    for _ in range(draw(st.integers(0, 3))):
        kind = draw(st.sampled_from(["law", "name", "param", "Lambda", "table", "foreign", "content"]))
        if kind == "law":
            doc["law"] = draw(st.one_of(st.sampled_from(["qpp", "closed", *LAWS]), junk))
        elif kind == "name":
            doc["name"] = draw(junk)
        elif kind == "param":
            doc.setdefault("parameters", {})
            if isinstance(doc["parameters"], dict):
                doc["parameters"][draw(st.sampled_from(["nu", "eta", "lambda_p", "mu", "Nu"]))] = draw(numbers)
            if not draw(st.integers(0, 5)):
                doc["parameters"] = draw(junk)
        elif kind == "Lambda":
            doc.setdefault("parameters", {})
            if isinstance(doc["parameters"], dict):
                doc["parameters"]["Lambda"] = draw(st.one_of(st.just("arm"), st.lists(numbers, min_size=7, max_size=9),
                                                             junk))
        elif kind == "table":
            t = draw(st.sampled_from(sorted({t for ts in LAWS.values() for t in ts})))
            doc[t] = draw(_table(t, valid=False)) if draw(st.integers(0, 5)) else draw(junk)
        elif kind == "foreign":
            doc[draw(st.sampled_from(["limitz", "solvr", "param"]))] = draw(st.one_of(_table("x", valid=False), junk))
        elif doc.get(kind_t := draw(st.sampled_from(["solver", "limits", "fallback", "qp", "damper"]))) is not None \
                and isinstance(doc[kind_t], dict):
            doc[kind_t].update(draw(_table(kind_t, valid=False)))
    return doc


def _table(name: str, *, valid: bool) -> st.SearchStrategy:
    """Random content of table ``name``: documented keys with good values (``valid``), or with
    any values and unknown keys."""
    speeds = st.floats(0.05, 10)
    good: dict[str, dict[str, st.SearchStrategy]] = {
        "solver": {"warm_start": st.booleans(), "settings": st.just({})},
        "limits": {"wheel_velocity": speeds, "joint_velocity": st.one_of(speeds, st.just("urdf")),
                   "acceleration": st.floats(0.5, 20), "initial_velocity": st.sampled_from(["zero", "free"]),
                   "joint_position": st.just({"gain": 5.0, "lower": "urdf", "upper": "urdf"})},
        "fallback": {"policy": st.sampled_from(POLICIES)},
        "qp": {"objective": st.sampled_from(OBJECTIVES)},
        "damper": {"floor": st.floats(0, 0.9), "gain": st.floats(0.1, 5)},
        "certificate": {},
    }
    anything = {
        "solver": {"name": st.sampled_from(["daqp", "osqp", "nope", 5]),
                   "warm_start": st.one_of(st.integers(0, 2), junk),
                   "settings": st.one_of(st.just({"max_iter": 50}), st.just({"bogus": 1}), junk), "extra": junk},
        "limits": {"wheel_velocity": st.one_of(st.floats(-1, 0), st.just(math.nan), junk),
                   "joint_velocity": st.one_of(st.floats(-1, 0), junk), "acceleration": junk,
                   "joint_position": junk, "initial_velocity": st.sampled_from(["bogus", 3]), "speed": junk},
        "fallback": {"policy": st.one_of(st.just("bogus"), junk), "extra": junk},
        "qp": {"objective": st.one_of(st.just("lexicographic"), junk), "extra": junk},
        "damper": {"floor": st.one_of(st.floats(1, 5), junk), "gain": st.one_of(st.floats(-1, 0), junk), "flor": junk},
        "certificate": {"stationarity_tol": st.one_of(st.floats(0, 1), junk), "tol": junk},
    }
    fields = (good if valid else anything).get(name, {"x": junk, "y": junk})
    if not fields:
        return st.just({})
    return st.lists(st.sampled_from(sorted(fields)), max_size=3, unique=True).flatmap(
        lambda keys: st.fixed_dictionaries({k: fields[k] for k in keys}))


def _step(law: Any) -> np.ndarray | None:
    """The law's step at a fixed state (None for a time-scaled law, stepped with a path tangent: the
    controller fuzz covers it)."""
    if getattr(law, "time_scaled", False):
        return None
    if hasattr(law, "bind"):
        law.bind(dt=0.01)
    return law(KS, R_PRIME, q=Q0, qdot_prev=None)


def _within_limits(target: str, qdot: np.ndarray | None, doc: dict[str, Any]) -> None:
    if qdot is None:
        return
    qdot = require_finite(target, "qdot", qdot)
    lim = doc.get("limits", {}) if doc.get("law") in ("qp", "clipped") else {}
    for key, sl in (("wheel_velocity", slice(0, 2)), ("joint_velocity", slice(2, None))):
        v = lim.get(key)
        if _nonneg(v) and np.max(np.abs(qdot[sl])) > v + 1e-7:
            fail(target, "wrong_success", f"|qdot| = {np.abs(qdot[sl]).max():.6g} > {key} = {v}")


def _parsed(raw: bytes) -> dict[str, Any]:
    """The TOML document in ``raw`` (a truncated file can still be one), or {} if it is none."""
    try:
        return tomllib.loads(raw.decode("utf-8"))
    except (UnicodeDecodeError, tomllib.TOMLDecodeError, RecursionError):
        return {}


@profiles(fast=60, long=3000)
def test_random_formulation_files(data: Any) -> None:
    """A random formulation file: a typed error, or a law whose step is finite and within its limits."""
    doc = data.draw(formulation_docs())
    text = toml_text(doc)
    mode = data.draw(st.sampled_from(["text"] * 6 + ["bad_utf8", "truncated", "binary", "deep"]))
    bad = _bad_formulation(doc)
    if mode == "bad_utf8":
        raw, bad = b"\xff\xfe" + text.encode(), "not UTF-8"
    elif mode == "truncated":
        raw, bad = text.encode()[: data.draw(st.integers(0, len(text)))], None
    elif mode == "binary":
        raw, bad = data.draw(st.binary(min_size=1, max_size=64)), None
    elif mode == "deep":
        depth = data.draw(st.integers(100, 6000))
        raw, bad = ("law = " + "[" * depth + "]" * depth + "\n").encode(), "over-nested"
    else:
        raw = text.encode()
    path = _scratch("formulation.toml")
    path.write_bytes(raw)

    def build_and_step() -> Any:
        form = load_formulation(str(path))
        return _step(make_law(form, ROBOT.n_q, robot=ROBOT))

    written = doc if mode == "text" else _parsed(raw)  # the limits the file that was written states

    run_one("formulation files", build_and_step, lambda qdot: _within_limits("formulation files", qdot, written),
            bad=bad if mode in ("text", "bad_utf8", "deep") else None)


test_formulation_files_fast, test_formulation_files_long = test_random_formulation_files
del test_random_formulation_files

URDF = str(ROBOT.urdf_path)


def _bad_robot(doc: dict[str, Any]) -> str | None:
    known = {"name", "description", "urdf", "base_frame", "ee_frame", "platform"}
    if set(doc) - known:
        return f"unknown keys {sorted(set(doc) - known)}"
    for k in ("name", "description", "urdf", "base_frame", "ee_frame"):
        if k in doc and not isinstance(doc[k], str):
            return f"{k} is not a string"
    if "urdf" not in doc or doc["urdf"] != URDF:
        return "no usable urdf"
    links = {"base_link", "link1", "link2", "link3", "link4", "link5", "link6", "ee_link"}
    if doc.get("base_frame") not in links or doc.get("ee_frame") not in links:
        return "a frame the URDF does not have"
    pl = doc.get("platform", {})
    if not isinstance(pl, dict) or set(pl) - {"wheel_radius", "half_axle", "offset"}:
        return f"[platform] {pl!r}"
    for k in ("wheel_radius", "half_axle"):
        if k in pl and not (_nonneg(pl[k]) and pl[k] > 0):
            return f"{k} = {pl[k]!r}"
    if "offset" in pl and (isinstance(pl["offset"], bool) or not isinstance(pl["offset"], (int, float))
                           or not math.isfinite(pl["offset"])):
        return f"offset = {pl['offset']!r}"
    return None


@st.composite
def robot_docs(draw: Any) -> dict[str, Any]:
    """The shipped robot's document, then 0-3 random mutations."""
    doc: dict[str, Any] = {"urdf": URDF, "base_frame": "base_link", "ee_frame": "ee_link"}
    if draw(st.booleans()):
        doc["platform"] = {"wheel_radius": draw(st.floats(0.05, 0.5)), "half_axle": 0.32, "offset": 0.1}
    for _ in range(draw(st.integers(0, 3))):
        kind = draw(st.sampled_from(["urdf", "frame", "name", "platform", "unknown", "drop"]))
        if kind == "urdf":
            doc["urdf"] = draw(st.one_of(st.sampled_from(["missing.urdf", "/nonexistent/x.urdf", ""]), junk))
        elif kind == "frame":
            doc[draw(st.sampled_from(["base_frame", "ee_frame"]))] = draw(
                st.one_of(st.sampled_from(["link3", "link1", "world", "tool0", ""]), junk))
        elif kind == "name":
            doc["name"] = draw(st.one_of(st.text(max_size=6), junk))
        elif kind == "platform":
            pl = doc.get("platform") if isinstance(doc.get("platform"), dict) else {}
            pl[draw(st.sampled_from(["wheel_radius", "half_axle", "offset", "radius"]))] = draw(
                st.one_of(st.floats(-1, 1), st.floats(0.01, 1), junk))
            doc["platform"] = pl if draw(st.integers(0, 7)) else draw(junk)
        elif kind == "unknown":
            doc[draw(st.sampled_from(["ee_fram", "mass", "urdff"]))] = draw(junk)
        else:
            doc.pop(draw(st.sampled_from(["urdf", "base_frame", "ee_frame"])), None)
    return doc


@profiles(fast=40, long=2000)
def test_random_robot_files(data: Any) -> None:
    """A random robot file: a typed error, or a robot with positive wheel radius and axle."""
    doc = data.draw(robot_docs())
    mode = data.draw(st.sampled_from(["text"] * 8 + ["bad_utf8", "binary"]))
    bad = _bad_robot(doc)
    raw = toml_text(doc).encode()
    if mode == "bad_utf8":
        raw, bad = b"\xff" + raw, "not UTF-8"
    elif mode == "binary":
        raw, bad = data.draw(st.binary(min_size=1, max_size=64)), None
    path = _scratch("robot.toml")
    path.write_bytes(raw)

    def check(robot: Any) -> None:
        pl = robot.platform
        if not (pl.wheel_radius > 0 and pl.half_axle > 0 and math.isfinite(pl.offset)) or robot.n_arm < 1:
            fail("robot files", "wrong_success", f"robot {robot!r}")

    run_one("robot files", lambda: load_robot(str(path)), check, bad=bad if mode != "binary" else None)


test_robot_files_fast, test_robot_files_long = test_random_robot_files
del test_random_robot_files

_SCRATCH: list[Path] = []


def _scratch(name: str) -> Path:
    if not _SCRATCH:
        import tempfile

        _SCRATCH.append(Path(tempfile.mkdtemp(prefix="wdcmm-fuzz-")))
    return _SCRATCH[0] / name


@pytest.fixture(scope="module", autouse=True)
def _cleanup() -> Any:
    yield
    import shutil

    for d in _SCRATCH:
        shutil.rmtree(d, ignore_errors=True)
