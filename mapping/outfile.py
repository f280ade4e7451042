"""Writing output files without losing what the user made.

Every command that writes a file the user names (rig maps, armature JSON,
takes, .oni recordings, rendered frames, registrations, .blend files, the
extension zip) goes through these functions: :func:`check_output` refuses,
before any work starts, an output that cannot be written (a folder where a file
is meant, a read-only or missing place, a file where a folder is meant); an
existing file is renamed to ``<name>.bak`` — or ``<name>.bak.1``, ``<name>.bak.2``,
... when earlier backups are there, so no backup is ever overwritten — unless the
new content is byte-identical to it (then nothing is written and no backup piles
up); and content is written to a temporary file first and renamed into place, so
a crash never leaves a half-written file.  Standard library only, so every
package may use it.
"""
from __future__ import annotations

import errno
import filecmp
import os
import tempfile
from pathlib import Path

from .errors import MappingError


class OutputIsAFolder(MappingError):
    """A folder was given where an output file is meant; it is left as it is."""


class OutputNotWritable(MappingError):
    """An output cannot be written there (read-only, no permission, a file in the way, not a regular file)."""


def _why(e: OSError, where: Path) -> str:
    if e.errno == errno.EROFS:
        return f"{where} is on a read-only file system"
    if e.errno in (errno.EACCES, errno.EPERM):
        return f"no permission to write in {where}"
    if e.errno == errno.ENOSPC:
        return f"no space left in {where}"
    if e.errno == errno.ENOENT:
        return f"files cannot be made in {where}"
    return f"{where}: {e.strerror or e}"


def _nearest_existing(path: Path) -> Path:
    p = Path(os.path.abspath(path))
    while not p.exists() and not p.is_symlink() and p != p.parent:
        p = p.parent
    return p


def check_output(path, kind: str = "file") -> Path:
    """Refuse, before any work, an output that cannot be written.

    Parameters
    ----------
    path : str or os.PathLike
        The output the user named.
    kind : {"file", "folder"}
        ``"file"``: a file to (re)write; ``"folder"``: a folder to write files into
        (made if missing).

    Returns
    -------
    pathlib.Path
        ``path``.

    Raises
    ------
    OutputIsAFolder
        A file is meant and ``path`` is a folder, or ends in ``/`` (a folder is left as it is, never renamed).
    OutputNotWritable
        ``path`` is not a regular file (a FIFO or device), a file is where a folder is
        meant (``path`` itself, or one of its parents), or the folder that would hold
        it is read-only, not ours to write or on a read-only file system — found by
        making (and removing) a small probe file there, so it holds for root too.
    """
    if kind not in ("file", "folder"):
        raise ValueError(f"kind must be 'file' or 'folder', not {kind!r}")
    named = os.fspath(path)
    path = Path(path)
    if kind == "file":
        if path.is_dir() or named.endswith((os.sep, "/")):
            raise OutputIsAFolder(f"{named} {'is' if path.is_dir() else 'names'} a folder: give the name of a "
                                  "file to write (the folder is left as it is)")
        if path.exists() and not path.is_file():
            raise OutputNotWritable(f"cannot write {path}: it is not a regular file (a FIFO, socket or device)")
    elif path.exists() and not path.is_dir():
        raise OutputNotWritable(f"{path} is a file, not a folder: give a folder to write into "
                                "(the file is left as it is)")
    holder = path if kind == "folder" else path.parent
    where = _nearest_existing(holder)
    if not where.is_dir():
        raise OutputNotWritable(f"cannot write {path}: {where} is a file, not a folder")
    try:
        fd, probe = tempfile.mkstemp(prefix=".waldo-probe-", dir=where)
    except OSError as e:
        raise OutputNotWritable(f"cannot write {path}: {_why(e, where)}") from None
    os.close(fd)
    os.unlink(probe)
    return path


def _same_bytes(a: Path, b: Path) -> bool:
    return b.is_file() and a.stat().st_size == b.stat().st_size and filecmp.cmp(a, b, shallow=False)


def backup_existing(path) -> Path | None:
    """Rename an existing file at ``path`` to the first free ``.bak``, ``.bak.1``, ... name.

    Parameters
    ----------
    path : str or os.PathLike
        The file about to be replaced.

    Returns
    -------
    pathlib.Path or None
        Where the old file now is; None if there was none.

    Raises
    ------
    OutputIsAFolder
        ``path`` is a folder: a folder is never renamed (it holds the user's other files).
    """
    path = Path(path)
    if path.is_dir():
        raise OutputIsAFolder(f"{path} is a folder: give the name of a file to write (the folder is left as it is)")
    if not path.exists():
        return None
    bak, k = path.with_name(path.name + ".bak"), 1
    while bak.exists():
        bak, k = path.with_name(f"{path.name}.bak.{k}"), k + 1
    os.replace(path, bak)
    return bak


def temporary_name(path) -> Path:
    """A hidden sibling of ``path`` to write first (same folder, same suffix, so image writers pick the format)."""
    path = Path(path)
    return path.with_name(f".{path.stem}.tmp-{os.getpid()}{path.suffix}")


def install_file(tmp, path, *, skip_unchanged: bool = True) -> Path | None:
    """Move the finished temporary file ``tmp`` to ``path``, keeping an existing file there as a backup.

    Parameters
    ----------
    tmp : str or os.PathLike
        The complete new file (in ``path``'s folder, e.g. :func:`temporary_name`).
    path : str or os.PathLike
        Where it belongs.
    skip_unchanged : bool
        When ``path`` already holds exactly these bytes, drop ``tmp`` and make no backup.

    Returns
    -------
    pathlib.Path or None
        The backup's path; None when nothing was there or nothing changed.
    """
    tmp, path = Path(tmp), Path(path)
    if skip_unchanged and _same_bytes(tmp, path):
        tmp.unlink()
        return None
    backup = backup_existing(path)
    os.replace(tmp, path)
    return backup


def write_text_atomic(path, text, *, skip_unchanged=True) -> Path | None:
    """Write ``text`` (UTF-8) to ``path`` through a temporary file, keeping an existing file as a backup.

    Parameters
    ----------
    path : str or os.PathLike
        The file to write; missing parent folders are made.
    text : str
        The whole content.
    skip_unchanged : bool
        If the file already holds exactly ``text`` (byte for byte), leave it and make no backup
        (default), so re-running a command does not pile up identical ``.bak`` copies.

    Returns
    -------
    pathlib.Path or None
        The backup's path, or None when nothing was there (or nothing changed).

    Raises
    ------
    OSError
        The file cannot be written (the caller words the message).
    """
    p = Path(path)
    if p.is_dir():
        raise IsADirectoryError(21, "it is a directory", str(p))
    if not isinstance(text, str):
        raise TypeError(f"text must be str, not {type(text).__name__}")
    data = text.encode("utf-8")
    if skip_unchanged and p.is_file() and p.stat().st_size == len(data) and p.read_bytes() == data:
        return None
    p.parent.mkdir(parents=True, exist_ok=True)
    tmp = temporary_name(p)
    try:
        tmp.write_bytes(data)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise
    return install_file(tmp, p, skip_unchanged=False)
