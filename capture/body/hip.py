"""The animator's hip centre from depth alone (no skeleton tracker, no learning).

Per frame (:meth:`HipTracker.update`):

1. **floor**: given (:class:`~capture.body.floor.Floor`, e.g. from the camera
   tilt and height) or fitted by RANSAC on the first frame that shows one, then kept
   (the camera is static); it defines the user frame and removes the floor pixels;
2. **person**: :func:`capture.body.segment.find_person` (depth-edge components of
   human size, optional background model);
3. **vertical anchor**: the top of the head H_top (the 4th highest of the
   person's points within 0.12 m of the body axis, so that a few stray pixels
   and raised hands beside the head are ignored).  The hip centre lies (1 − 0.530)·H below
   it, H being the stature: in the Drillis & Contini (1966) segment proportions
   (D. A. Winter, *Biomechanics and Motor Control of Human Movement*, 4th ed.,
   Fig. 4.1) the hip (greater trochanter) is at 0.530 H above the floor, and an
   upright trunk keeps that distance to the head top when the knees bend
   (squats).  H is given, or measured as the head-top height above the floor
   (running maximum of 15-frame medians, so it is the standing height), or the
   skeleton tracker's fitted stature when the head was never in view
   (:meth:`HipTracker.adopt_stature`), or 1.75 m.
   When the head is cut off by the image top, the hip is put at 0.530 H above the
   floor (standing assumption, confidence × 0.6); without a floor either, the
   last hip height is held for up to 1 s (× 0.3);
4. **torso band**: the person's points within ±0.04 H of the hip height; its
   lateral centre is their median; the central half of the hip width
   (0.191 H, Drillis & Contini) gives the front surface depth: the median of the
   user-frame z of those points that are not more than 10 cm in front of their
   80th percentile (a prop or hands held in front are ignored);
5. **surface → centre**: pushed back (along user +z, the person faces the camera)
   by κ·D/2, D = pelvis depth = 0.14 H (adult buttock depth is about 0.14 of
   stature in anthropometric surveys; the renderer's default) and κ = 0.957, the
   mean of √(1−u²) over |u| < ½: on an elliptic section the central half of the
   front surface lies, on average, κ·D/2 in front of the centre.  The lateral
   centre moves out with the depth along the line of sight (x·z_centre/z_front):
   a silhouette's centre lies on the ray through the body's axis;
6. **smoothing**: :class:`~capture.body.filters.OneEuro` (lag in its docstring).

Output: :class:`HipEstimate` with the hip in the camera frame (x right, y down,
z forward; metres) and the user frame (:class:`~capture.body.floor.UserFrame`:
x the person's right, y up from the floor, z away from the camera; metres).
"""
from __future__ import annotations

import time
import warnings
from collections import deque
from dataclasses import dataclass, field

import numpy as np

from .filters import DEFAULTS, OneEuro
from .floor import Floor, UserFrame, fit_floor, image_triplets
from .quantiles import percentiles
from .roi import DepthView, _depth_m
from .segment import find_person

HIP_FRACTION = 0.530        # hip height / stature (Drillis & Contini)
HIP_WIDTH = 0.191           # hip width / stature (Drillis & Contini)
PELVIS_DEPTH = 0.14         # pelvis (buttock) depth / stature
BAND_HALF = 0.04            # half height of the torso band / stature
KAPPA = 0.957               # mean of sqrt(1 - u^2) over |u| < 1/2
HEAD_HALF_WIDTH_M = 0.12
TOP_RANK = 4                # the head top is the 4th highest point (robust to a few stray pixels)
DEFAULT_STATURE_M = 1.75
CHANNELS = ("hip.x", "hip.y", "hip.z")


@dataclass
class HipEstimate:
    """The hip centre in one frame.

    Attributes
    ----------
    status : str
        ``"tracked"`` or ``"lost"`` (then ``cam``/``user`` are None and ``reason`` says why).
    cam, user : numpy.ndarray or None
        Smoothed hip centre (metres) in the camera frame and in the user frame.
    raw_cam, raw_user : numpy.ndarray or None
        The same before smoothing.
    confidence : float
        0-1: anchor weight (head 1, floor 0.6, hold 0.3) × how well the torso band is filled.
    anchor : str or None
        ``"head"``, ``"floor"`` or ``"hold"`` (module docstring, step 3).
    stature_m : float
        The stature used (metres).
    levelled : bool
        True when the user frame stands on a floor (fitted or given).
    ms : float
        Processing time of the frame (milliseconds).
    box : tuple of slice or None
        The rows and columns of the stride image the frame was worked in (capture/body/roi.py; None: the
        whole image); ``mask`` covers this box.
    """
    index: int
    t: float
    status: str
    cam: np.ndarray | None = None
    user: np.ndarray | None = None
    raw_cam: np.ndarray | None = None
    raw_user: np.ndarray | None = None
    confidence: float = 0.0
    anchor: str | None = None
    stature_m: float = DEFAULT_STATURE_M
    levelled: bool = False
    reason: str = ""
    ms: float = 0.0
    mask: np.ndarray | None = field(default=None, repr=False)
    box: tuple | None = None

    def values(self) -> dict:
        """``{"hip.x", "hip.y", "hip.z"}`` in metres (user frame), None each when lost."""
        if self.user is None:
            return {c: None for c in CHANNELS}
        return {c: float(v) for c, v in zip(CHANNELS, self.user)}

    def as_dict(self) -> dict:
        """JSON-ready summary (metres, seconds, milliseconds)."""
        r = lambda v: None if v is None else [round(float(x), 5) for x in v]    # noqa: E731
        return {"index": self.index, "t": round(self.t, 6), "status": self.status, "hip_cam": r(self.cam),
                "hip_user": r(self.user), "confidence": round(self.confidence, 3), "anchor": self.anchor,
                "stature_m": round(self.stature_m, 4), "levelled": self.levelled, "reason": self.reason,
                "ms": round(self.ms, 2)}


