"""Find the person in a depth image: floor removal, depth-edge components, size tests, clean-up.

Steps (all on the ``stride``-subsampled image):

1. drop invalid pixels, the floor (height < ``floor_clear_m`` above the
   fitted floor) and, given a background model, pixels that are not at least
   ``bg_margin(z)`` nearer than the background;
2. cut the image at depth edges: a pixel is an edge when the depths of its
   valid 3x3 neighbours span more than ``jump(z) = 0.03 m + 0.012 z²`` (z in
   metres; the z² term follows the Kinect v1 depth noise and disparity
   quantisation, Khoshelham & Elberink 2012: σ 1.9 cm and steps of 3.9 cm at
   3.5 m);
3. 4-connected components (after a 3x3 opening that breaks one-pixel bridges);
4. keep components of human size: frontal area ≥ 0.08 m², vertical extent
   0.5-2.4 m, lateral extent 0.12-2.2 m, not planar: the RMS distance of
   their 5x5-median-filtered points from the best plane is at least 1.2 cm
   (rendered Kinect v1 walls: 0.1-0.6 cm at 2.5-3.9 m; a person seen from the
   front: 2.4-3.8 cm), which rejects pieces of wall;
5. with a floor, drop those whose top (99th percentile height) is below 1.0 m:
   furniture (a chair is 0.8-0.9 m tall) is not a person, even nearer the camera (the
   component may end at the neck: depth edges can cut the head off);
   choose the one nearest the previous hip (within 0.6 m), else the nearest
   one (smallest median depth): the person stands in front of the background
   (step 4's planarity test, the costly one, runs in that order and stops at the
   first component that passes it).  With a previous hip, the components that
   have a point within 0.6 m of it are measured first; when one of them is
   chosen (tall and not planar), the others are not measured at all, since
   none of them could come before it;
6. add the components within 4 pixels whose median depth lies within the
   chosen one's depth range ± 0.15 m (nearer: ``reach_m``) (a head cut off at the neck), close the
   mask (5x5) and add the pixels around it whose depth matches their masked
   neighbours' (the silhouette's own edge pixels).
"""
from __future__ import annotations

from dataclasses import dataclass, field

import cv2
import numpy as np

from .quantiles import percentiles

MIN_AREA_M2 = 0.08
V_EXTENT_M = (0.5, 2.4)
L_EXTENT_M = (0.12, 2.2)
PLANAR_RMS_M = 0.012
NEAR_HIP_M = 0.6         # a component this near the last hip (horizontally) is the same person's
MIN_TOP_M = 1.0          # a standing or squatting adult's shoulders (the head may be cut off) are higher


def jump_threshold(z):
    """Depth step (metres) that separates two surfaces at range ``z`` (metres)."""
    return 0.03 + 0.012 * np.square(z)


def depth_sigma(z):
    """Kinect v1 depth noise σ (metres) at range ``z``: σ_d·z²/(f·b) with σ_d = 1/16 px, f·b = 525 px·7.5 cm."""
    return (1.0 / 16.0) * np.square(z) / (525.0 * 0.075)


@dataclass
class Segment:
    """The person found in one frame (subsampled image coordinates)."""
    mask: np.ndarray
    area_m2: float
    z_median: float
    candidates: int                      # components measured that have a person's size and extents (step 5)
    Q: np.ndarray | None = None          # per-pixel user-frame coordinates (metres), NaN invalid
    info: dict = field(default_factory=dict)


def _edges(z):
    """Pixels whose valid 3x3 neighbours span more than :func:`jump_threshold` in depth (invalid ones ignored)."""
    ok = np.isfinite(z)
    k = np.ones((3, 3), np.uint8)
    zf = np.where(ok, z, 0.0).astype(np.float32)
    hi = cv2.dilate(zf, k)
    lo = cv2.erode(np.where(ok, z, 1e3).astype(np.float32), k)
    return (hi - lo) > jump_threshold(zf)


def _median5(z, box):
    """The 5x5 median of the depth ``z`` (metres, NaN invalid; taken in whole millimetres, invalid 0) inside
    ``box``, in metres: computed on the box grown by 2 pixels (the filter's reach; cv2 replicates the
    image's own border), then cut to it."""
    h, w = z.shape
    r0, r1 = max(box[0].start - 2, 0), min(box[0].stop + 2, h)
    c0, c1 = max(box[1].start - 2, 0), min(box[1].stop + 2, w)
    zc = z[r0:r1, c0:c1]
    zi = np.where(np.isfinite(zc), np.clip(zc * 1000.0, 0, 65535), 0).astype(np.uint16)
    zs = cv2.medianBlur(zi, 5)
    return zs[box[0].start - r0:box[0].stop - r0, box[1].start - c0:box[1].stop - c0].astype(np.float32) / 1000.0


