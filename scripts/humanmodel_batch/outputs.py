"""One capture's output folder, written so that a crash never leaves a half-done model behind.

How a capture's outputs reach ``OUT/<name>/`` (or ``OUT`` itself for a single capture):

1. Every file is written into a *staging folder*, ``OUT/.humanmodel-staging-<name>-<random>``, made by
   :func:`tempfile.mkdtemp` (a new, private folder, so no name inside it can have been planted), and each file is
   opened with ``O_CREAT | O_EXCL | O_NOFOLLOW``.
2. Every destination is checked (a folder where a file goes, a symbolic link instead of the output folder) before
   the capture is modelled and again before anything in the final folder changes; a problem fails the capture
   with the folder untouched.
3. Publishing: a new output folder is the staging folder renamed (one atomic step, the marker already inside);
   an existing one first loses its completion marker (from then on it counts as unfinished), then each file is
   moved in with ``os.replace`` (which replaces a planted link, never writes through it), the marker last.
4. The *completion marker* ``humanmodel-done.json`` lists the capture it belongs to and every file with its size.
   A folder counts as done only when its marker names this capture and every listed file has its listed size;
   anything else is redone.

Staging folders left by a killed run are removed by the next run on the same ``OUT`` (:func:`remove_stale_staging`),
which holds :class:`OutputLock` -- so two batches never write one ``OUT`` at once.
"""
from __future__ import annotations

import contextlib
import datetime
import errno
import fcntl
import json
import os
import pathlib
import shutil
import stat
import tempfile

from humanmodel_addon.core.errors import HumanModelError

#: The completion marker, written last.
MARKER = "humanmodel-done.json"
MARKER_FORMAT = "humanmodel-batch-done"
MARKER_VERSION = 1
STAGING_PREFIX = ".humanmodel-staging-"
#: Files of the whole run, in ``OUT`` itself (never a capture's folder name).
RESULTS_FILES = ("results.csv", "results.json")

_NEW_FILE = os.O_WRONLY | os.O_CREAT | os.O_EXCL | os.O_NOFOLLOW | getattr(os, "O_CLOEXEC", 0)


class OutputError(HumanModelError):
    """An output folder cannot be written as asked; the message says which and why (for the user)."""


def write_new_file(path: pathlib.Path, data: bytes) -> None:
    """Write ``data`` into a file that must not exist yet, never following a link; fsynced.

    A failure (a full disk) removes the partial file before raising.
    """
    fd = os.open(path, _NEW_FILE, 0o644)
    try:
        _write_and_close(fd, data)
    except BaseException:
        with contextlib.suppress(OSError):
            os.unlink(path)
        raise


def _write_and_close(fd: int, data: bytes) -> None:
    """All of ``data`` into ``fd``, fsynced; ``fd`` closed whatever happens."""
    try:
        view = memoryview(data)
        while view:
            view = view[os.write(fd, view):]
        os.fsync(fd)
    finally:
        os.close(fd)


def replace_file(path: pathlib.Path, data: bytes) -> None:
    """Write ``path`` atomically: a unique temporary name beside it, then ``os.replace``.

    The temporary name is new (``mkstemp``, ``O_EXCL``): a link planted under any fixed name is never followed,
    and the final rename replaces a link at ``path`` rather than writing through it.
    """
    path = pathlib.Path(path)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    try:
        _write_and_close(fd, data)
        os.chmod(tmp, 0o644 & ~_umask())
        os.replace(tmp, path)
    except BaseException:
        with contextlib.suppress(OSError):
            os.unlink(tmp)
        raise


def _umask() -> int:
    mask = os.umask(0o22)
    os.umask(mask)
    return mask


def _fsync_dir(path: pathlib.Path) -> None:
    with contextlib.suppress(OSError):
        fd = os.open(path, os.O_RDONLY | getattr(os, "O_DIRECTORY", 0))
        try:
            os.fsync(fd)
        finally:
            os.close(fd)


