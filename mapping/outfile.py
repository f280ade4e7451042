"""Writing output files without losing what the user made.

Every command that writes a file the user names (rig maps, armature JSON,
takes, .oni recordings, rendered frames, registrations, .blend files, the
extension zip) goes through these two functions: an existing file is renamed
to ``<name>.bak`` — or ``<name>.bak.1``, ``<name>.bak.2``, ... when earlier
backups are there, so no backup is ever overwritten — and text is written to a
temporary file first and renamed into place, so a crash never leaves a
half-written file.  Standard library only, so every package may use it.
"""
from __future__ import annotations

import os
from pathlib import Path

from .errors import MappingError


class OutputIsAFolder(MappingError):
    """A folder was given where an output file is meant; it is left as it is."""


def check_output(path) -> Path:
    """Refuse, before any work, an output ``path`` that is a folder (:class:`OutputIsAFolder`)."""
    path = Path(path)
    if path.is_dir():
        raise OutputIsAFolder(f"{path} is a folder: give the name of a file to write (the folder is left as it is)")
    return path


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
    path = check_output(path)
    if not path.exists():
        return None
    bak, k = path.with_name(path.name + ".bak"), 1
    while bak.exists():
        bak, k = path.with_name(f"{path.name}.bak.{k}"), k + 1
    os.replace(path, bak)
    return bak


def write_text_atomic(path, text, *, skip_unchanged=False) -> Path | None:
    """Write ``text`` (UTF-8) to ``path`` through a temporary file, keeping an existing file as a backup.

    Parameters
    ----------
    path : str or os.PathLike
        The file to write; missing parent folders are made.
    text : str
        The whole content.
    skip_unchanged : bool
        If the file already holds exactly ``text``, leave it (and make no backup).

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
    if skip_unchanged and p.is_file() and p.read_text(encoding="utf-8", errors="replace") == text:
        return None
    p.parent.mkdir(parents=True, exist_ok=True)
    tmp = p.with_name(p.name + ".tmp")
    try:
        tmp.write_text(text, encoding="utf-8")
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise
    backup = backup_existing(p)
    os.replace(tmp, p)
    return backup
