"""Memory for the pipeline's large, short-lived arrays: no huge-page hint where the kernel stalls on it.

On Linux numpy marks every array of 4 MB or more with ``madvise(MADV_HUGEPAGE)``.
Where the kernel's transparent huge pages defragment on demand for such marked
memory (``/sys/kernel/mm/transparent_hugepage/defrag`` set to ``always``,
``madvise`` or ``defer+madvise``; ``madvise`` is a common distribution default),
the first touch of a marked page, when no huge page is free (a machine whose
memory is full of file cache), compacts memory synchronously before it returns
(numpy issue 31590, "Setting MADV_HUGEPAGE on heap allocations can adversely
affect the behavior of later allocations").

A capture's run touches a few hundred megabytes of new arrays in a new process
(the UV layout read from the cache, the matting system, the 2048² atlas), so a
user's first Build pays that stall on every one of them: on the 2-core machine
``make bench`` runs on, a fresh process spent 0.65–1.35 s of system time with
the hint and 0.27–0.50 s without (same captures, ``/usr/bin/time``), with no
difference in a warm process, which reuses memory it already has.
:func:`avoid_hugepage_stalls` turns the hint off there; the kernel still gives
huge pages where it has them free (``enabled`` = ``always``), without stalling.
"""
from __future__ import annotations

import importlib
import os
import pathlib
import sys

#: The kernel's setting of when it compacts memory to make a transparent huge page.
THP_DEFRAG = pathlib.Path("/sys/kernel/mm/transparent_hugepage/defrag")

#: ``defrag`` choices under which a fault in memory marked MADV_HUGEPAGE compacts memory synchronously.
STALLING_DEFRAG = ("always", "madvise", "defer+madvise")

#: The environment variable numpy reads for its huge-page hint; when set, it is the user's choice and is kept.
NUMPY_HUGEPAGE_ENV = "NUMPY_MADVISE_HUGEPAGE"


def selected_setting(text: str) -> str:
    """The chosen value of a kernel setting file such as ``always [madvise] never``: the bracketed one
    (the whole text, stripped, when nothing is bracketed)."""
    start, end = text.find("["), text.find("]")
    return text[start + 1:end].strip() if 0 <= start < end else text.strip()


def hugepage_hint_stalls(defrag_path: pathlib.Path = THP_DEFRAG) -> bool:
    """True when the kernel compacts memory synchronously for pages marked for huge pages (module docstring);
    False when it does not or when the setting cannot be read (not Linux, no transparent huge pages)."""
    try:
        text = pathlib.Path(defrag_path).read_text()
    except (OSError, UnicodeDecodeError):
        return False
    return selected_setting(text) in STALLING_DEFRAG


def _numpy_multiarray():
    """numpy's module holding its huge-page hint (``multiarray``; numpy 2 moved it), or None when it has none."""
    for name in ("numpy._core.multiarray", "numpy.core.multiarray"):
        try:
            module = importlib.import_module(name)
        except ImportError:
            continue
        if hasattr(module, "_set_madvise_hugepage") and hasattr(module, "_get_madvise_hugepage"):
            return module
    return None


def numpy_hugepage_hint() -> bool | None:
    """Whether numpy marks its large arrays for huge pages in this process (None: this numpy cannot say)."""
    module = _numpy_multiarray()
    return None if module is None else bool(module._get_madvise_hugepage())


def set_numpy_hugepage_hint(enabled: bool) -> None:
    """Turn numpy's huge-page hint on or off in this process (nothing when this numpy has none)."""
    module = _numpy_multiarray()
    if module is not None:
        module._set_madvise_hugepage(bool(enabled))


def avoid_hugepage_stalls(*, environ=None, defrag_path: pathlib.Path = THP_DEFRAG) -> bool:
    """Turn numpy's huge-page hint off in this process where the kernel stalls on it (module docstring).

    Kept as it is on a kernel that does not stall on it, off Linux, and when
    ``NUMPY_MADVISE_HUGEPAGE`` is set in ``environ`` (default ``os.environ``).

    Returns
    -------
    bool
        Whether the hint was turned off.
    """
    environ = os.environ if environ is None else environ
    if not sys.platform.startswith("linux") or NUMPY_HUGEPAGE_ENV in environ:
        return False
    if not hugepage_hint_stalls(defrag_path):
        return False
    if numpy_hugepage_hint() is None:
        return False
    set_numpy_hugepage_hint(False)
    return True