class OutputLock:
    """An exclusive lock on the ``OUT`` folder for the whole run (``flock`` on the folder; freed if killed).

    Raises
    ------
    OutputError
        When another batch holds it.
    """

    def __init__(self, out: pathlib.Path):
        self.out = pathlib.Path(out)
        self._fd = None

    def __enter__(self):
        self._fd = os.open(self.out, os.O_RDONLY | getattr(os, "O_DIRECTORY", 0))
        try:
            fcntl.flock(self._fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError as err:
            os.close(self._fd)
            self._fd = None
            if err.errno in (errno.EWOULDBLOCK, errno.EACCES):
                raise OutputError(f"another batch is writing into {self.out}; wait for it to finish or pick "
                                  "another --out") from None
            raise
        return self

    def __exit__(self, *exc):
        if self._fd is not None:
            fcntl.flock(self._fd, fcntl.LOCK_UN)
            os.close(self._fd)
            self._fd = None


def remove_stale_staging(out: pathlib.Path) -> list:
    """Remove the staging folders a killed run left in ``out`` (call while holding :class:`OutputLock`)."""
    removed = []
    out = pathlib.Path(out)
    with contextlib.suppress(FileNotFoundError):
        for entry in os.scandir(out):
            if entry.name.startswith(STAGING_PREFIX) and entry.is_dir(follow_symlinks=False):
                shutil.rmtree(entry.path, ignore_errors=True)
                removed.append(entry.name)
    return removed


def new_staging(out: pathlib.Path, name: str) -> pathlib.Path:
    """A new private staging folder for capture ``name`` inside ``out`` (same file system: renames are atomic)."""
    return pathlib.Path(tempfile.mkdtemp(prefix=f"{STAGING_PREFIX}{name}-", dir=out))


def read_marker(folder: pathlib.Path) -> dict | None:
    """The completion marker of ``folder`` when it is valid and every file it lists is there, whole; else None."""
    path = pathlib.Path(folder) / MARKER
    try:
        if not stat.S_ISREG(os.lstat(path).st_mode):
            return None
        marker = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return None
    if not isinstance(marker, dict) or marker.get("format") != MARKER_FORMAT or \
            not isinstance(marker.get("files"), dict) or not isinstance(marker.get("capture"), str):
        return None
    for name, size in marker["files"].items():
        try:
            st = os.lstat(pathlib.Path(folder) / name)
        except OSError:
            return None
        if not stat.S_ISREG(st.st_mode) or st.st_size != size or "/" in name:
            return None
    return marker


def is_done(folder: pathlib.Path, capture: str) -> dict | None:
    """The marker when ``folder`` holds the finished outputs of ``capture`` (a resolved path), else None."""
    marker = read_marker(folder)
    return marker if marker is not None and marker["capture"] == str(capture) else None


def owner(folder: pathlib.Path) -> str | None:
    """The capture whose finished outputs ``folder`` holds, or None."""
    marker = read_marker(folder)
    return None if marker is None else marker["capture"]


def assign_folders(captures: list, out: pathlib.Path) -> list:
    """A distinct output folder for each capture, stable across reruns.

    Each capture gets ``OUT/<folder name>``, or ``<name>-2``, ``-3``, ... when that name is already given to an
    earlier capture of this run or holds another capture's finished outputs: ``a/p1``, ``b/p1`` and ``c/p1-2``
    get ``p1``, ``p1-2`` and ``p1-2-2``, and the same list gets the same folders on a rerun.

    Parameters
    ----------
    captures : list of pathlib.Path
        Resolved capture folders, no duplicates.
    out : pathlib.Path
    """
    taken, folders = set(), []
    reserved = {*RESULTS_FILES, MARKER}
    for cap in captures:
        base = cap.name or "capture"
        k = 1
        while True:
            name = base if k == 1 else f"{base}-{k}"
            free = name not in taken and name not in reserved and not name.startswith(STAGING_PREFIX)
            if free and owner(out / name) in (None, str(cap)):
                break
            k += 1
        taken.add(name)
        folders.append(out / name)
    return folders


#: The files a modelled capture's folder can hold besides the marker (every export and stage image).
OUTPUT_FILES = ("model.blend", "model.glb", "model.fbx", "texture.png", "metrics.json", "report.html",
                "trimap.png", "alpha.png", "contour.png", "matches.png")


def is_capture_folder(folder: pathlib.Path) -> bool:
    """True when ``folder`` holds a capture of a format the batch reads (``capture_formats.detect_format``)."""
    from humanmodel_addon.core.capture_formats import detect_format

    try:
        return pathlib.Path(folder).is_dir() and bool(detect_format(pathlib.Path(folder)))
    except (HumanModelError, OSError):
        return False


def _ours(entry: os.DirEntry, *, top: bool) -> bool:
    """True for an entry a HumanModel batch writes into ``OUT`` (``top``) or a capture's folder in it.

    Hidden names (the temporary names of an atomic write, a file manager's own files) count as ours: they hold
    nothing of the user's that the batch could overwrite.
    """
    name = entry.name
    if name.startswith(".") or name in OUTPUT_FILES or name == MARKER or (top and name in RESULTS_FILES):
        return True
    if top and entry.is_dir(follow_symlinks=False):  # a capture's folder of a batch of several
        return not foreign_entries(pathlib.Path(entry.path), top=False)
    return False


def foreign_entries(folder: pathlib.Path, *, top: bool = True) -> list:
    """The names in ``folder`` that no HumanModel batch wrote (sorted); [] for a previous batch's output."""
    folder = pathlib.Path(folder)
    if (folder / MARKER).is_file():
        return []
    with os.scandir(folder) as it:
        return sorted(e.name for e in it if not _ours(e, top=top))


def check_out_folder(out: pathlib.Path, captures) -> None:
    """Refuse, before any work, an ``--out`` the batch must not write into.

    Refused: a file; a capture folder (one of ``captures`` or any other) or a folder inside one, since the
    outputs would land among the capture's own files; and a folder that already holds files of the user's
    (anything but a previous batch's output, which a rerun resumes). Refusing rather than warning: the outputs'
    names (``model.blend``, ``texture.png``, ``report.html``, ...) are common ones, a warning scrolls past while
    the files are already written among the user's, and a new folder costs the user nothing.

    Parameters
    ----------
    out : pathlib.Path
        The absolute output folder (it may not exist yet).
    captures : iterable of pathlib.Path
        The resolved capture folders of the run.

    Raises
    ------
    OutputError
        With what was wrong and what to give instead.
    """
    out = pathlib.Path(out)
    if os.path.lexists(out) and not out.is_dir():
        raise OutputError(f"--out {out} is a file; --out takes a folder (a new one, or the --out of a previous "
                          "batch to resume it)")
    real = out.resolve()
    for cap in captures:
        cap = pathlib.Path(cap)
        if real == cap or cap in real.parents:
            raise OutputError(f"--out {out} is {'the capture folder' if real == cap else 'inside the capture'} "
                              f"{cap}: the batch never writes into a capture; give a folder outside it (for "
                              f"example {cap.parent / (cap.name + '-model')})")
    for folder in (real, *real.parents):
        if is_capture_folder(folder):
            raise OutputError(f"--out {out} is {'a capture folder' if folder == real else 'inside the capture'} "
                              f"{'' if folder == real else str(folder) + ' '}(it holds a capture's files): the batch "
                              "never writes into a capture; give a folder outside it")
    inside = [cap for cap in captures if real in pathlib.Path(cap).parents]
    if inside:
        raise OutputError(f"--out {out} holds the capture {inside[0]}: the batch would write its folders beside "
                          "the captures, and a capture's own folder could become an output; give a folder of its "
                          "own (new or empty) for the outputs")
    if out.is_dir():
        foreign = foreign_entries(out)
        if foreign:
            shown = ", ".join(foreign[:3]) + (f" and {len(foreign) - 3} more" if len(foreign) > 3 else "")
            raise OutputError(f"--out {out} already holds files that are not a HumanModel batch's ({shown}); the "
                              "batch would write its model.blend, texture.png, report.html, ... among them: give a "
                              "new or empty folder, or the --out of a previous batch to resume it")


def check_destination(final: pathlib.Path, names) -> None:
    """Refuse, before anything changes, a final folder the files ``names`` cannot be moved into.

    Called before a capture is modelled (with the names every capture writes, so a bad folder costs no
    modelling) and again when publishing (with the staged names).

    Raises
    ------
    OutputError
        ``final`` is a link or a file, or the destination of one of ``names`` (or of the marker) is a folder.
    """
    try:
        st = os.lstat(final)
    except FileNotFoundError:
        return
    if stat.S_ISLNK(st.st_mode):
        raise OutputError(f"the output folder {final} is a symbolic link; the batch does not write through links "
                          "(remove it or pick another --out)")
    if not stat.S_ISDIR(st.st_mode):
        raise OutputError(f"{final} is a file where the batch needs an output folder (move it away or pick another "
                          "--out)")
    for name in [*sorted(names), MARKER]:
        try:
            st = os.lstat(final / name)
        except FileNotFoundError:
            continue
        if stat.S_ISDIR(st.st_mode):
            raise OutputError(f"{final / name} is a folder where the batch writes the file {name} (move it away "
                              "or pick another --out)")


def publish(staging: pathlib.Path, final: pathlib.Path, capture: str, row: dict) -> None:
    """Move the staged files into ``final`` and write the completion marker last (see the module docs).

    ``staging`` is gone afterwards. ``row`` (JSON-able) is kept in the marker so a rerun that skips the capture
    can still report it.
    """
    staging, final = pathlib.Path(staging), pathlib.Path(final)
    check_destination(final, os.listdir(staging))
    files = {e.name: e.stat(follow_symlinks=False).st_size for e in os.scandir(staging) if e.is_file(
        follow_symlinks=False)}
    marker = {"format": MARKER_FORMAT, "version": MARKER_VERSION, "capture": str(capture),
              "finished": datetime.datetime.now(datetime.timezone.utc).isoformat(timespec="seconds"),
              "files": files, "row": row}
    data = (json.dumps(marker, indent=2, default=float) + "\n").encode()
    if not os.path.lexists(final):
        write_new_file(staging / MARKER, data)
        os.chmod(staging, 0o777 & ~_umask())
        _fsync_dir(staging)
        os.rename(staging, final)  # all or nothing: the folder appears whole, marker included
        _fsync_dir(final.parent)
        return
    with contextlib.suppress(FileNotFoundError):
        os.unlink(final / MARKER)  # from here on the folder counts as unfinished until the new marker lands
    _fsync_dir(final)
    for name in sorted(files):
        os.replace(staging / name, final / name)
    write_new_file(staging / MARKER, data)
    os.replace(staging / MARKER, final / MARKER)
    _fsync_dir(final)
    os.rmdir(staging)


def discard(staging: pathlib.Path | None) -> None:
    """Remove a staging folder and whatever is in it (a failed capture leaves nothing)."""
    if staging is not None:
        shutil.rmtree(staging, ignore_errors=True)
