"""One control step of a compiled kernel called straight from C: no Python between the caller's
arrays and the kernel's generated function.

:class:`~wdcmm_qp.compiled_step.KernelEngine` fills a kernel's input buffers from numpy, calls
the kernel through CasADi's function buffer and copies the output row: a dozen numpy calls and
CasADi's own call path around the generated code, about half of a step's time when the step
runs between other Python code (a controller stepped interleaved with other controllers: their
code evicts ours from the caches between calls). :func:`direct_step` builds, once, a small CPython
extension (:data:`C_SOURCE`, compiled into the kernel cache beside the kernels, keyed by its
source, the Python and numpy versions, the compiler and the machine) whose ``Step.step`` does the
engine's whole step in C:

* each input a 1-D float64 array of the right length (any stride) is read in place; anything else
  (a list, another dtype or shape) is handed to the engine's Python conversion, which either names
  the bad input or calls ``step`` again with arrays;
* ``r' = rdot`` (``r_d`` None: ``lambda_p = 0`` and ``r_d = 0`` in the kernel's inputs, as the
  engine does) or the target ``(r_d, rdot_d)``;
* for a QP kernel, the previous velocity (None: zeros, with the first step's limit row ``lim0``);
* the kernel's generated function called in place (the pointers CasADi's ``Function.buffer``
  would pass, found with ``dlsym`` in the kernel's library), its flag (the row's last entry) set
  to NaN first;
* None where the kernel does not settle the step (a nonzero return, a nonzero flag, a non-finite q),
  else a new array holding the output row.

The result is the kernel's output to the bit (the same function on the same inputs).
Where the extension cannot be built (no compiler, no Python headers) the engine keeps its numpy
path to the kernel, with a one-line notice.
"""

from __future__ import annotations

import ctypes
import fcntl
import hashlib
import importlib.machinery
import importlib.util
import os
import platform
import subprocess
import sys
import sysconfig
import tempfile
import time
from pathlib import Path
from typing import Any

import numpy as np

from .kernels.cache import _say, cache_dir, compiler, notice

#: Name of the extension module (and of its ``PyInit_`` symbol).
MODULE = "wdcmm_direct_step"

