"""Opening and saving .blend files and finding armature objects, for the CLI.

bpy is imported only when one of these runs, so ``waldo --help`` stays fast.
Problems the user can fix raise :class:`BlenderFileError` with one sentence.
"""
from __future__ import annotations

import os
import sys
from contextlib import contextmanager
from pathlib import Path


class BlenderFileError(ValueError):
    """A .blend problem the user can fix (missing file, no such object, no bpy)."""


def load_bpy():
    try:
        import bpy
    except ImportError as e:
        raise BlenderFileError(f"Blender's Python module (bpy) is not available: {e}") from None
    return bpy


@contextmanager
def quiet_stdout():
    """Send what Blender's C code prints on file descriptor 1 ("Read blend: ...", "Info: Saved ...") to
    /dev/null while the block runs, so a ``waldo blender`` command's stdout holds only Waldo's lines."""
    try:
        sys.stdout.flush()
        saved = os.dup(1)
    except (OSError, ValueError):               # no real fd 1 (an embedding host): nothing to silence
        yield
        return
    try:
        with open(os.devnull, "wb") as null:
            os.dup2(null.fileno(), 1)
        yield
    finally:
        os.dup2(saved, 1)
        os.close(saved)


def version_string():
    return load_bpy().app.version_string


def open_blend(path):
    bpy = load_bpy()
    p = Path(path)
    if not p.is_file():
        raise BlenderFileError(f"{path}: no such .blend file")
    try:
        with quiet_stdout():
            bpy.ops.wm.open_mainfile(filepath=str(p.resolve()), load_ui=False)
    except RuntimeError as e:
        raise BlenderFileError(f"{path}: Blender cannot open it ({str(e).strip().splitlines()[-1]})") from None


def has_object(name):
    return name in load_bpy().data.objects


def armature_object(name=None):
    """The named armature object, or the only one in the open file."""
    bpy = load_bpy()
    arms = [o for o in bpy.data.objects if o.type == "ARMATURE"]
    if name:
        obj = bpy.data.objects.get(name)
        if obj is None or obj.type != "ARMATURE":
            raise BlenderFileError(f"no armature object named {name!r} "
                                   f"(armatures: {', '.join(o.name for o in arms) or 'none'})")
        return obj
    if len(arms) != 1:
        raise BlenderFileError(f"the file has {len(arms)} armature objects; choose one with --object "
                               f"({', '.join(o.name for o in arms) or 'none'})")
    return arms[0]


def save_copy(path):
    """Save the open file as a copy at ``path`` (uncompressed); :class:`BlenderFileError` when Blender cannot."""
    try:
        with quiet_stdout():
            load_bpy().ops.wm.save_as_mainfile(filepath=str(Path(path).resolve()), copy=True, compress=False)
    except RuntimeError as e:
        raise BlenderFileError(f"Blender cannot save it ({str(e).strip().splitlines()[-1]})") from None
