"""One BLAS thread for the identification's small linear algebra.

The fits multiply matrices of a few thousand to a few ten thousand rows by a few columns
(normal equations of the cross-validation folds, least squares on the shape grids). With
numpy's OpenBLAS on two threads, on a machine shared with other jobs, single calls of such a
product took up to 1.4 s instead of 6 ms (the second thread waits for a core; measured on the
2-core development machine at load 5), and identify on a 67 901-row log spent 70 s there.
:func:`one_thread` holds OpenBLAS at one thread inside a block and restores the count after.
It acts on the OpenBLAS that numpy's wheels bundle (``scipy_openblas``) and is a no-op for any
other BLAS (MKL, Accelerate, a system OpenBLAS: their own settings apply). Results move at
rounding level only (3.7e-14 relative at most on that log's params).
"""

from __future__ import annotations

import contextlib
import ctypes
import functools
import glob
import os

_LIB: list = []


def _openblas():
    """``(get, set)`` of the bundled OpenBLAS's thread count, or None."""
    if not _LIB:
        found = None
        try:
            import numpy as np

            d = os.path.join(os.path.dirname(np.__file__), os.pardir, "numpy.libs")
            for path in sorted(glob.glob(os.path.join(d, "*openblas*"))):
                lib = ctypes.CDLL(path)
                for suffix in ("64_", ""):
                    get = getattr(lib, f"scipy_openblas_get_num_threads{suffix}", None)
                    set_ = getattr(lib, f"scipy_openblas_set_num_threads{suffix}", None)
                    if get is not None and set_ is not None:
                        get.restype = ctypes.c_int
                        set_.argtypes = [ctypes.c_int]
                        found = (get, set_)
                        break
                if found:
                    break
        except OSError:
            found = None
        _LIB.append(found)
    return _LIB[0]


@contextlib.contextmanager
def one_thread():
    """Inside the block numpy's bundled OpenBLAS runs on one thread (module docstring)."""
    lib = _openblas()
    if lib is None:
        yield
        return
    get, set_ = lib
    n = int(get())
    if n == 1:
        yield
        return
    set_(1)
    try:
        yield
    finally:
        set_(n)


def single_threaded(fn):
    """``fn`` run inside :func:`one_thread` (a decorator)."""

    @functools.wraps(fn)
    def wrapper(*args, **kwargs):
        with one_thread():
            return fn(*args, **kwargs)

    return wrapper