def _planar(pts):
    """(is planar, RMS distance from the best plane in metres) of Nx3 median-filtered points."""
    if len(pts) > 3000:
        pts = pts[np.linspace(0, len(pts) - 1, 3000).astype(int)]
    c = np.asarray(pts, np.float64)
    c = c - c.mean(axis=0)
    lam = np.linalg.eigvalsh(c.T @ c)[0]            # the smallest singular value of c, squared
    rms = float(np.sqrt(max(lam, 0.0) / len(pts)))
    return rms < PLANAR_RMS_M, rms


def mask_box(mask, pad):
    """Row and column slices of the bounding box of ``mask``'s True pixels grown by ``pad`` pixels (the
    whole image when it has none)."""
    rows, cols = np.nonzero(mask.any(axis=1))[0], np.nonzero(mask.any(axis=0))[0]
    h, w = mask.shape
    if len(rows) == 0:
        return slice(0, h), slice(0, w)
    return (slice(max(rows[0] - pad, 0), min(rows[-1] + pad + 1, h)),
            slice(max(cols[0] - pad, 0), min(cols[-1] + pad + 1, w)))


def _box(stats, lab):
    """The bounding box (row and column slices) of component ``lab`` of a connectedComponentsWithStats."""
    x, y, w, h = (int(v) for v in stats[lab, :4])
    return slice(y, y + h), slice(x, x + w)


def _median_within(n, below, upto):
    """Whether the median of ``n`` values lies in [lo, hi], from ``below`` (how many are < lo) and ``upto``
    (how many are <= hi); None when the counts cannot tell (``n`` even and a bound between the middle two)."""
    h = n // 2
    if n % 2:
        return below <= h and upto > h
    if below == h or upto == h:
        return None
    return below < h and upto > h


def _absorb(sel, labels, z, z_near, z_far, stats, lab, gap_px=4, rounds=2):
    """Add the components within ``gap_px`` of ``sel`` whose median depth is in [z_near, z_far] (a head or
    an arm that depth edges cut off at the neck or the shoulder).  Each component's median is judged from
    how many of its pixels lie below and within the range (one count over the image for all of them); only
    when those counts cannot tell is the median itself taken."""
    k = np.ones((2 * gap_px + 1, 2 * gap_px + 1), np.uint8)
    done = {0, int(lab)}
    below = upto = None
    for _ in range(rounds):
        box = mask_box(sel, gap_px)                       # the pixels within gap_px of sel lie in it
        near = cv2.dilate(sel[box].astype(np.uint8), k).astype(bool)
        added = False
        touching = np.nonzero(np.bincount(labels[box][near], minlength=len(stats)))[0]
        for other in set(touching.tolist()) - done:
            done.add(other)
            if stats[other, cv2.CC_STAT_AREA] < 4:
                continue
            if below is None:
                below = np.bincount(labels[z < z_near], minlength=len(stats))
                upto = np.bincount(labels[z <= z_far], minlength=len(stats))
            inside = _median_within(int(stats[other, cv2.CC_STAT_AREA]), below[other], upto[other])
            box = _box(stats, other)
            part = labels[box] == other
            if inside is None:
                inside = z_near <= float(np.median(z[box][part])) <= z_far
            if inside:
                sel[box] |= part
                added = True
        if not added:
            break
    return sel


def _grow(mask, z, valid):
    """Add the valid pixels next to ``mask`` whose depth lies within half a :func:`jump_threshold` of the
    depths of their masked neighbours (the silhouette's edge pixels, not the background behind them)."""
    k = np.ones((3, 3), np.uint8)
    box = mask_box(mask, 2)                               # the ring lies within a pixel of the mask
    m, zb, vb = mask[box], z[box], valid[box]
    hi = cv2.dilate(np.where(m, zb, 0.0).astype(np.float32), k)
    lo = cv2.erode(np.where(m, zb, 1e3).astype(np.float32), k)
    tol = 0.5 * jump_threshold(np.where(vb, zb, 0.0))
    ring = vb & ~m & (hi > 0) & (zb >= lo - tol) & (zb <= hi + tol)
    out = mask.copy()
    out[box] |= ring
    return out


