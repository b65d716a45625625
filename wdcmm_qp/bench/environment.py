"""What the benchmark ran on: CPU, core and thread counts, BLAS, library versions, date."""

from __future__ import annotations

import datetime as _dt
import importlib.metadata as md
import os
import platform
import sys
from typing import Any

#: distributions whose versions are recorded (solver libraries and the numeric stack)
PACKAGES = ("numpy", "scipy", "casadi", "pin", "qpsolvers", "daqp", "proxsuite", "osqp", "quadprog", "clarabel",
            "piqp", "cvxopt", "ecos", "highspy", "qpalm", "scs", "qpbenchmark", "threadpoolctl")


def cpu_model() -> str:
    try:
        with open("/proc/cpuinfo") as fh:
            for line in fh:
                if line.lower().startswith("model name"):
                    return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or platform.machine()


def blas_info() -> dict[str, Any]:
    """threadpoolctl's view of the loaded BLAS/OpenMP pools if installed, else numpy's build config."""
    out: dict[str, Any] = {}
    try:
        from threadpoolctl import threadpool_info

        out["threadpools"] = [{k: v for k, v in d.items() if k in ("internal_api", "version", "num_threads",
                                                                     "threading_layer", "architecture", "prefix")}
                              for d in threadpool_info()]
    except ImportError:
        out["threadpools"] = "threadpoolctl not installed"
    try:
        import numpy as np

        cfg = np.show_config(mode="dicts")  # numpy >= 1.26
        deps = cfg.get("Build Dependencies", {}) if isinstance(cfg, dict) else {}
        out["numpy_blas"] = {k: {kk: deps[k].get(kk) for kk in ("name", "version")} for k in ("blas", "lapack")
                             if k in deps}
    except Exception as exc:  # pragma: no cover - old numpy
        out["numpy_blas"] = f"unavailable: {exc}"
    return out


def versions() -> dict[str, str]:
    out = {}
    for p in PACKAGES:
        try:
            out[p] = md.version(p)
        except md.PackageNotFoundError:
            continue
    try:
        out["wdcmm-qp"] = md.version("wdcmm-qp")
    except md.PackageNotFoundError:  # pragma: no cover
        pass
    return out


def environment() -> dict[str, Any]:
    return {
        "date": _dt.datetime.now(_dt.UTC).isoformat(timespec="seconds"),
        "cpu": cpu_model(), "cores": os.cpu_count(),
        "affinity": len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else None,
        "python": sys.version.split()[0], "platform": platform.platform(),
        "thread_env": {k: os.environ.get(k) for k in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS")
                       if os.environ.get(k) is not None},
        "blas": blas_info(), "versions": versions(),
    }
