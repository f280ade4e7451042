"""Coarse-to-fine tag search over one frame, guided by the bricks' previous poses.

Full-resolution AprilTag detection of a whole 640x480 frame costs ~15-30 ms on
one core with a textured background; on a 2x decimated quad search it costs a
third of that but misses tags under ~25 px (far or steeply tilted).  Every
frame :meth:`TagSearch.find` therefore (``bench/tracking.py`` times each pass)

1. projects the tags of each brick seen in the last ``max_coast`` frames at
   its predicted pose and runs the detector only inside those regions of interest
   (a box around the predicted corners, grown by ``roi_grow`` times the tag's
   size in pixels plus ``roi_pad_px`` for motion; for a brick whose prediction
   carries its last motion on (the tracker's constant-velocity prediction, see
   ``last`` in :meth:`TagSearch.find`) first a tight box, ``tight_grow`` and
   ``tight_pad_px``, and the usual box around both poses only where the tight
   one missed its tag): the **decimated** one where
   the predicted tag spans at least ``fine_below_px`` pixels (its corners are
   still refined at full resolution, and the tracker then aligns each tag's
   whole pattern, :mod:`capture.tags.refine`, which makes the decimated
   corners as good as full-resolution ones), the full-resolution one for
   smaller tags and for each predicted tag the decimated pass missed;
2. if some brick that carries tags is still missing, runs the full-resolution
   detector on the whole frame with a **high contrast floor**
   (``min_white_black_diff=contrast_wb``: 4x4 tiles whose grey range is below
   it are skipped, which prunes most background texture; a printed tag's
   black-white difference is far larger in ordinary light);
3. if one is still missing: on the first frame searched (cold), the
   **decimated** detector on the whole frame, then, if still needed, the
   full-resolution one with the library's default contrast floor (5).

While a brick stays missing after that (hidden, out of view), the search for
it is **budgeted**: instead of whole-frame passes, each frame searches one
horizontal band of the frame (``lost_bands`` bands, overlapping by
``band_margin_px``, so every tag up to about twice that tall lies whole in one
of them), cycling through the bands with the high-contrast-floor detector at
full resolution, then through them again with the decimated detector (which
finds low-contrast tags, e.g. in low light).  Every part of the frame is
searched every ``2 * lost_bands`` frames.  One band (6 bands of 80 rows plus
32 px each side: 144 of 480 rows) costs 0.1-0.2 (high contrast floor) and
0.3 (decimated) of one whole-frame pass of the decimated detector, and the
regions of interest of four 30 px tags 0.15 of it (bench/tracking.py
measures the tracker with bricks hidden).

The predictions only choose *where to look*: every pose the tracker reports
still comes from tags detected in the current frame, so a brick whose tags
are hidden is lost, never coasted.
"""
from __future__ import annotations

import numpy as np

from .detect import PupilDetector, gray


def project(T_cam_tag_corners, K):
    """Pixels (Nx2) of camera-frame points (Nx3, metres)."""
    P = T_cam_tag_corners
    return P[:, :2] / P[:, 2:3] * (K[0, 0], K[1, 1]) + (K[0, 2], K[1, 2])


def tag_boxes(brick, T_cam_brick, K, shape, grow=0.6, pad_px=24, min_cos=0.1, with_px=False):
    """Integer boxes (x0, y0, x1, y1) around the brick's tags that face the camera at pose ``T_cam_brick``.

    A tag faces the camera when the cosine between its outward normal and the
    line of sight from the tag to the camera is at least ``min_cos``.  With
    ``with_px``, (box, shortest projected edge in pixels, tag id) triples.
    """
    h, w = shape[:2]
    R, t = T_cam_brick[:3, :3], T_cam_brick[:3, 3]
    out = []
    for tag in brick.tags:
        P = tag.corners @ R.T + t
        if np.any(P[:, 2] < 0.05):
            continue
        c = P.mean(axis=0)
        n = R @ tag.T_brick_tag[:3, 2]
        if -float(n @ c) / np.linalg.norm(c) < min_cos:
            continue
        uv = project(P, K)
        lo, hi = uv.min(axis=0), uv.max(axis=0)
        g = grow * float(np.max(hi - lo)) + pad_px
        x0, y0 = np.floor(lo - g).astype(int)
        x1, y1 = np.ceil(hi + g).astype(int) + 1
        x0, y0, x1, y1 = max(x0, 0), max(y0, 0), min(x1, w), min(y1, h)
        if x1 - x0 >= 8 and y1 - y0 >= 8:
            edge = float(np.min(np.linalg.norm(uv - np.roll(uv, 1, axis=0), axis=1)))
            out.append(((x0, y0, x1, y1), edge, tag.id) if with_px else (x0, y0, x1, y1))
    return out