class HipTracker:
    """Track the hip centre in a stream of depth frames (see the module docstring).

    Parameters
    ----------
    stride : int
        Work on every ``stride``-th pixel (2: 320x240 of a 640x480 frame).
    stature_m : float or None
        The person's stature (metres); None: measured (needs a floor), else 1.75 m.
    floor : Floor or None
        The floor plane in the camera frame; None: fitted by RANSAC.
    find_floor : bool
        Look for a floor when none is given (False: the user frame is the camera's, y flipped).
    background_frames : int
        Take the first N frames as the empty scene (per-pixel median depth) and
        use it to cut the person out; those frames are reported lost.
    smooth : bool, filter_params : dict
        One-Euro smoothing and its parameters (``min_cutoff_hz``, ``beta``, ``d_cutoff_hz``).
    pelvis_depth : float
        Pelvis depth as a fraction of the stature.
    keep_mask : bool
        Attach the person mask (subsampled; inside the frame's :class:`~capture.body.roi.DepthView` box) to
        each estimate.
    roi : bool
        Work on a box around the last frame's person (capture/body/roi.py), the whole image when it is lost
        or leaves the box.
    """

    def __init__(self, stride=2, stature_m=None, floor: Floor | None = None, find_floor=True, background_frames=0,
                 smooth=True, filter_params=None, pelvis_depth=PELVIS_DEPTH, keep_mask=False, lost_reset_s=0.5,
                 roi=True):
        self.stride = int(stride)
        self.stature_given = stature_m
        self.floor, self.fit = floor, bool(find_floor)
        self.user = UserFrame(floor)
        self.background_frames = int(background_frames)
        self._bg_stack, self.background = [], None
        self.filter = OneEuro(**(filter_params or DEFAULTS)) if smooth else None
        self.pelvis_depth, self.keep_mask, self.lost_reset_s = pelvis_depth, keep_mask, lost_reset_s
        self._heights = deque(maxlen=15)
        self._stature_measured = None
        self._last = None                       # (t, hip_user_raw)
        self._rng = np.random.default_rng(0)
        self.reach_m = 0.15                     # segment.find_person: fragments this much nearer join
        self._floor_tries = 0                  # frames since the first floor search (retried every 15)
        self.roi = bool(roi)
        self.box = None                         # the next frame's box (stride-image rows, columns), None: all

    @property
    def stature_m(self) -> float:
        return self.stature_given or self._stature_measured or DEFAULT_STATURE_M

    @property
    def stature_unmeasured(self) -> bool:
        """True when no stature is given and none has been measured (the head was never in view)."""
        return self.stature_given is None and self._stature_measured is None

    def adopt_stature(self, stature_m: float):
        """Use ``stature_m`` (metres; e.g. the skeleton fit's) until the head, seen, measures a taller one."""
        self._stature_measured = float(stature_m)

    def update(self, frame) -> HipEstimate:
        """Estimate the hip in an :class:`~capture.rgbd.frames.RGBDFrame` (depth mm, intrinsics)."""
        k = frame.intrinsics
        return self.estimate(frame.depth, k.fx, k.fy, k.cx, k.cy, t=frame.timestamp, index=frame.index)

    def estimate(self, depth, fx, fy, cx, cy, t=0.0, index=0) -> HipEstimate:
        """Estimate the hip from a depth image: uint16 millimetres or float metres (0/NaN invalid)."""
        t0 = time.perf_counter()
        est = self._estimate(self.view(depth, fx, fy, cx, cy), float(t), int(index))
        est.ms = (time.perf_counter() - t0) * 1000.0
        return est

    def view(self, depth, fx, fy, cx, cy) -> DepthView:
        """The frame's :class:`~capture.body.roi.DepthView`: inside the box around the last person (``roi``)."""
        return DepthView(depth, fx, fy, cx, cy, self.stride, self.box if self.roi else None)

    def _lost(self, index, t, reason, seg=None):
        self.box = None
        if self.filter is not None and self._last is not None and t - self._last[0] > self.lost_reset_s:
            self.filter.reset()
        return HipEstimate(index, t, "lost", stature_m=self.stature_m, levelled=self.user.levelled, reason=reason,
                           mask=seg.mask if (seg is not None and self.keep_mask) else None)

    def _estimate(self, view, t, index) -> HipEstimate:
        """The hip in ``view`` (a :class:`~capture.body.roi.DepthView`; moved to the whole image when the
        background is being learnt, the floor looked for, or the person not found inside its box)."""
        fx = view.fx
        if len(self._bg_stack) < self.background_frames:
            view.to_full()
            self._bg_stack.append(view.z)
            if len(self._bg_stack) == self.background_frames:
                with warnings.catch_warnings():                  # all-NaN pixels stay NaN (unknown)
                    warnings.simplefilter("ignore", RuntimeWarning)
                    self.background = np.nanmedian(np.stack(self._bg_stack), axis=0)
            return self._lost(index, t, "learning the background")
        if self.floor is None and self.fit and self._floor_tries % 15 == 0:
            view.to_full()
            self._find_floor(view.z, view.X, view.Y)
        self._floor_tries += 1
        prev = self.user.to_cam(self._last[1]) if self._last is not None and t - self._last[0] < 1.0 else None
        seg = None
        for _ in range(2):                        # the box, then (if the person is not inside it) the whole image
            seg = find_person(view.z, view.X, view.Y, self.user, self.stride, fx,
                              background=view.crop(self.background), prev_hip=prev, reach_m=self.reach_m)
            if not view.cropped or (seg is not None and not view.touches_edge(seg.mask)):
                break
            view.to_full()
        z = view.z
        if seg is None:
            return self._lost(index, t, "no person in view")
        Q = seg.Q[seg.mask]
        axis = float(np.median(Q[:, 0]))
        head = Q[np.abs(Q[:, 0] - axis) < HEAD_HALF_WIDTH_M]
        rows = np.nonzero(seg.mask.any(axis=1))[0]
        head_cut = rows[0] + view.r0 <= 1
        H = self.stature_m
        hip_h, anchor, weight = None, None, 0.0
        if len(head) >= 10 and not head_cut:
            top = float(np.partition(head[:, 1], len(head) - TOP_RANK)[len(head) - TOP_RANK])
            top += 0.5 * float(np.median(z[seg.mask])) * self.stride / fx     # the true top lies half a row higher
            if self.user.levelled and self.stature_given is None:
                self._heights.append(top)
                if len(self._heights) >= 3 or self._stature_measured is None:
                    m = float(np.median(self._heights))
                    self._stature_measured = max(m, self._stature_measured or 0.0)
                H = self.stature_m
            hip_h, anchor, weight = top - (1.0 - HIP_FRACTION) * H, "head", 1.0
        elif self.user.levelled:
            hip_h, anchor, weight = HIP_FRACTION * H, "floor", 0.6
        elif self._last is not None and t - self._last[0] < 1.0:
            hip_h, anchor, weight = float(self._last[1][1]), "hold", 0.3
        if hip_h is None:
            return self._lost(index, t, "head not in view and no floor", seg)
        band = Q[(np.abs(Q[:, 1] - hip_h) < BAND_HALF * H) & (np.abs(Q[:, 0] - axis) < 0.35)]
        if len(band) < 10:
            return self._lost(index, t, "hip region not in view", seg)
        x0 = float(np.median(band[:, 0]))
        strip = band[np.abs(band[:, 0] - x0) < HIP_WIDTH * H / 4]
        if len(strip) < 8:
            return self._lost(index, t, "hip region not in view", seg)
        fz = strip[:, 2]
        fz = fz[fz > percentiles(fz, [80])[0] - 0.10]
        front = float(np.median(fz))
        zc = front + KAPPA * self.pelvis_depth * H / 2
        raw_user = np.array([x0 * zc / front, hip_h, zc])
        raw_cam = self.user.to_cam(raw_user)
        pix = (raw_cam[2] * self.stride / fx) ** 2
        expected = (2 * BAND_HALF * H) * (HIP_WIDTH * H) / pix
        fill = min(1.0, len(band) / (0.6 * expected))
        cam = self.filter(raw_cam, t) if self.filter is not None else raw_cam
        self._last = (t, raw_user)
        self.box = view.box_around(seg.mask, raw_cam[2])
        return HipEstimate(index, t, "tracked", cam, self.user.to_user(cam), raw_cam, raw_user, weight * fill,
                           anchor, H, self.user.levelled, mask=seg.mask if self.keep_mask else None, box=view.box)

    def _find_floor(self, z, X, Y):
        ok = np.isfinite(z)
        ok[: z.shape[0] // 3] = False                     # the floor is in the lower part of the view
        step = max(1, int(round(np.sqrt(ok.sum() / 20000.0))))   # score on about 20000 points
        ok, X, Y, z = ok[::step, ::step], X[::step, ::step], Y[::step, ::step], z[::step, ::step]
        if ok.sum() < 500:
            return
        pts = np.column_stack([X[ok], Y[ok], z[ok]])
        f = fit_floor(pts, self._rng, triplets=image_triplets(ok, self._rng, n=600))
        if f is not None:
            self.floor = f
            self.user = UserFrame(f)
