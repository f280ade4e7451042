"""Refine a detected tag's corners by aligning its whole known pattern to the image.

The detector's corners come from its four outer edges only.  The tag's
interior (the 36h11 code the detection decoded) carries many more edges, so
we align an image of the tag as printed (``cv2.aruco.generateImageMarker``,
the generator the tag sheet and the renderer use) to the grey image with
OpenCV's enhanced correlation coefficient (``cv2.findTransformECC``, a
homography, started from the detector's corners).  ECC maximises a zero-mean
normalised correlation, so exposure and contrast (low light) do not bias it.

On rendered frames with the bench's conditions (held-out calibration seeds,
see ``bench/tracking.py``) this halves the median rotation error of a small
tag's IPPE pose; the settings below (4 template pixels per cell, half a cell of
white margin, no extra smoothing, 5 iterations: 8 gave the same errors) were chosen there.

A refinement is accepted only when it is trustworthy: the final correlation
is at least ``min_rho`` (on the calibration frames it was 0.76-0.96, lowest
with blur and 70-80 deg tilt) and no corner moved more than ``max_shift_px``
(there at most 1.3 px, at 70-80 deg tilt);
otherwise (something over the tag, the tag cut by the image border, ECC
diverged) the detector's own corners are kept.
"""
from __future__ import annotations

from functools import lru_cache

import cv2
import numpy as np

from .detect import TagDetection

CELLS = 8                  # black square of a 36h11 tag: 6 data cells + 1 black border cell per side


@lru_cache(maxsize=256)
def _template(tag_id: int, cell_px: int, margin_cells: float):
    """(uint8 image of the tag with ``margin_cells`` of white around its black square, its 4 corners)."""
    d = cv2.aruco.getPredefinedDictionary(cv2.aruco.DICT_APRILTAG_36h11)
    img = cv2.aruco.generateImageMarker(d, int(tag_id), CELLS * cell_px, borderBits=1)
    b = int(round(margin_cells * cell_px))
    img = cv2.copyMakeBorder(img, b, b, b, b, cv2.BORDER_CONSTANT, value=255)
    s0, s1 = b - 0.5, b + CELLS * cell_px - 0.5            # pixel-centre convention, like the detections
    corners = np.array([[s0, s0], [s1, s0], [s1, s1], [s0, s1]], np.float32)
    return img, corners


def refine_corners(gray, det, cell_px=4, margin_cells=0.5, iterations=5, min_rho=0.7, max_shift_px=1.5):
    """``det`` (a :class:`~capture.tags.detect.TagDetection`) with corners aligned to the tag's pattern.

    Parameters
    ----------
    gray : ndarray
        The uint8 grey image the tag was detected in.
    det : TagDetection
        Corners in OpenCV's pixel convention, ArUco order (as every detector here returns them).
    cell_px : int
        Template pixels per tag cell.
    margin_cells : float
        White margin around the black square in the template (cells).
    iterations : int
        ECC iterations at most.
    min_rho : float
        Correlation below which the refinement is refused.
    max_shift_px : float
        Largest corner move (pixels) accepted.

    Returns
    -------
    TagDetection
        A copy with refined corners, or ``det`` itself when the refinement is refused.
    """
    tpl, tc = _template(int(det.id), int(cell_px), float(margin_cells))
    c = np.asarray(det.corners, float)
    c0, c1 = c.min(axis=0), c.max(axis=0)
    pad = margin_cells * float(np.max(c1 - c0)) / CELLS + 3.0     # the white margin must be in the crop
    x0, y0 = int(c0[0] - pad), int(c0[1] - pad)
    x1, y1 = int(c1[0] + pad) + 1, int(c1[1] + pad) + 1
    h, w = gray.shape[:2]
    if c0[0] - pad < 0 or c0[1] - pad < 0 or x1 >= w or y1 >= h:
        return det
    crop = gray[y0:y1 + 1, x0:x1 + 1]
    H0 = cv2.getPerspectiveTransform(tc, (c - (x0, y0)).astype(np.float32))
    try:
        rho, H = cv2.findTransformECC(tpl, crop, H0.astype(np.float32), cv2.MOTION_HOMOGRAPHY,
                                      (cv2.TERM_CRITERIA_EPS | cv2.TERM_CRITERIA_COUNT, int(iterations), 1e-3),
                                      None, 1)
    except cv2.error:                                     # did not converge / singular
        return det
    if not np.isfinite(rho) or rho < min_rho:
        return det
    p = cv2.perspectiveTransform(tc[None], H)[0].astype(float) + (x0, y0)
    shift2 = ((p - c) ** 2).sum(axis=1).max()
    if not shift2 <= max_shift_px ** 2:                 # also refuses NaN
        return det
    return TagDetection(det.id, p, det.margin)
