"""Track every brick of a prop in RGB-D frames: detect, bundle, disambiguate, refine, smooth.

A brick is ``"tracked"`` only when at least one of its own tags was detected
and the fitted pose reprojects its corners within ``max_reprojection_px``;
otherwise it is ``"lost"`` with no pose: the tracker never guesses.

Without an explicit ``detector`` the tracker finds tags with a
:class:`~capture.tags.search.TagSearch`: full resolution inside regions of
interest around the tags of bricks tracked in the last ``max_coast`` frames,
the whole frame at quad_decimate 2 only while a brick is missing, and the
whole frame at full resolution as the last resort.  Previous poses only
decide where to look; they are never reported.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from . import depthfit, icp
from .detect import gray
from .pose import bundle_points, candidates, from_T, reprojection_rms, to_T
from .refine import refine_corners
from .search import TagSearch
from .smooth import PoseSmoother


@dataclass
class BrickPose:
    """Result for one brick in one frame (poses in the OpenCV camera frame, metres).

    ``depth_disagreement_m`` (median |measured - predicted| depth inside the
    tags) and ``flip_margin_m`` (the runner-up candidate's disagreement minus
    the winner's) are computed when first read: nothing on the tracking path
    needs them.
    """
    brick: str
    status: str                          # "tracked" or "lost"
    T_cam_brick: np.ndarray | None = None
    tags: tuple = ()
    reprojection_px: float = float("nan")
    icp_fitness: float = float("nan")
    timestamp: float = 0.0
    info: dict = field(default_factory=dict)
    depth_check: object = field(default=None, repr=False, compare=False)   # () -> (disagreement, margin)

    def _depth(self):
        if callable(self.depth_check):
            self.depth_check = tuple(float(x) for x in self.depth_check())
        return self.depth_check or (float("nan"), float("nan"))

    @property
    def depth_disagreement_m(self) -> float:
        return self._depth()[0]

    @property
    def flip_margin_m(self) -> float:
        return self._depth()[1]


DEPTH_DECISIVE = 1.0    # depth cost (soft-L1 of weighted residuals) by which one candidate must beat another


class PropTracker:
    """Track the bricks of ``layout`` frame by frame.

    Poses depend only on the current frame (plus the optional
    :class:`~capture.tags.smooth.PoseSmoother`).  With the default search
    (``detector=None``, ``search=None``) the previous frames' poses steer
    *where* tags are looked for, which makes a steady stream ~3x cheaper;
    pass ``detector`` to run that detector on every whole frame instead.
    ``max_coast`` is how many frames a lost brick's last pose still places a
    region of interest.

    ``fuse_depth``: ``True`` or ``"position"`` (default) refines the position
    with depth and keeps the corners' rotation
    (:func:`~capture.tags.depthfit.fuse_position`); ``"full"`` is the earlier
    6-parameter fusion (:func:`~capture.tags.depthfit.fuse`, with
    ``fuse_method`` ``"gn"`` or the reference ``"scipy"``), which lets
    correlated depth noise tilt the rotation; ``False`` uses depth only to
    choose between the corners' candidate poses.

    ``refine``: every detection of a layout tag has its corners aligned to
    the tag's whole pattern (:func:`~capture.tags.refine.refine_corners`)
    before the pose is fitted; the rotation then comes from those corners.
    """

    def __init__(self, layout, detector=None, use_depth=True, fuse_depth=True, use_icp=False,
                 smoother: PoseSmoother | None = None, max_reprojection_px=4.0, search: TagSearch | None = None,
                 max_coast=3, fuse_method="gn", refine=True):
        self.layout = layout
        if detector is None:
            self.search = search or TagSearch()
            self.detector = self.search.fine
        else:
            self.search, self.detector = search, detector
        self.max_coast = int(max_coast)
        self.fuse_method = fuse_method
        self.refine = bool(refine)
        self._seen = {}                  # brick id -> (frame count, last raw T_cam_brick, frame timestamp s)
        self._before = {}                # brick id -> the same for the sighting before that
        self._count = 0
        self.use_depth, self.fuse_depth, self.use_icp = use_depth, fuse_depth, use_icp
        self.smoother = smoother
        self.max_reprojection_px = float(max_reprojection_px)
        self._models = {}
        self._tag_owner = {t.id: b.id for b in layout.values() for t in b.tags}

    def _model(self, brick):
        if brick.id not in self._models:
            self._models[brick.id] = icp.MeshModel(brick.vertices, brick.faces)
        return self._models[brick.id]

    def track(self, frame, detections=None) -> dict:
        """{brick id: :class:`BrickPose`} for an ``RGBDFrame`` (color RGB uint8, depth uint16 mm)."""
        K = frame.intrinsics.matrix()
        self._count += 1
        g = gray(frame.color)
        if detections is not None:
            dets = detections
        elif self.search is not None:
            predicted, last = self.predictions(0, frame.timestamp)
            dets = self.search.find(g, self.layout, predicted, K, last)
        else:
            dets = self.detector.detect(g)
        if self.refine:
            dets = [refine_corners(g, d) if d.id in self._tag_owner else d for d in dets]
        by_brick = {}
        for d in dets:
            owner = self._tag_owner.get(d.id)
            if owner is not None:
                by_brick.setdefault(owner, []).append(d)
        out = {}
        for bid, brick in self.layout.items():
            res = self._one(brick, by_brick.get(bid, []), frame, K)
            res.timestamp = frame.timestamp
            if res.status == "tracked":
                if bid in self._seen:
                    self._before[bid] = self._seen[bid]
                self._seen[bid] = (self._count, res.T_cam_brick.copy(), float(frame.timestamp))
            if self.smoother is not None:
                res.T_cam_brick = self.smoother.update(bid, res.T_cam_brick)
            out[bid] = res
        return out

    def predictions(self, ahead=1, timestamp=None):
        """Where to look for each brick ``ahead`` frames after the last one tracked.

        Returns ``(predicted, last)``: {brick id: predicted T_cam_brick} for
        the bricks tracked in the last ``max_coast`` frames, and {brick id: its
        last pose} for those tracked in the last two frames in a row, whose
        prediction carries that frame-to-frame motion on (constant velocity);
        the others are predicted where they were last seen.  With the next
        frame's ``timestamp`` (seconds) the motion is scaled to its time step
        (a stream that skips frames, as the assistant's tracking does when it
        falls behind, makes uneven steps); without it, one step a frame.
        """
        count = self._count + ahead
        predicted, last = {}, {}
        for b, (k, T, ts) in self._seen.items():
            if count - k > self.max_coast:
                continue
            k0, T0, ts0 = self._before.get(b, (None, None, None))
            if count - k == 1 and k0 == k - 1:
                step = T @ np.linalg.inv(T0)               # the last frame's motion, camera frame
                a = (timestamp - ts) / (ts - ts0) if timestamp is not None and ts > ts0 else 1.0
                if abs(a - 1.0) > 1e-3:
                    # taken a times: rotation vector and translation times a (the translation to first
                    # order in the rotation: a search window's prediction, not a pose)
                    a = min(max(a, 0.0), 4.0)
                    rv, tv = from_T(step)
                    step = to_T(a * rv, a * tv)
                predicted[b], last[b] = step @ T, T
            else:
                predicted[b] = T
        return predicted, last

    def _one(self, brick, dets, frame, K):
        obj, img, tags = bundle_points(brick, dets)
        if not tags:
            return BrickPose(brick.id, "lost", info={"reason": "no tag of this brick detected"})
        cands = candidates(tags, obj, img, K)
        if not cands:
            return BrickPose(brick.id, "lost", info={"reason": "no pose in front of the camera"})
        info = {"candidates": len(cands)}
        samples = depthfit.tag_samples(tags, frame.depth, max_per_tag=64, even=True) if self.use_depth else []
        if samples and self.fuse_depth and self.fuse_depth != "full":
            # the depth test of each candidate compares plane tilts once its range is fitted to the
            # depth (so a small far tag's range error from its corners cannot decide)
            reliable = depthfit.reliable_samples(samples, K)
            # a candidate whose corners reproject far worse than the best one's cannot win
            rms = [reprojection_rms(c, obj, img, K) for c in cands]
            keep = [i for i, e in enumerate(rms) if e <= max(3.0 * min(rms), min(rms) + 1.0)]
            cands, rms = [cands[i] for i in keep], [rms[i] for i in keep]
            # depth decides between candidates only where it clearly tells them apart; otherwise the
            # corners do, as they would alone (correlated depth noise tilts a small tag's plane by degrees)
            fits = ([depthfit.range_fitted_cost(c, reliable) for c in cands]
                    if len(cands) > 1 and reliable is not None else [])
            dcost = [f[0] for f in fits]
            decisive = bool(fits) and max(dcost) - min(dcost) > DEPTH_DECISIVE
            order = np.argsort(dcost if decisive else rms)
            info["flip_by"] = "depth" if decisive else "corners"
            T, more = depthfit.fuse_position(cands[order[0]], obj, img, reliable if reliable is not None else [],
                                             K, rotate=self.fuse_depth == "rotate")
            info.update(more)
            Ts = [T]
            if len(order) > 1:
                Ts.append(cands[order[1]].copy())
                if fits:
                    Ts[1][:3, 3] *= fits[order[1]][1]
            check = _margin_check(Ts, samples, K)
            info["depth_checked"] = True
        elif samples:
            T, dis, second = depthfit.choose(cands, samples, K)
            info["depth_checked"] = True
            if self.fuse_depth == "full":
                T = depthfit.fuse(T, obj, img, samples, K, method=self.fuse_method)
                dis = depthfit.depth_disagreement(T, samples, K)
            check = (dis, second - dis)
        else:
            errs = [reprojection_rms(c, obj, img, K) for c in cands]
            T, check = cands[int(np.argmin(errs))], None
            info["depth_checked"] = False
        fit = float("nan")
        if self.use_icp:
            T_icp, fit, rmse, n = icp.refine(T, self._model(brick), frame.depth, K)
            before = reprojection_rms(T, obj, img, K)
            # ICP may slide along flat faces: keep it only if it still explains the corners
            if fit >= 0.5 and reprojection_rms(T_icp, obj, img, K) <= max(1.0, 1.5 * before):
                T = T_icp
                info["icp"] = "accepted"
            else:
                info["icp"] = "rejected"
            info.update(icp_rmse_m=rmse, icp_points=n)
        rep = reprojection_rms(T, obj, img, K)
        if rep > self.max_reprojection_px:
            return BrickPose(brick.id, "lost", tags=tuple(d.id for _, d in tags), reprojection_px=rep,
                             info={**info, "reason": f"corner reprojection {rep:.1f} px is too large"})
        return BrickPose(brick.id, "tracked", T, tuple(d.id for _, d in tags), rep, fit, info=info,
                         depth_check=check)


def _margin_check(Ts, samples, K):
    """A thunk for :class:`BrickPose`'s depth fields: (disagreement of Ts[0], that of Ts[1] minus it)."""
    def check():
        dis = depthfit.depth_disagreements(Ts, samples, K)
        return dis[0], (dis[1] if len(dis) > 1 else float("inf")) - dis[0]
    return check
