"""AprilTag 36h11 detectors with one corner convention.

Every detector returns :class:`TagDetection` with corners in **OpenCV's pixel
convention** (the centre of the top-left pixel is (0, 0)) and **ArUco order**
(top-left, top-right, bottom-right, bottom-left of the tag as printed).
platform-notes §4 measured both quirks we normalise here, once:

* pupil-apriltags reports corners +0.5 px off (pixel-corner origin) and in the
  order [1, 0, 3, 2] of ArUco's (it reads OpenCV-generated tags rotated 180°
  about their normal);
* ``cv2.aruco`` with ``CORNER_REFINE_APRILTAG`` carries a +0.46 px bias as well.

The default is pupil-apriltags (the faster of the two at equal accuracy;
``bench/tracking.py`` prints both).  :meth:`PupilDetector.detect_boxes` runs
the detector on crops (regions of interest) of one image; the corners it
returns are in the full image's pixels.
"""
from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from ._pupil_params import new_detector, set_params

PUPIL_TO_ARUCO = [1, 0, 3, 2]


@dataclass(frozen=True)
class TagDetection:
    """One detected tag: ``corners`` 4x2 float64 pixels (OpenCV convention, ArUco order)."""
    id: int
    corners: np.ndarray
    margin: float = 0.0

    @property
    def center(self) -> np.ndarray:
        return self.corners.sum(axis=0) / len(self.corners)     # = corners.mean(axis=0), bit for bit


def gray(image) -> np.ndarray:
    """A C-contiguous uint8 grey image from an RGB or grey one (no copy when already grey)."""
    if image.ndim == 3:
        return cv2.cvtColor(image, cv2.COLOR_RGB2GRAY)
    return np.ascontiguousarray(image)


_gray = gray


class PupilDetector:
    """pupil-apriltags (the AprilTag 3 C library); single thread by default.

    Parameters
    ----------
    quad_decimate : float
        Quad search on an image decimated by this factor (corners are refined
        at full resolution).  2 is ~3x faster but misses tags under ~25 px.
    nthreads : int
        Worker threads of the C library.
    decode_sharpening : float
        Sharpening of the decoded bits.  pupil-apriltags 1.0.4 casts this to
        ``int`` (so 0.25 became 0); we write the float into the C struct.
    min_margin : float
        Decision margin below which a decode is discarded.
    quad_sigma : float
        Gaussian blur (pixels) of the quad-search image.
    min_white_black_diff : int or None
        Tiles whose grey range is below this are skipped by the quad search
        (AprilTag default 5).  Raising it prunes low-contrast texture.
    """
    name = "pupil"

    def __init__(self, quad_decimate=1.0, nthreads=1, decode_sharpening=0.25, min_margin=20.0, quad_sigma=0.0,
                 min_white_black_diff=None, refine_edges=True):
        self.min_margin = float(min_margin)
        self.quad_decimate = float(quad_decimate)
        self._det = new_detector(families="tag36h11", nthreads=int(nthreads),
                                 quad_decimate=float(quad_decimate), quad_sigma=float(quad_sigma),
                                 refine_edges=int(bool(refine_edges)), decode_sharpening=float(decode_sharpening))
        self.params_applied = set_params(self._det, decode_sharpening=float(decode_sharpening),
                                         min_white_black_diff=min_white_black_diff)

    def _convert(self, dets, dx=0.0, dy=0.0):
        out = []
        for d in dets:
            if d.hamming > 1 or d.decision_margin < self.min_margin:
                continue
            c = np.asarray(d.corners, float)[PUPIL_TO_ARUCO] + (dx - 0.5, dy - 0.5)
            out.append(TagDetection(int(d.tag_id), c, float(d.decision_margin)))
        return out

    def detect(self, image) -> list[TagDetection]:
        """Tags in an RGB or grey uint8 image."""
        return self._convert(self._det.detect(gray(image)))

    def detect_boxes(self, image, boxes) -> list[TagDetection]:
        """Tags inside each integer box ``(x0, y0, x1, y1)`` (pixels, end-exclusive) of the image.

        Corners are in the full image's pixels; a tag seen in two overlapping
        boxes is reported once (the detection with the larger margin).
        """
        g = gray(image)
        out = []
        for x0, y0, x1, y1 in boxes:
            if x1 - x0 < 8 or y1 - y0 < 8:
                continue
            crop = np.ascontiguousarray(g[y0:y1, x0:x1])
            out.extend(self._convert(self._det.detect(crop), x0, y0))
        return dedupe(out)


def dedupe(dets, tol_px=2.0):
    """Drop repeated detections of one tag (same id, centres within ``tol_px``), keeping the larger margin."""
    keep = []
    for d in sorted(dets, key=lambda d: -d.margin):
        if not any(k.id == d.id and np.linalg.norm(k.center - d.center) < tol_px for k in keep):
            keep.append(d)
    return keep


class ArucoDetector:
    """OpenCV ``cv2.aruco`` with AprilTag corner refinement."""
    name = "aruco"
    BIAS_PX = 0.46

    def __init__(self):
        p = cv2.aruco.DetectorParameters()
        p.cornerRefinementMethod = cv2.aruco.CORNER_REFINE_APRILTAG
        d = cv2.aruco.getPredefinedDictionary(cv2.aruco.DICT_APRILTAG_36h11)
        self._det = cv2.aruco.ArucoDetector(d, p)

    def detect(self, image) -> list[TagDetection]:
        corners, ids, _ = self._det.detectMarkers(gray(image))
        if ids is None:
            return []
        return [TagDetection(int(i), np.asarray(c, float).reshape(4, 2) - self.BIAS_PX, 0.0)
                for c, i in zip(corners, ids.ravel())]


def make_detector(name="pupil", **kw):
    """``'pupil'`` (default) or ``'aruco'``."""
    if name == "pupil":
        return PupilDetector(**kw)
    if name == "aruco":
        return ArucoDetector(**kw)
    raise ValueError(f"unknown tag detector {name!r} (use 'pupil' or 'aruco')")