def merge_boxes(boxes, only_if_cheaper=False):
    """Union overlapping boxes until none overlap (every input box lies whole in one output box).

    With ``only_if_cheaper`` two overlapping boxes are joined only when their
    union has no more pixels than the two together (side by side, or one
    inside the other); boxes merely touching at a corner stay apart, each
    still holding its whole tag (a tag seen in both is reported once).
    """
    def area(b):
        return (b[2] - b[0]) * (b[3] - b[1])

    boxes = [list(b) for b in boxes]
    merged = True
    while merged:
        merged = False
        for i in range(len(boxes)):
            for j in range(i + 1, len(boxes)):
                a, b = boxes[i], boxes[j]
                if a[0] < b[2] and b[0] < a[2] and a[1] < b[3] and b[1] < a[3]:
                    u = [min(a[0], b[0]), min(a[1], b[1]), max(a[2], b[2]), max(a[3], b[3])]
                    if only_if_cheaper and area(u) > area(a) + area(b):
                        continue
                    boxes[i] = u
                    del boxes[j]
                    merged = True
                    break
            if merged:
                break
    return [tuple(b) for b in boxes]


class TagSearch:
    """The three-pass search above; ``last`` describes the passes the latest frame needed.

    Parameters
    ----------
    coarse_decimate : float
        ``quad_decimate`` of the decimated passes.
    lost_bands : int
        Bands the frame is cut into for the budgeted search of missing bricks.
    band_margin_px : int
        Overlap of neighbouring bands (pixels, each side).
    contrast_wb : int or None
        Contrast floor (grey levels) of the second pass and of the full-resolution
        bands; None skips the pass and searches the bands at full resolution
        with the default floor.
    roi_grow, roi_pad_px : float
        Region of interest around predicted tag corners: grown by this
        fraction of the tag's size in pixels, plus this many pixels.
    tight_grow, tight_pad_px : float
        The same for a pose predicted from the brick's motion (a third of the
        pixels of a 30 px tag's usual box).  A hand's acceleration of 5 m/s^2
        moves a tag 5.6 mm a frame off a constant-velocity prediction at 30 fps,
        4 px at 0.8 m; a tag the tight box misses is searched for in the usual
        box at once, in the same frame.
    fine_below_px : float
        Predicted tags with a shorter edge (pixels) are searched at full
        resolution in their region of interest: the decimated quad search misses
        many tags under ~20 px (on the calibration frames of bench/tracking.py
        it found 19 of 65 under 20 px, 35 of 44 at 20-25 px, as many as full
        resolution above 25 px; a miss is searched again at full resolution).
    **pupil
        Options for both :class:`~capture.tags.detect.PupilDetector` s.
    """

    def __init__(self, coarse_decimate=2.0, lost_bands=6, band_margin_px=32, roi_grow=0.6, roi_pad_px=24,
                 contrast_wb=60, fine_below_px=20.0, tight_grow=0.3, tight_pad_px=12, **pupil):
        self.fine = PupilDetector(quad_decimate=1.0, **pupil)
        self.coarse = PupilDetector(quad_decimate=coarse_decimate, **pupil)
        self.contrast = (None if contrast_wb is None else
                         PupilDetector(quad_decimate=1.0, **{**pupil, "min_white_black_diff": int(contrast_wb)}))
        self.lost_bands, self.band_margin_px = max(1, int(lost_bands)), int(band_margin_px)
        self.roi_grow, self.roi_pad_px = float(roi_grow), float(roi_pad_px)
        self.tight_grow, self.tight_pad_px = float(tight_grow), float(tight_pad_px)
        self.fine_below_px = float(fine_below_px)
        self._frames = 0
        self._step = 0                      # position in the budgeted search's cycle
        self.last = {}

    def find(self, image, layout, predicted, K, last=None) -> list:
        """Detections in ``image`` for the bricks of ``layout`` given {brick id: predicted T_cam_brick}.

        ``last`` is {brick id: last pose} for the bricks whose predicted pose
        carries their motion on: their tags are looked for in a tight region
        around the prediction first, and in the usual regions around the
        prediction and the last pose where the tight one missed.
        """
        g = gray(image)
        last = last or {}
        owner = {t.id: b.id for b in layout.values() for t in b.tags}
        big, small = {}, {}                 # {tag id: its boxes}, by its predicted size
        tight = {}                          # {tag id: its brick} for tags in a tight box

        def add(bid, T, grow, pad, skip=()):
            """File the boxes of ``bid``'s tags (but those in ``skip``) at pose ``T`` by size; their tag ids."""
            tids = []
            for box, edge, tid in tag_boxes(layout[bid], T, K, g.shape, grow, pad, with_px=True):
                if tid not in skip:
                    (big if edge >= self.fine_below_px else small).setdefault(tid, []).append(box)
                    tids.append(tid)
            return tids

        for bid, T in predicted.items():
            if bid in layout:
                if bid in last:
                    tight.update((tid, bid) for tid in add(bid, T, self.tight_grow, self.tight_pad_px))
                else:
                    add(bid, T, self.roi_grow, self.roi_pad_px)
        coarse_boxes = merge_boxes([b for bs in big.values() for b in bs], True)
        dets = self.coarse.detect_boxes(g, coarse_boxes) if coarse_boxes else []
        passes = ["roi"] if big or small else []
        found = {d.id for d in dets}
        missed = {bid for tid, bid in tight.items() if tid not in found}
        if missed:                          # a tight region missed its tag: the usual ones, both poses
            for tid in [tid for tid, bid in tight.items() if bid in missed and tid not in found]:
                big.pop(tid, None), small.pop(tid, None)
            wide = set()
            for bid in missed:
                for T in (predicted[bid], last[bid]):
                    wide.update(add(bid, T, self.roi_grow, self.roi_pad_px, skip=found))
            wide_boxes = merge_boxes([b for tid in wide for b in big.get(tid, ())], True)
            if wide_boxes:
                passes.append("roi-wide")
                dets = _merge(dets, self.coarse.detect_boxes(g, wide_boxes))
        boxes = merge_boxes([b for bs in (*big.values(), *small.values()) for b in bs], True)

        def missing():
            seen = {owner.get(d.id) for d in dets}
            return [b.id for b in layout.values() if b.tags and b.id not in seen]

        # every predicted tag not found yet is looked for again at full resolution, not only those of a brick
        # missed whole (a brick's pose from one of its two tags is worth less than from both): first with the
        # high contrast floor, which keeps a tag's quad whole over a textured background where the default
        # floor merges it into the texture, then with the default floor (low light)
        want = {**big, **small}
        for name, det in (("roi-contrast", self.contrast), ("roi-fine", self.fine)):
            found = {d.id for d in dets}
            fine_boxes = merge_boxes([b for tid, bs in want.items() if tid not in found for b in bs], True)
            if fine_boxes and det is not None:
                passes.append(name)
                dets = _merge(dets, det.detect_boxes(g, fine_boxes))
        cold = self._frames == 0
        self._frames += 1
        if missing() and cold:
            if self.contrast is not None:
                passes.append("contrast")
                dets = _merge(dets, self.contrast.detect(g))
            if missing():
                passes.append("coarse")
                dets = _merge(dets, self.coarse.detect(g))
            if missing():
                passes.append("full")
                dets = _merge(dets, self.fine.detect(g))
        elif missing():
            band, fine = self.band(self._step, g.shape)
            self._step = (self._step + 1) % (2 * self.lost_bands)
            det = (self.contrast or self.fine) if fine else self.coarse
            passes.append(f"band{'' if fine else '-coarse'} {band[1]}-{band[3]}")
            dets = _merge(dets, det.detect_boxes(g, [band]))
        self.last = {"passes": passes, "roi_boxes": boxes, "missing": missing()}
        return dets

    def band(self, step, shape):
        """(box (x0, y0, x1, y1), full resolution?) searched at ``step`` of the budgeted cycle."""
        h, w = shape[:2]
        n = self.lost_bands
        k = step % n
        y0 = max(0, (k * h) // n - self.band_margin_px)
        y1 = min(h, ((k + 1) * h) // n + self.band_margin_px)
        return (0, y0, w, y1), (step // n) % 2 == 0


def _merge(first, more):
    """``first`` plus the detections of ``more`` not already in it (the same tag: same id, centres within 2 px)."""
    return list(first) + [d for d in more
                          if not any(f.id == d.id and np.linalg.norm(f.center - d.center) < 2.0 for f in first)]