C_SOURCE = r"""
#define PY_SSIZE_T_CLEAN
#include <Python.h>
#define NPY_NO_DEPRECATED_API NPY_1_7_API_VERSION
#include <numpy/arrayobject.h>
#include <math.h>
#include <string.h>

typedef long long kint;
typedef int (*kfun)(const double**, double**, kint*, double*, int);
enum { B_P, B_REF, B_PRM, B_LIM, B_LIM0, B_PREV, B_OUT, N_BUF };

typedef struct {
  PyObject_HEAD
  kfun fn;
  const double **arg; double **res; kint *iw; double *w;
  Py_ssize_t np_, nq, nout;
  int qp, free_start, rc;
  double lam;
  double *buf[N_BUF];
  PyObject *keep, *convert;
} Step;

static void step_dealloc(Step *s) {
  PyMem_Free(s->arg); PyMem_Free(s->res); PyMem_Free(s->iw); PyMem_Free(s->w);
  Py_XDECREF(s->keep); Py_XDECREF(s->convert);
  Py_TYPE(s)->tp_free((PyObject *)s);
}

/* 1 and (data, stride) for a 1-D float64 array of n entries, else 0. */
static int vec(PyObject *o, Py_ssize_t n, const char **d, Py_ssize_t *st) {
  if (!PyArray_Check(o)) return 0;
  PyArrayObject *a = (PyArrayObject *)o;
  if (PyArray_NDIM(a) != 1 || PyArray_TYPE(a) != NPY_DOUBLE || PyArray_DIM(a, 0) != n) return 0;
  if (!PyArray_ISALIGNED(a) || PyArray_ISBYTESWAPPED(a)) return 0;
  *d = PyArray_BYTES(a); *st = PyArray_STRIDE(a, 0);
  return 1;
}

static void put(double *dst, const char *src, Py_ssize_t st, Py_ssize_t n) {
  if (st == sizeof(double)) { memcpy(dst, src, n * sizeof(double)); return; }
  for (Py_ssize_t i = 0; i < n; ++i) dst[i] = *(const double *)(src + i * st);
}

static PyObject *step_step(Step *s, PyObject *const *args, Py_ssize_t nargs) {
  if (nargs != 5) { PyErr_SetString(PyExc_TypeError, "step takes (p, q, rdot, r_d, qdot_prev)"); return NULL; }
  const char *dp, *dq, *dv, *dr = NULL, *dprev = NULL; Py_ssize_t sp, sq, sv, sr = 0, sprev = 0;
  int fits = vec(args[0], s->np_, &dp, &sp) && vec(args[1], s->nq, &dq, &sq) && vec(args[2], 3, &dv, &sv)
             && (args[3] == Py_None || vec(args[3], 3, &dr, &sr))
             && (!s->qp || args[4] == Py_None || vec(args[4], s->nq, &dprev, &sprev));
  if (!fits) return PyObject_Vectorcall(s->convert, args, 5, NULL);
  double *p = s->buf[B_P], *ref = s->buf[B_REF], *out = s->buf[B_OUT];
  put(p, dp, sp, s->np_);
  if (dr == NULL) { s->buf[B_PRM][0] = 0.0; ref[0] = ref[1] = ref[2] = 0.0; }
  else { s->buf[B_PRM][0] = s->lam; put(ref, dr, sr, 3); }
  put(ref + 3, dv, sv, 3);
  if (s->qp) {
    s->arg[3] = s->buf[B_LIM];
    if (dprev != NULL) put(s->buf[B_PREV], dprev, sprev, s->nq);
    else {
      memset(s->buf[B_PREV], 0, s->nq * sizeof(double));
      if (s->free_start) s->arg[3] = s->buf[B_LIM0];
    }
  }
  out[s->nout - 1] = NAN;
  int rc = s->rc = s->fn(s->arg, s->res, s->iw, s->w, 0);
  double qq = 0.0;
  for (Py_ssize_t i = 0; i < s->nq; ++i) { double v = *(const double *)(dq + i * sq); qq += v * v; }
  if (rc != 0 || out[s->nout - 1] != 0.0 || !isfinite(qq)) Py_RETURN_NONE;
  npy_intp dim = s->nout;
  PyObject *r = PyArray_SimpleNew(1, &dim, NPY_DOUBLE);
  if (r != NULL) memcpy(PyArray_DATA((PyArrayObject *)r), out, s->nout * sizeof(double));
  return r;
}

static PyObject *step_ret(Step *s, PyObject *unused) { return PyLong_FromLong(s->rc); }

static PyMethodDef step_methods[] = {
  {"ret", (PyCFunction)step_ret, METH_NOARGS, "ret(): the last kernel call's return code"},
  {"step", (PyCFunction)(void (*)(void))step_step, METH_FASTCALL,
   "step(p, q, rdot, r_d, qdot_prev): the kernel's output row, or None"},
  {NULL, NULL, 0, NULL}
};

static PyTypeObject StepType = {PyVarObject_HEAD_INIT(NULL, 0)};

/* make(fn, sizes (arg, res, iw, w), buffers (p, ref, prm, lim, lim0, prev, out), qp, free_start, lam, convert) */
static PyObject *make(PyObject *self, PyObject *a) {
  unsigned long long fn; Py_ssize_t sa, sr, si, sw; PyObject *bufs, *convert; int qp, free_start; double lam;
  if (!PyArg_ParseTuple(a, "K(nnnn)O!ppdO", &fn, &sa, &sr, &si, &sw, &PyTuple_Type, &bufs, &qp, &free_start,
                        &lam, &convert)) return NULL;
  if (PyTuple_GET_SIZE(bufs) != N_BUF || sa < 5 || sr < 1) {
    PyErr_SetString(PyExc_ValueError, "bad buffers"); return NULL;
  }
  Step *s = (Step *)StepType.tp_alloc(&StepType, 0);  /* zeroed */
  if (s == NULL) return NULL;
  s->arg = PyMem_Calloc(sa, sizeof(double *)); s->res = PyMem_Calloc(sr, sizeof(double *));
  s->iw = PyMem_Calloc(si > 0 ? si : 1, sizeof(kint)); s->w = PyMem_Calloc(sw > 0 ? sw : 1, sizeof(double));
  s->keep = bufs; Py_INCREF(bufs); s->convert = convert; Py_INCREF(convert);
  if (!s->arg || !s->res || !s->iw || !s->w) { Py_DECREF(s); return PyErr_NoMemory(); }
  for (int i = 0; i < N_BUF; ++i) {
    PyObject *o = PyTuple_GET_ITEM(bufs, i);
    if (!PyArray_Check(o) || PyArray_TYPE((PyArrayObject *)o) != NPY_DOUBLE
        || !PyArray_IS_C_CONTIGUOUS((PyArrayObject *)o) || !PyArray_ISWRITEABLE((PyArrayObject *)o)) {
      PyErr_SetString(PyExc_ValueError, "buffers must be writable contiguous float64 arrays");
      Py_DECREF(s); return NULL;
    }
    s->buf[i] = (double *)PyArray_DATA((PyArrayObject *)o);
  }
  s->fn = (kfun)(uintptr_t)fn;
  s->np_ = PyArray_SIZE((PyArrayObject *)PyTuple_GET_ITEM(bufs, B_P));
  s->nq = PyArray_SIZE((PyArrayObject *)PyTuple_GET_ITEM(bufs, B_PREV));
  s->nout = PyArray_SIZE((PyArrayObject *)PyTuple_GET_ITEM(bufs, B_OUT));
  s->qp = qp; s->free_start = free_start; s->lam = lam;
  s->arg[0] = s->buf[B_P]; s->arg[1] = s->buf[B_REF]; s->arg[2] = s->buf[B_PRM];
  if (qp) { s->arg[3] = s->buf[B_LIM]; s->arg[4] = s->buf[B_PREV]; }
  s->res[0] = s->buf[B_OUT];
  return (PyObject *)s;
}

static PyMethodDef module_methods[] = {{"make", make, METH_VARARGS, "make a Step"}, {NULL, NULL, 0, NULL}};
static struct PyModuleDef module = {PyModuleDef_HEAD_INIT, "wdcmm_direct_step", NULL, -1, module_methods};

PyMODINIT_FUNC PyInit_wdcmm_direct_step(void) {
  import_array();
  StepType.tp_name = "wdcmm_direct_step.Step";
  StepType.tp_basicsize = sizeof(Step);
  StepType.tp_flags = Py_TPFLAGS_DEFAULT;
  StepType.tp_dealloc = (destructor)step_dealloc;
  StepType.tp_methods = step_methods;
  if (PyType_Ready(&StepType) < 0) return NULL;
  return PyModule_Create(&module);
}
"""

