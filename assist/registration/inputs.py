"""RGB-D frames for registration: a folder of PNGs (``waldo render scene``, ``waldo camera``) or an ``.oni`` file.

A folder holds ``color_<k>.png`` (8-bit RGB) and ``depth_<k>.png`` (16-bit
millimetres) pairs matched by ``k``; the intrinsics come from ``truth.json``
(``waldo-scene-truth``) or ``intrinsics.json`` ({fx, fy, cx, cy, width,
height}) in the folder, else Kinect v1 defaults.  ``.oni`` recordings are read
with Waldo's own reader (``capture.rgbd.oni_reader``).
"""
from __future__ import annotations

import json
import re
from pathlib import Path

KINECT_V1 = {"fx": 525.0, "fy": 525.0, "cx": 319.5, "cy": 239.5, "width": 640, "height": 480}


class FramesError(ValueError):
    """No usable frames; the message is meant for the user."""


def folder_intrinsics(folder: Path) -> tuple[dict, str]:
    """(intrinsics dict, where they came from) for a frames folder."""
    for name, key in (("truth.json", "intrinsics"), ("intrinsics.json", None)):
        p = folder / name
        if p.exists():
            try:
                doc = json.loads(p.read_text(encoding="utf-8"))
                d = doc[key] if key else doc
                return {k: (int(d[k]) if k in ("width", "height") else float(d[k])) for k in KINECT_V1}, name
            except (ValueError, KeyError, TypeError) as e:
                raise FramesError(f"{p}: no usable intrinsics ({e.__class__.__name__}: {e})") from None
    return dict(KINECT_V1), "Kinect v1 defaults"


def _pairs(folder: Path):
    pat = re.compile(r"^(color|depth)_(\d+)\.png$")
    found = {}
    for p in folder.iterdir():
        m = pat.match(p.name)
        if m:
            found.setdefault(int(m.group(2)), {})[m.group(1)] = p
    return [(k, v["color"], v["depth"]) for k, v in sorted(found.items()) if len(v) == 2]


def read_frames(spec, max_frames=None) -> tuple[list, str]:
    """(list of ``RGBDFrame``, note on the intrinsics) from a folder or an ``.oni`` file."""
    import cv2
    import numpy as np
    from waldo.capture.rgbd.frames import Intrinsics, RGBDFrame
    path = Path(spec)
    if not path.exists():
        raise FramesError(f"{spec}: no such file or folder")
    if path.is_dir():
        pairs = _pairs(path)
        if not pairs:
            raise FramesError(f"{spec}: no color_<k>.png / depth_<k>.png pairs in this folder")
        intr, note = folder_intrinsics(path)
        K = Intrinsics(**intr)
        out = []
        for i, (k, cp, dp) in enumerate(pairs[:max_frames]):
            c = cv2.imread(str(cp), cv2.IMREAD_COLOR)
            d = cv2.imread(str(dp), cv2.IMREAD_UNCHANGED)
            if c is None or d is None or d.dtype != np.uint16 or c.shape[:2] != d.shape:
                raise FramesError(f"{cp.name}/{dp.name}: not an 8-bit colour and 16-bit depth PNG pair of one size")
            out.append(RGBDFrame(np.ascontiguousarray(c[..., ::-1]), d, float(i), k, K))
        return out, note
    from waldo.capture.rgbd.errors import RGBDError
    from waldo.capture.rgbd.oni_reader import OniReader
    try:
        reader = OniReader(str(path))
    except Exception as e:          # the reader's own error types vary; report them in one line
        raise FramesError(f"{spec}: cannot read it as an .oni recording ({e})") from None
    out = []
    try:
        for fr in reader:
            out.append(fr)
            if max_frames and len(out) >= max_frames:
                break
    except RGBDError as e:
        raise FramesError(f"{spec}: {e}") from None
    finally:
        reader.close()
    if not out:
        raise FramesError(f"{spec}: the recording holds no colour + depth frame")
    return out, "the .oni recording"
