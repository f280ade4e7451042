"""Write rendered frames to a folder: PNGs, ground truth and the tag layout.

Layout of the folder::

    color_000000.png   8-bit RGB
    depth_000000.png   16-bit grey, millimetres, 0 = invalid
    truth.json         waldo-scene-truth v1 (intrinsics + per-frame poses)
    layout.json        waldo-tag-layout v1 (what a tracker may know)

Existing files of the same names are moved to ``<name>.bak`` first.
"""
from __future__ import annotations

import json
from pathlib import Path

import cv2

from waldo.mapping.outfile import backup_existing, write_text_atomic

from .layout import layout_dict

TRUTH_FORMAT = "waldo-scene-truth"


def write_png(path: Path, img):
    backup_existing(path)
    data = img[..., ::-1] if img.ndim == 3 else img
    if not cv2.imwrite(str(path), data):
        raise OSError(f"could not write {path}")


def write_json(path: Path, doc):
    write_text_atomic(path, json.dumps(doc, indent=1) + "\n")


def render_to_folder(scene, renderer, out_dir, frames=None, on_frame=None):
    """Render ``frames`` (default: all) of ``scene`` into ``out_dir``; returns the truth document."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    ks = range(scene.frames) if frames is None else frames
    truth = {"format": TRUTH_FORMAT, "version": 1, "scene": scene.name, "intrinsics": dict(scene.intrinsics),
             "camera_frame": "OpenCV: x right, y down, z forward; metres",
             "depth_noise": scene.depth_noise, "frames": []}
    for k in ks:
        f = renderer.frame(k)
        cname, dname = f"color_{k:06d}.png", f"depth_{k:06d}.png"
        write_png(out / cname, f.color)
        write_png(out / dname, f.depth)
        entry = dict(f.truth, color=cname, depth=dname)
        truth["frames"].append(entry)
        if on_frame is not None:
            on_frame(f)
    write_json(out / "truth.json", truth)
    write_json(out / "layout.json", layout_dict(scene))
    return truth
