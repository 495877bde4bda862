"""One BLAS thread while the pipeline runs: OpenBLAS's own threads cost more wall time than they save here.

numpy and scipy ship OpenBLAS builds that start one thread per core and keep
them spinning between calls. The pipeline's BLAS work is many small products
and solves (the decode's L-BFGS corrections and the sparse LU's dense blocks):
on the 2-core machine ``make bench`` runs on, the warm run took 1.575 s of wall
time and 2.31 s of CPU with the libraries' thread pools, and 1.078 s and 1.11 s
with one thread (``OPENBLAS_NUM_THREADS=1``; ``scripts/bench.py --only
end_to_end``, evaluation population, quiet machine), the fresh process 2.313 s
and 1.926 s.

An environment variable is read only when the library loads, which has
happened long before an add-on runs (Blender imports numpy at start-up), so
:func:`one_blas_thread` sets the count through OpenBLAS's documented
``openblas_set_num_threads`` in every OpenBLAS already loaded into the process
(numpy's and scipy's, whatever their symbol prefix or suffix), and puts the
previous count back afterwards. Where no OpenBLAS is found (another BLAS, or a
platform where the loaded libraries cannot be listed) it does nothing.
"""
from __future__ import annotations

import contextlib
import ctypes
import pathlib
import sys
import threading

#: How the OpenBLAS builds numpy and scipy ship name their thread-count functions (plain, 64-bit-integer
#: suffix, and scipy-openblas's prefix), as (set, get) pairs.
SYMBOLS = tuple((f"{prefix}openblas_set_num_threads{suffix}", f"{prefix}openblas_get_num_threads{suffix}")
                for prefix in ("", "scipy_") for suffix in ("", "64_"))

_LOCK = threading.Lock()
_depth = 0
_saved: list = []


def loaded_openblas_paths(maps: str | None = None) -> list[str]:
    """Paths of the shared libraries with "openblas" in their name mapped into this process (Linux).

    Parameters
    ----------
    maps : str, optional
        The text of ``/proc/self/maps`` (read when not given; an empty list where it cannot be read).
    """
    if maps is None:
        if not sys.platform.startswith("linux"):
            return []
        try:
            maps = pathlib.Path("/proc/self/maps").read_text()
        except OSError:
            return []
    out = []
    for line in maps.splitlines():
        fields = line.split(maxsplit=5)  # address, perms, offset, device, inode[, path]
        if len(fields) == 6 and "openblas" in pathlib.Path(fields[5]).name.lower() and fields[5] not in out:
            out.append(fields[5])
    return out


def _controls() -> list:
    """(set, get) ctypes functions of every loaded OpenBLAS."""
    found = []
    for path in loaded_openblas_paths():
        try:
            lib = ctypes.CDLL(path)  # already loaded: the same library, its reference count raised
        except OSError:
            continue
        for set_name, get_name in SYMBOLS:
            setter, getter = getattr(lib, set_name, None), getattr(lib, get_name, None)
            if setter is not None and getter is not None:
                setter.argtypes, setter.restype, getter.restype = [ctypes.c_int], None, ctypes.c_int
                found.append((setter, getter))
                break
    return found


@contextlib.contextmanager
def one_blas_thread():
    """Run the block with every loaded OpenBLAS at one thread; the previous counts are put back after.

    Nested and concurrent uses (a Build and a batch capture in one process) keep one thread until the last one
    leaves.
    """
    global _depth
    with _LOCK:
        if _depth == 0:
            _saved[:] = [(setter, getter()) for setter, getter in _controls()]
            for setter, _ in _saved:
                setter(1)
        _depth += 1
    try:
        yield
    finally:
        with _LOCK:
            _depth -= 1
            if _depth == 0:
                for setter, count in _saved:
                    setter(count)
                _saved.clear()