def _clearly_not_a_person(labels, lab, box, z, Q, stats, stride, fx, sample_px=3000):
    """True when every ``k``-th row and column of a large component (about ``sample_px`` pixels of it) put
    its area or its extents (step 4) far outside a person's: a wall or the rest of the floor, rejected
    without gathering all its pixels.  Small components, and any near a limit, go to the exact tests."""
    k = int(np.sqrt(stats[lab, cv2.CC_STAT_AREA] / sample_px))
    if k < 2:
        return False
    sub = (slice(box[0].start, box[0].stop, k), slice(box[1].start, box[1].stop, k))
    sel = labels[sub] == lab
    zz, qq = z[sub][sel], Q[sub][sel]
    if len(zz) < 100:
        return False
    if float(np.sum(np.square(zz * stride / fx))) * k * k < 0.5 * MIN_AREA_M2:
        return True
    lo, hi = percentiles(qq[:, :2], [1, 99])
    v_ext, l_ext = hi[1] - lo[1], hi[0] - lo[0]
    return not (0.8 * V_EXTENT_M[0] <= v_ext <= 1.2 * V_EXTENT_M[1] and
                0.8 * L_EXTENT_M[0] <= l_ext <= 1.2 * L_EXTENT_M[1])


def _measure(lab, labels, stats, z, Q, user, stride, fx, dist):
    """Step 4's size tests and step 5's choice key of component ``lab``: (key, label, box, selection, area m²,
    median depth m, vertical and lateral extents m), or None when it is not of a person's size.  ``dist``:
    its nearest point's horizontal distance from the last hip (metres; inf beyond :data:`NEAR_HIP_M` or
    without a hip, :func:`_nearest_to_hip`)."""
    box = _box(stats, lab)
    if _clearly_not_a_person(labels, lab, box, z, Q, stats, stride, fx):
        return None
    sel = labels[box] == lab
    zz, qq = z[box][sel], Q[box][sel]
    area = float(np.sum(np.square(zz * stride / fx)))
    if area < MIN_AREA_M2:
        return None
    lo, hi = percentiles(qq[:, :2], [1, 99])                         # lateral and height extents
    v_ext, l_ext = hi[1] - lo[1], hi[0] - lo[0]
    if not (V_EXTENT_M[0] <= v_ext <= V_EXTENT_M[1] and L_EXTENT_M[0] <= l_ext <= L_EXTENT_M[1]):
        return None
    z_med = float(np.median(zz))
    short = bool(user.levelled and hi[1] < MIN_TOP_M)          # furniture: nothing reaches a head's height
    key = (short, 0, float(dist)) if dist < NEAR_HIP_M else (short, 1, z_med)
    return key, lab, box, sel, area, z_med, v_ext, l_ext


def _choose(sized, z, X, Y):
    """The smallest key of ``sized`` (:func:`_measure`'s; the first label among equal keys) that is not
    planar, as (key, (label, area, median depth, plane RMS, vertical, lateral extents)), or None.  The
    planarity test (a 5x5 median and a plane fit, the costly part) runs in that order and only until one
    passes."""
    for c in sorted(sized, key=lambda c: (c[0], c[1])):
        best = _unless_planar(c, z, X, Y)
        if best is not None:
            return best
    return None


def _unless_planar(c, z, X, Y):
    """:func:`_choose`'s answer for the measured component ``c`` when it is not planar, else None."""
    key, lab, box, sel, area, z_med, v_ext, l_ext = c
    zs = _median5(z, box)
    sm = sel & (zs > 0)
    zb = z[box][sm]
    Pm = np.column_stack([X[box][sm], Y[box][sm], zb])
    planar, rms = _planar(Pm * (zs[sm] / zb)[:, None])
    return None if planar else (key, (lab, area, z_med, rms, v_ext, l_ext))


def _nearest_to_hip(labels, Q, ph, n):
    """Per label (``n`` of them), the horizontal distance (metres, float32) of its point nearest the last hip
    ``ph`` (user frame), when that is within :data:`NEAR_HIP_M`, else inf: one pass over the image's points
    within a square of that half-width around the hip."""
    dx, dz = Q[..., 0] - ph[0], Q[..., 2] - ph[2]
    square = (np.abs(dx) < NEAR_HIP_M) & (np.abs(dz) < NEAR_HIP_M) & (labels > 0)
    d = np.hypot(dx[square], dz[square])
    close = d < NEAR_HIP_M
    nearest = np.full(n, np.inf, np.float32)
    np.minimum.at(nearest, labels[square][close], d[close])
    return nearest


