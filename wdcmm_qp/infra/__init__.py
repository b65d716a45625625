"""Shared infrastructure, one place each, used by the core and the applications alike.

* :mod:`.files`: output directories, atomic file writing, and the one JSON encoding of results
  (numpy arrays and scalars, paths, non-finite floats);
* :mod:`.parallel`: the process pool (one start method, justified there) and an in-process
  stand-in with the same interface;
* :mod:`.jobs`: jobs handed to worker processes by rank, optionally to a given worker;
* :mod:`.numbers`: how numbers are written in reports and tables;
* :mod:`.progress`: a progress bar (tqdm, on stderr) over a batch of jobs on a pool;
* :mod:`.lazy`: a package's public names imported on first use;
* :mod:`.suggest`: the closest known name to a misspelt one ("did you mean"), and constructors whose
  unknown keywords are a ConfigError.

Imports only :mod:`wdcmm_qp.errors`, the standard library, numpy and tqdm; nothing here knows about
robots, laws or the paper.
"""