_MODULE: list[Any] = []  # the loaded extension, or None after a failed build (once a process)


def _key() -> str:
    doc = [C_SOURCE, sys.version, np.__version__, compiler(), platform.machine(),
           sysconfig.get_config_var("EXT_SUFFIX")]
    return hashlib.sha256(repr(doc).encode()).hexdigest()[:24]


def _build(lib: Path) -> None:
    """Compile :data:`C_SOURCE` into ``lib`` (through a temporary file renamed into place)."""
    tmp = Path(tempfile.mkdtemp(prefix=f".{MODULE}_", dir=lib.parent))
    try:
        src = tmp / f"{MODULE}.c"
        src.write_text(C_SOURCE)
        so = tmp / lib.name
        cmd = [*compiler(), "-O2", "-fPIC", "-shared", f"-I{sysconfig.get_paths()['include']}",
               f"-I{np.get_include()}", str(src), "-o", str(so)]
        proc = subprocess.run(cmd, capture_output=True, text=True, timeout=120)
        if proc.returncode != 0:
            raise OSError((proc.stderr or proc.stdout).strip().splitlines()[:1] or ["compiler failed"])
        os.replace(so, lib)
    finally:
        for f in tmp.iterdir():
            f.unlink()
        tmp.rmdir()


def _library(d: Path) -> Path:
    """The extension's library in the directory d, built there (under a lock) if absent."""
    stem = f"{MODULE}_{_key()}"
    lib = d / f"{stem}{sysconfig.get_config_var('EXT_SUFFIX') or '.so'}"
    if not lib.is_file():
        d.mkdir(parents=True, exist_ok=True)
        with (d / f"{stem}.lock").open("a") as lock:
            fcntl.flock(lock, fcntl.LOCK_EX)
            if not lib.is_file():
                t0 = time.perf_counter()
                _build(lib)
                _say(f"compiled the direct step call to C in {time.perf_counter() - t0:.1f} s, cached in "
                     f"{str(d)!r} (once: later runs load it from there)")
    return lib


def extension() -> Any:
    """The extension module (built into the kernel cache on first use), or None with a one-line
    notice where it cannot be built or loaded."""
    if _MODULE:
        return _MODULE[0]
    mod = None
    try:
        try:
            lib = _library(cache_dir())
        except PermissionError:  # an unwritable cache: a private directory, as the kernels do
            lib = _library(Path(tempfile.mkdtemp(prefix=f"{MODULE}_")))
        spec = importlib.util.spec_from_file_location(MODULE, lib,
                                                      loader=importlib.machinery.ExtensionFileLoader(MODULE, str(lib)))
        if spec is None or spec.loader is None:
            raise ImportError(f"cannot load {lib}")
        mod = importlib.util.module_from_spec(spec)
        spec.loader.exec_module(mod)
    except (OSError, ImportError, subprocess.SubprocessError) as exc:
        notice(f"wdcmm-qp: the direct step call could not be built ({exc}); compiled steps are called through "
               "CasADi (same results, slower)", once="direct-step")
        mod = None
    _MODULE.append(mod)
    return mod


def direct_step(kernel: Any, buffers: tuple[np.ndarray, ...], *, qp: bool, free_start: bool, lam: float,
                convert: Any) -> Any:
    """A ``Step`` object of the extension for the loaded ``kernel`` (a compiled
    :class:`~wdcmm_qp.kernels.cache.Kernel`), or None (module docstring).

    ``buffers = (p, ref, prm, lim, lim0, prev, out)``: the kernel's input and output arrays (for a
    ``law`` kernel, ``lim``, ``lim0`` and ``prev`` are unused placeholders; ``prev`` gives n_q);
    ``lam``: lambda_p [1/s]; ``convert(p, q, rdot, r_d, qdot_prev)``: called for inputs that are not
    1-D float64 arrays of the right length.
    """
    if not getattr(kernel, "compiled", False) or kernel.library is None:
        return None
    mod = extension()
    if mod is None:
        return None
    f = kernel.function
    try:
        fn = ctypes.cast(getattr(ctypes.CDLL(str(kernel.library)), kernel.name), ctypes.c_void_p).value
    except (OSError, AttributeError):
        return None
    if not fn:
        return None
    return mod.make(fn, (f.sz_arg(), f.sz_res(), f.sz_iw(), f.sz_w()), buffers, qp, free_start, lam, convert)
