# SPDX-License-Identifier: GPL-3.0-or-later
"""The trackers' linear algebra on one thread.

Their systems are small (a few hundred unknowns at most), solved once or more per frame. On a
machine with few cores, OpenBLAS's worker threads (numpy's and scipy's, each bundled in its
wheel) spin against each other and against the video decoder: measured on 2 cores, a
320x240 test sequence took 18 s instead of 2 s. :func:`one_thread` sets both libraries to one
thread for the duration of a tracker call and restores their settings after it, so the rest
of the process (Blender's, say) keeps its own. Where no OpenBLAS is found (another BLAS, an
unknown layout) it does nothing.
"""

from __future__ import annotations

import contextlib
import ctypes
import glob
import importlib.util
import os
import threading

_SETTERS = (
    "openblas_set_num_threads64_",
    "openblas_set_num_threads",
    "scipy_openblas_set_num_threads64_",
    "scipy_openblas_set_num_threads",
)
_libs: list | None = None


def _find() -> list:
    """(set, get) pairs of the OpenBLAS libraries bundled with numpy and scipy."""
    out = []
    for mod in ("numpy", "scipy"):
        spec = importlib.util.find_spec(mod)
        if spec is None or not spec.origin:
            continue
        base = os.path.dirname(spec.origin)
        for pattern in (base + ".libs/*openblas*", base + "/.dylibs/*openblas*", base + ".libs/libscipy_openblas*"):
            for path in sorted(set(glob.glob(pattern))):
                try:
                    lib = ctypes.CDLL(path)
                except OSError:
                    continue
                for name in _SETTERS:
                    setter = getattr(lib, name, None)
                    getter = getattr(lib, name.replace("set_num", "get_num"), None)
                    if setter is not None and getter is not None:
                        setter.argtypes, setter.restype = [ctypes.c_int], None
                        getter.argtypes, getter.restype = [], ctypes.c_int
                        out.append((setter, getter))
                        break
    return out


_depth = threading.local()


@contextlib.contextmanager
def one_thread():
    """Within the block, numpy's and scipy's OpenBLAS run on one thread. Nested blocks (a
    tracker's frames inside a caller's loop that holds one) cost nothing."""
    global _libs
    if getattr(_depth, "n", 0):
        _depth.n += 1
        try:
            yield
        finally:
            _depth.n -= 1
        return
    if _libs is None:
        try:
            _libs = _find()
        except (OSError, ValueError, AttributeError):
            _libs = []
    saved = [(s, g()) for s, g in _libs]
    for s, n in saved:
        if n != 1:
            s(1)
    _depth.n = 1
    try:
        yield
    finally:
        _depth.n = 0
        for s, n in saved:
            if n != 1:
                s(n)
