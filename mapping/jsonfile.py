"""Reading the project's JSON files with one clear message per failure.

Every loader (armature, rig map, catalog, scene, prop model, readings) reads its
file through :func:`load_json_file`, so a missing file, an unreadable one and
bad JSON are reported the same way: ``"<path>: <what is wrong>"`` raised as the
caller's own error type.
"""
from __future__ import annotations

import json
from pathlib import Path

from .errors import MappingError


MAGIC = ((b"\x89PNG", "a PNG image"), (b"\xff\xd8\xff", "a JPEG image"), (b"PK\x03\x04", "a zip file"),
         (b"BLENDER", "a .blend file"), (b"NI10", "an .oni recording"), (b"RIFF", "a WAV file"),
         (b"%PDF", "a PDF"), (b"\x7fELF", "a program"))


def _looks_like(path) -> str | None:
    try:
        with open(path, "rb") as f:
            head = f.read(8)
    except OSError:
        return None
    return next((what for magic, what in MAGIC if head.startswith(magic)), None)


def read_text_file(path, error=MappingError):
    """The file's UTF-8 text; ``error(message)`` if it cannot be read."""
    try:
        return Path(path).read_text(encoding="utf-8")
    except FileNotFoundError:
        raise error(f"{path}: no such file") from None
    except IsADirectoryError:
        raise error(f"{path}: is a folder, not a file") from None
    except UnicodeDecodeError:
        what = _looks_like(path)
        raise error(f"{path}: not a JSON file" + (f" (it looks like {what})" if what else
                                                  " (it is not UTF-8 text)")) from None
    except OSError as e:
        raise error(f"{path}: cannot read ({e.strerror or e.__class__.__name__})") from None


def parse_json_text(text, path, error=MappingError):
    if not text.strip():
        raise error(f"{path}: the file is empty")
    try:
        return json.loads(text)
    except json.JSONDecodeError as e:
        raise error(f"{path}: not valid JSON (line {e.lineno}, column {e.colno}: {e.msg})") from None


def load_json_file(path, build=None, error=MappingError):
    """Parse a JSON file and, if given, ``build(data)``; errors name the file.

    ``build`` may raise ``error``; its message is prefixed with the path.
    """
    data = parse_json_text(read_text_file(path, error), path, error)
    if build is None:
        return data
    try:
        return build(data)
    except error as e:
        raise error(f"{path}: {e}") from None


def check_header(doc, fmt, version, what, error=MappingError, optional=False):
    """Check a parsed document's ``format`` and ``version``; ``error(message)`` if they are not ``fmt`` / ``version``.

    ``what`` names the kind of file in the message ("rig map", "tag layout").
    With ``optional`` a missing field counts as right (hand-written files may omit them).
    """
    if not isinstance(doc, dict):
        article = "an" if what[:1].lower() in "aeiou" else "a"
        raise error(f"{article} {what} file must hold a JSON object")
    got_fmt = doc.get("format", fmt) if optional else doc.get("format")
    if got_fmt != fmt:
        raise error(f"not a Waldo {what} (format is {got_fmt!r}, expected {fmt!r})")
    got_ver = doc.get("version", version) if optional else doc.get("version")
    if got_ver != version:
        raise error(f"{what} version {got_ver!r} is not supported (this Waldo reads version {version})")
