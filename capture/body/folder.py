"""A folder of PNG frames as an RGB-D :class:`~capture.rgbd.frames.Source`, read lazily.

The folder holds ``depth_<k>.png`` (16-bit grey, millimetres, 0 = invalid) and,
optionally, ``color_<k>.png`` (8-bit RGB; black when missing), as written by
``waldo render scene``, ``waldo camera play --png`` and
:func:`render.person.write_person_folder`.  Intrinsics come from
``truth.json`` (key ``intrinsics``) or ``intrinsics.json`` ({fx, fy, cx, cy,
width, height}), else the Kinect v1 defaults (fx = fy = 525 px, 640x480);
timestamps from ``truth.json``'s ``frames[i].t``, else k / ``fps``.
"""
from __future__ import annotations

import json
import re
from pathlib import Path

import cv2
import numpy as np

from waldo.capture.rgbd.errors import RGBDError
from waldo.capture.rgbd.frames import Intrinsics, RGBDFrame

KINECT_V1 = {"fx": 525.0, "fy": 525.0, "cx": 319.5, "cy": 239.5, "width": 640, "height": 480}
_NAME = re.compile(r"^(color|depth)_(\d+)\.png$")


class FolderSource:
    """Frames of a folder in the order of their number ``k`` (see the module docstring).

    Parameters
    ----------
    path : str or Path
    fps : float
        Frame rate for timestamps when ``truth.json`` gives none (frames per second).
    """

    def __init__(self, path, fps: float = 30.0):
        self.path = Path(path)
        if not self.path.is_dir():
            raise RGBDError(f"{self.path}: no such folder")
        found = {}
        for p in self.path.iterdir():
            m = _NAME.match(p.name)
            if m:
                found.setdefault(int(m.group(2)), {})[m.group(1)] = p
        self.files = [(k, v.get("color"), v["depth"]) for k, v in sorted(found.items()) if "depth" in v]
        if not self.files:
            raise RGBDError(f"{self.path}: no depth_<k>.png frames in this folder")
        intr, self._times = self._read_meta()
        self.intrinsics = Intrinsics(**intr)
        self.fps = float(fps)

    def _read_meta(self):
        times = {}
        for name, key in (("truth.json", "intrinsics"), ("intrinsics.json", None)):
            p = self.path / name
            if not p.exists():
                continue
            try:
                doc = json.loads(p.read_text(encoding="utf-8"))
                d = doc[key] if key else doc
                intr = {k: (int(d[k]) if k in ("width", "height") else float(d[k])) for k in KINECT_V1}
                if key:
                    for i, fr in enumerate(doc.get("frames", [])):
                        if isinstance(fr, dict) and isinstance(fr.get("t"), (int, float)):
                            times[int(fr.get("index", i))] = float(fr["t"])
                return intr, times
            except (ValueError, KeyError, TypeError, AttributeError) as e:
                raise RGBDError(f"{p}: no usable intrinsics ({e.__class__.__name__}: {e})") from None
        return dict(KINECT_V1), times

    def __len__(self):
        return len(self.files)

    def __iter__(self):
        w, h = self.intrinsics.width, self.intrinsics.height
        for i, (k, cp, dp) in enumerate(self.files):
            d = cv2.imread(str(dp), cv2.IMREAD_UNCHANGED)
            if d is None or d.dtype != np.uint16 or d.ndim != 2:
                raise RGBDError(f"{dp}: not a 16-bit depth PNG (millimetres)")
            c = cv2.imread(str(cp), cv2.IMREAD_COLOR) if cp is not None else None
            c = np.zeros(d.shape + (3,), np.uint8) if c is None else np.ascontiguousarray(c[..., ::-1])
            if c.shape[:2] != d.shape or d.shape != (h, w):
                raise RGBDError(f"{dp.name}: {d.shape[1]}x{d.shape[0]} does not match the colour image "
                                f"or the intrinsics ({w}x{h})")
            yield RGBDFrame(c, d, self._times.get(k, k / self.fps), i, self.intrinsics)

    def close(self):
        pass
