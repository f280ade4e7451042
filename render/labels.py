"""Label placement on a picture: boxes that touch no drawn line and no other label.

What is drawn already (bones, arrows, titles) is rasterised into an occupancy
mask; each label is then placed greedily, the biggest first, at the free spot
nearest its anchor: candidate boxes on rings of growing radius around the
anchor (16 directions), then, if no ring has room, every free spot of a coarse
grid over the picture.  A box is free when the mask's summed-area table
(``cv2.integral``) is zero over it, padding included, and the leader line from
the anchor to the box crosses no label placed before.  Each placed box and its
leader are added to the mask, so later labels avoid them.  A label with no
free spot anywhere is returned as ``None`` (the caller lists it elsewhere).
"""
from __future__ import annotations

import math

import cv2
import numpy as np

_RADII = (6, 12, 20, 30, 44, 62, 86, 120, 170, 240)
_ANGLES = [i * math.pi / 8 for i in (0, 8, 4, 12, 2, 6, 10, 14, 1, 7, 9, 15, 3, 5, 11, 13)]


def _free(integral, box, pad):
    h, w = integral.shape[0] - 1, integral.shape[1] - 1
    x0, y0, x1, y1 = box[0] - pad, box[1] - pad, box[2] + pad, box[3] + pad
    if x0 < 0 or y0 < 0 or x1 > w or y1 > h:
        return False
    return integral[y1, x1] - integral[y0, x1] - integral[y1, x0] + integral[y0, x0] == 0


def _nearest_point(box, p):
    return (min(max(p[0], box[0]), box[2]), min(max(p[1], box[1]), box[3]))


def _leader_clear(labels_mask, p, box):
    """The leader from ``p`` to ``box`` crosses no label placed before."""
    q = _nearest_point(box, p)
    if abs(q[0] - p[0]) + abs(q[1] - p[1]) < 3:
        return True
    line = np.zeros_like(labels_mask)
    cv2.line(line, (int(p[0]), int(p[1])), (int(q[0]), int(q[1])), 1, 1)
    return not np.any(line & labels_mask)


def _box_at(anchor, size, angle, r):
    """The box of ``size`` whose side nearest ``anchor`` lies ``r`` px from it in direction ``angle``."""
    w, h = size
    dx, dy = math.cos(angle), math.sin(angle)
    cx = anchor[0] + dx * (r + w / 2)
    cy = anchor[1] + dy * (r + h / 2)
    x0, y0 = int(round(cx - w / 2)), int(round(cy - h / 2))
    return (x0, y0, x0 + w, y0 + h)


def place_labels(mask, anchors, sizes, pad=2, margin=4, grid=6):
    """Place label boxes on free space.

    Parameters
    ----------
    mask : ndarray
        H×W uint8, non-zero where something is drawn (changed in place: the placed labels and
        their leaders are added).
    anchors : list of (float, float)
        Each label's anchor in pixels (x right, y down).
    sizes : list of (int, int)
        Each label's box width and height in pixels.
    pad : int
        Free pixels kept around every box.
    margin : int
        Free pixels kept between every box and the picture's edge.

    Returns
    -------
    list
        ``(x0, y0, x1, y1)`` pixel boxes (x1, y1 exclusive), or ``None`` where no free spot exists,
        in the order of ``anchors``.
    """
    h, w = mask.shape
    work = mask.copy()
    work[:margin, :] = 1
    work[h - margin:, :] = 1
    work[:, :margin] = 1
    work[:, w - margin:] = 1
    labels_mask = np.zeros((h, w), np.uint8)
    out = [None] * len(anchors)
    order = sorted(range(len(anchors)), key=lambda k: -sizes[k][0] * sizes[k][1])
    for k in order:
        a, size = anchors[k], sizes[k]
        integral = cv2.integral((work > 0).astype(np.uint8))
        found = None
        for r in _RADII:
            for ang in _ANGLES:
                box = _box_at(a, size, ang, r)
                if _free(integral, box, pad) and _leader_clear(labels_mask, a, box):
                    found = box
                    break
            if found:
                break
        if found is None:                      # no ring had room: the nearest free spot anywhere
            cands = [(x, y, x + size[0], y + size[1]) for y in range(0, h - size[1], grid)
                     for x in range(0, w - size[0], grid)]
            cands.sort(key=lambda b: math.dist(_nearest_point(b, a), a))
            found = next((b for b in cands if _free(integral, b, pad) and _leader_clear(labels_mask, a, b)),
                         None)
        if found is None:
            continue
        out[k] = found
        x0, y0, x1, y1 = found
        work[y0:y1, x0:x1] = 1
        labels_mask[y0:y1, x0:x1] = 1
        q = _nearest_point(found, a)
        cv2.line(work, (int(a[0]), int(a[1])), (int(q[0]), int(q[1])), 1, 1)
    for b in out:
        if b is not None:
            mask[b[1]:b[3], b[0]:b[2]] = 1
    return out