def _choose_near(large, nearest, measure, z, X, Y):
    """Step 5 with a last hip: the components of ``large`` near it (``nearest`` finite) come first in the
    choice, nearest first.  They are measured in that order until one is tall and not planar: that one is
    the choice, and no other component could come before it.  Returns (the choice or None, the components
    measured, the labels not measured)."""
    near = np.isfinite(nearest[large])
    order = large[near][np.lexsort((large[near], nearest[large[near]]))]      # by distance, then label
    sized = []
    for k, lab in enumerate(order):
        c = measure(lab)
        if c is None:
            continue
        sized.append(c)
        if not c[0][0]:                                                # tall (not furniture)
            best = _unless_planar(c, z, X, Y)
            if best is not None:
                return best, sized, np.concatenate([order[k + 1:], large[~near]])
    return None, sized, large[~near]


def user_points(X, Y, z, user):
    """Per-pixel user-frame coordinates (H x W x 3 float32, metres; NaN where the depth is invalid) of the
    camera-frame images ``X``, ``Y``, ``z`` (NaN together where the depth is invalid, as
    :func:`~capture.body.floor.backproject` gives them): user.R·(p − user.origin) (cv2.transform, one pass;
    a NaN input gives NaN outputs)."""
    R, o = np.asarray(user.R, float), np.asarray(user.origin, float)
    M = np.hstack([R, (-R @ o)[:, None]]).astype(np.float32)
    return cv2.transform(np.dstack([X, Y, z]).astype(np.float32, copy=False), M)


def find_person(z, X, Y, user, stride, fx, floor_clear_m=0.06, background=None, prev_hip=None, reach_m=0.15):
    """The person's :class:`Segment` in the subsampled depth ``z`` (metres, NaN invalid), or None.

    Parameters
    ----------
    z, X, Y : numpy.ndarray
        Subsampled depth and back-projected x, y (metres, camera frame).
    user : UserFrame
        Gives "up" and, when it has a floor, heights above it.
    stride : int
        Subsampling step (pixels), for the pixel footprint.
    fx : float
        Focal length (full-resolution pixels).
    background : numpy.ndarray or None
        Background depth (metres, NaN unknown) of the same shape.
    prev_hip : numpy.ndarray or None
        Previous hip position (camera frame, metres) to follow the same person.
    reach_m : float
        How far nearer than the chosen component's 1st depth percentile an adjacent fragment may lie and
        still be added (step 6: 0.15 m for the hip; the skeleton tracker passes an arm's reach, 0.8 m).
    """
    valid = np.isfinite(z)
    Q = user_points(X, Y, z, user)
    cand = valid & ~_edges(z)
    if user.levelled:
        cand &= Q[..., 1] > floor_clear_m
    if background is not None:
        bg_ok = np.isfinite(background)
        margin = np.maximum(0.05, 3.0 * depth_sigma(np.where(bg_ok, background, 0.0)) + 0.01)
        cand &= ~bg_ok | (z < np.where(bg_ok, background, np.inf) - margin)
    cand = cv2.morphologyEx(cand.astype(np.uint8), cv2.MORPH_OPEN, np.ones((3, 3), np.uint8))
    n, labels, stats, _ = cv2.connectedComponentsWithStats(cand, connectivity=4)
    min_px = MIN_AREA_M2 / (stride * 4.5 / fx) ** 2          # a 0.08 m² patch at 4.5 m
    large = np.nonzero(stats[1:, cv2.CC_STAT_AREA] >= min_px)[0] + 1
    nearest = (_nearest_to_hip(labels, Q, user.to_user(prev_hip), n) if prev_hip is not None
               else np.full(n, np.inf, np.float32))

    def measure(lab):
        return _measure(lab, labels, stats, z, Q, user, stride, fx, nearest[lab])
    best, sized, rest = _choose_near(large, nearest, measure, z, X, Y)      # (nothing is near without a hip)
    if best is None:
        sized += [c for c in map(measure, rest) if c is not None]
        best = _choose(sized, z, X, Y)
    if best is None or best[0][0]:
        return None
    n_cand = len(sized)
    _key, (lab, area, z_med, rms, v_ext, l_ext) = best
    sel = labels == lab
    box = _box(stats, lab)
    z_near, z_far = (float(v) for v in percentiles(z[box][sel[box]], [1, 99]))
    z_near, z_far = z_near - reach_m, z_far + 0.15
    sel = _absorb(sel, labels, z, z_near, z_far, stats, lab)
    mask = cv2.morphologyEx(sel.astype(np.uint8), cv2.MORPH_CLOSE, np.ones((5, 5), np.uint8)).astype(bool)
    mask &= valid & (z <= z_far)
    mask = _grow(mask, z, valid)
    if user.levelled:
        mask &= Q[..., 1] > floor_clear_m
    return Segment(mask, area, z_med, n_cand, Q, {"plane_rms_m": rms, "vertical_m": float(v_ext),
                                                  "lateral_m": float(l_ext)})
