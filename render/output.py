"""Write rendered frames to a folder: PNGs, ground truth and the tag layout.

Layout of the folder::

    color_000000.png   8-bit RGB
    depth_000000.png   16-bit grey, millimetres, 0 = invalid
    truth.json         waldo-scene-truth v1 (intrinsics + per-frame poses)
    layout.json        waldo-tag-layout v1 (what a tracker may know)

A render is written into a hidden staging folder inside the output folder and
moved in when it ends, so the folder never mixes frames of two renders: files
of the same names that differ are kept as ``<name>.bak`` (byte-identical ones are
left alone), and frames of an earlier render that this one did not write
(``color_000040.png`` after a 40-frame re-render of an 80-frame scene) are moved
to ``.bak`` too.  Interrupted (Ctrl-C), the frames rendered so far are moved in
with a ``truth.json`` that lists exactly them, and :class:`RenderInterrupted` says
which.  Anything else the folder holds is left as it is.
"""
from __future__ import annotations

import json
import os
import re
import shutil
from pathlib import Path

import cv2

from waldo.mapping.outfile import backup_existing, install_file, temporary_name, write_text_atomic

from .layout import layout_dict

TRUTH_FORMAT = "waldo-scene-truth"


FRAME_FILE = re.compile(r"^(color|depth|overlay)_\d{6}\.png$")     # what a render writes per frame


class RenderInterrupted(KeyboardInterrupt):
    """Ctrl-C during :func:`render_to_folder`; the frames rendered so far are in the folder.

    Attributes
    ----------
    kept : list of int
        Frame indices written (with their truth).
    folder : pathlib.Path
        Where they are.
    """

    def __init__(self, kept, folder):
        super().__init__(f"interrupted: kept {len(kept)} frame(s) in {folder}")
        self.kept, self.folder = list(kept), Path(folder)


def write_png(path: Path, img):
    """Write an RGB (H, W, 3) or grey image as PNG through a temporary file; an existing different file is
    kept as ``.bak``, an identical one left alone."""
    path = Path(path)
    tmp = temporary_name(path)
    data = img[..., ::-1] if img.ndim == 3 else img
    try:
        if not cv2.imwrite(str(tmp), data):
            raise OSError(f"could not write {path}")
        install_file(tmp, path)
    finally:
        tmp.unlink(missing_ok=True)


def write_json(path: Path, doc):
    write_text_atomic(path, json.dumps(doc, indent=1) + "\n")


def _move_in(staging: Path, out: Path) -> None:
    """Move every file of ``staging`` into ``out``; earlier frames this render did not write go to ``.bak``."""
    new = {p.name for p in staging.iterdir()}
    for name in sorted(new):
        install_file(staging / name, out / name)
    for p in sorted(out.iterdir()):
        if FRAME_FILE.match(p.name) and p.name not in new and p.is_file():
            backup_existing(p)
    staging.rmdir()


def render_to_folder(scene, renderer, out_dir, frames=None, on_frame=None, progress=None):
    """Render ``frames`` (default: all) of ``scene`` into ``out_dir``; returns the truth document.

    Parameters
    ----------
    on_frame : callable or None
        ``on_frame(frame, folder)`` after each frame, to write more files for it into ``folder``.
    progress : mapping.progress.Progress or None
        Told of each frame written.

    Raises
    ------
    RenderInterrupted
        Ctrl-C: the frames rendered so far were moved in with their truth (see the module).
    """
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    staging = out / f".rendering-{os.getpid()}"
    shutil.rmtree(staging, ignore_errors=True)
    staging.mkdir()
    ks = range(scene.frames) if frames is None else frames
    truth = {"format": TRUTH_FORMAT, "version": 1, "scene": scene.name, "intrinsics": dict(scene.intrinsics),
             "camera_frame": "OpenCV: x right, y down, z forward; metres",
             "depth_noise": scene.depth_noise, "frames": []}
    kept, interrupted = [], False
    try:
        try:
            for k in ks:
                f = renderer.frame(k)
                cname, dname = f"color_{k:06d}.png", f"depth_{k:06d}.png"
                write_png(staging / cname, f.color)
                write_png(staging / dname, f.depth)
                if on_frame is not None:
                    on_frame(f, staging)
                truth["frames"].append(dict(f.truth, color=cname, depth=dname))
                kept.append(k)
                if progress is not None:
                    progress.update()
        except KeyboardInterrupt:
            interrupted = True
        if kept:
            for p in staging.iterdir():                   # a frame cut short by Ctrl-C is not kept
                if FRAME_FILE.match(p.name) and int(p.stem.split("_")[1]) not in kept:
                    p.unlink()
            write_json(staging / "truth.json", truth)
            write_json(staging / "layout.json", layout_dict(scene))
            _move_in(staging, out)
    finally:
        shutil.rmtree(staging, ignore_errors=True)
    if interrupted:
        raise RenderInterrupted(kept, out)
    return truth
