"""The animator's whole skeleton from depth alone: the 20 Kinect v1 joints and their rotations per frame.

Per frame (docs/body.md, *Skeleton*):

1. the hip tracker (capture/body/hip.py) fits the floor, cuts the person out
   and measures the stature and the hip centre;
2. the person's points (every ``stride``-th pixel of the mask, at most
   ``max_points`` at 2.5 m, more farther away: :meth:`SkeletonTracker.point_budget`) and the mask go to
   the articulated fit (capture/body/fit.py),
   started from the previous frame's pose carried on by half its last motion; at the first frame, and whenever the
   fit explains too few points ("lost"), it starts from several poses instead:
   the rest pose turned to the torso's direction, and poses whose hands reach
   for the extremities of the body's surface graph (capture/body/extremities.py),
   and keeps the best;
3. the body's dimensions: bone lengths from the stature the hip tracker
   measures (Drillis & Contini proportions), the girth fitted over the first
   frames (:meth:`SkeletonTracker._calibrate`);
4. per-joint confidence: how many points support the parts at the joint (a
   long limb part by its half at the joint), against how many its visible area
   should give, times the whole body's fit quality (0 when the shape is not a
   person's: no head, no legs, too many points unexplained), lowered where a
   nearer surface covers the joint's neighbourhood in the image
   (capture/body/occlusion.py; the body's by the mean over the joints), and
   down a leg no surer than the joint above; while the hip is hidden so, the
   fit holds the root upright (``Fitter.tilt_weight``);
5. One-Euro smoothing of every joint position (and of the rotation readings).
"""
from __future__ import annotations

import math
import time
from dataclasses import dataclass, field

import cv2
import numpy as np

from . import compiled
from .compiled import kernels as compiled_kernels
from .extremities import extremities, grid_graph
from .filters import OneEuro
from .fit import (B_TO_USER, BodyModel, BodyState, Fitter, Observation, extrapolate, part_residuals, rot_x,
                  yaw_rotation)
from .hip import HipTracker
from .occlusion import hidden_share
from .rotations import readings
from .segment import mask_box
from .skeleton import BONES, J, JOINTS, PART_BONE, PARTS, BodyDims

LOST_EXPLAINED = 0.80       # a fit explaining fewer of the points (|r| < 4 cm) is lost
EXTREMITY_CHECK = 0.97      # below this, look for hands the fit missed (else every 6th frame)
INLIER_M = 0.04             # a point lies within this of the model: explained
HIDDEN_SLOPE = 3.0          # a joint's confidence falls by this times the share of its disc a nearer surface hides
HIP_HIDDEN = 0.15           # a hip whose disc is more hidden than this: the root is held upright (Fitter.tilt_weight)
ROOT_TILT_WEIGHT = 3e-4     # that pull (per rad² of the root's tilt; the data term is a mean over the points, m²)
EXTREMITY_SPACING_M = 0.02  # the extremity graph's node spacing on the body (metres; at least every 2nd pixel)
STATURE_GRID_M = np.arange(1.45, 2.0501, 0.05)     # statures tried when the head is out of view (metres)
_TRUNK = np.array([i for i, p in enumerate(PARTS) if p[0] in ("hip", "pelvis", "chest")])
_LEG_BONES = [i for i, b in enumerate(BONES) if b[0].split(".")[0] in ("thigh", "shin")]
_ARM_PARTS = np.array([i for i, p in enumerate(PARTS) if p[0].split(".")[0] in ("upper_arm", "forearm", "hand")])
# parts at each joint (the joint is seen when one of them is), as (part, end): a long limb part shows the joint
# at its end by the half of it at that end (end 0: the part's start, 1: its end); the trunk's, the head's, a
# hand's or a foot's whole part (end -1)
_LIMBS = ("upper_arm", "forearm", "thigh", "shin")
_JOINT_PARTS = {}
for _i, _p in enumerate(PARTS):
    _b = "hip" if PART_BONE[_i] < 0 else BONES[PART_BONE[_i]][0]
    if _b == "hip":
        js = (("Hip", -1), ("Hip.L", -1), ("Hip.R", -1))
    else:
        _n, pj, cj, _par, _k = BONES[PART_BONE[_i]]
        half = _n.split(".")[0] in _LIMBS
        js = ((pj, 0 if half else -1), (cj, 1 if half else -1))
    for _j, _e in js:
        _JOINT_PARTS.setdefault(_j, []).append((_i, _e))


_JOINT_HAS_PART = np.array([[any(i == p for i, _e in _JOINT_PARTS[j]) for p in range(len(PARTS))] for j in JOINTS])
_LEG_CHAIN = [(J[f"{a}.{sd}"], J[f"{b}.{sd}"]) for sd in "LR"
              for a, b in (("Hip", "Knee"), ("Knee", "Ankle"), ("Ankle", "Foot"))]


@dataclass
class SkeletonEstimate:
    """The skeleton in one frame.

    Attributes
    ----------
    status : str
        ``"tracked"`` or ``"lost"`` (``reason`` says why).
    joints_user, joints_cam : numpy.ndarray or None
        20 x 3 smoothed joint positions (metres), user and camera frame, in :data:`JOINTS` order.
    raw_user : numpy.ndarray or None
        The same before smoothing (user frame).
    confidence : numpy.ndarray or None
        Per joint, 0-1.
    body_confidence : float
        0-1: the whole fit (fraction of points explained, human shape).
    values : dict
        ``kinect.<Joint>.rot.<a>`` (degrees) and ``kinect.<Joint>.loc.<a>`` (metres) readings.
    reinit : bool
        True when this frame's fit was started afresh (first frame or lost).
    """
    index: int
    t: float
    status: str
    joints_user: np.ndarray | None = None
    joints_cam: np.ndarray | None = None
    raw_user: np.ndarray | None = None
    confidence: np.ndarray | None = None
    body_confidence: float = 0.0
    values: dict = field(default_factory=dict)
    stature_m: float = 0.0
    reinit: bool = False
    reason: str = ""
    ms: float = 0.0
    hip: object = None

    def joint(self, name):
        return None if self.joints_user is None else self.joints_user[J[name]]

    def as_dict(self):
        d = {"index": self.index, "t": round(self.t, 6), "status": self.status, "reason": self.reason,
             "ms": round(self.ms, 2), "body_confidence": round(self.body_confidence, 3),
             "stature_m": round(self.stature_m, 3), "reinit": self.reinit}
        if self.joints_user is not None:
            d["joints"] = {n: {"user": [round(float(v), 4) for v in self.joints_user[i]],
                               "confidence": round(float(self.confidence[i]), 3)} for i, n in enumerate(JOINTS)}
            d["values"] = {k: round(v, 4) for k, v in self.values.items()}
        return d


def grow_rings(mb, vb, zb, rounds, tol_m, compiled=None):
    """Grow the mask ``mb`` (in place) by up to ``rounds`` one-pixel rings: a valid (``vb``) pixel joins when
    its depth ``zb`` (float32 metres) lies within ``tol_m`` of the range of its masked 3x3 neighbours'
    depths (pixels outside the arrays are not neighbours).  Each round tests every pixel against the mask
    as the round began, as a dilation and an erosion of the whole array would.

    Only the pixels next to the last ring are tested (next to the mask's edge, in the first round): any other has
    no new masked neighbour and fails as it did.  Rings are tens of pixels, so the rounds cost little."""
    h, w = mb.shape
    mp = np.zeros((h + 2, w + 2), bool)                               # padded: out of the crop is unmasked
    mp[1:-1, 1:-1] = mb
    zp = np.zeros(mp.shape, np.float32)
    zp[1:-1, 1:-1] = zb
    vp = np.zeros(mp.shape, bool)                                     # (the padding is never valid)
    vp[1:-1, 1:-1] = vb
    offsets = _DR * (w + 2) + _DC
    inner = cv2.erode(mp.view(np.uint8), np.ones((3, 3), np.uint8)).view(bool)
    ring = np.flatnonzero(mp & ~inner)         # the mask's edge (padded flat indices)
    kern = compiled_kernels() if compiled is not False else None
    if kern is not None:                       # capture/body/compiled.py: the same rounds, in a loop
        kern[3](mp.ravel(), vp.ravel(), zp.ravel(), ring, int(rounds), np.float32(tol_m), offsets)
        mb[...] = mp[1:-1, 1:-1]
        return mb
    seen = np.zeros(mp.size, bool)             # the pixels next to the ring, marked (sorted, unique, as read back)
    for _ in range(rounds):
        seen[(ring[:, None] + offsets).ravel()] = True
        cand = np.flatnonzero(seen)
        seen[cand] = False
        cand = cand[vp.flat[cand] & ~mp.flat[cand]]
        nb = cand[:, None] + offsets                                  # K x 9 neighbours
        on, zn = mp.flat[nb], zp.flat[nb]
        c_hi = np.where(on, zn, np.float32(0.0)).max(axis=1)
        c_lo = np.where(on, zn, np.float32(1e3)).min(axis=1)
        zc = zp.flat[cand]
        ring = cand[(c_hi > 0) & (zc >= c_lo - tol_m) & (zc <= c_hi + tol_m)]
        if not len(ring):
            break
        mp.flat[ring] = True
    mb[...] = mp[1:-1, 1:-1]
    return mb


_DR, _DC = np.meshgrid([-1, 0, 1], [-1, 0, 1], indexing="ij")
_DR, _DC = _DR.ravel(), _DC.ravel()                  # the 3x3 neighbourhood's offsets (rows, columns)


class SkeletonTracker:
    """Track the 20-joint skeleton in depth frames (module docstring).

    Parameters
    ----------
    stride : int
        Pixel step of the segmentation and of the points (2: 320x240 of a 640x480 frame).
    stature_m : float or None
        The person's height (default: measured by the hip tracker).
    floor, find_floor, background_frames
        As :class:`~capture.body.hip.HipTracker`.
    smooth : bool
        One-Euro filter on the joints and readings.
    max_points : int
        Points per frame for the fit when the hip is 2.5 m away or nearer, and at a fresh start; farther,
        a tracking frame's budget grows as the depth noise's variance does, (z / 2.5 m)⁴, up to
        ``points_cap`` (:meth:`point_budget`).
    points_cap : int
        The most points per frame at any range.
    iterations : int
        Gauss-Newton steps per frame when tracking, from the predicted pose (``predict``).
    start_iterations : int
        Gauss-Newton steps from each start pose at a fresh start (a third of them for a limb recovered from an
        extremity; two thirds at the girth calibration).
    predict : float
        The tracking fit starts from the last pose carried on by this fraction of the last frame's motion
        (:func:`~capture.body.fit.extrapolate`; 0: from the last pose itself).  Half the motion, two steps:
        as accurate on the benchmark as five steps from the last pose (docs/body.md, *Where the speed stands*).
    calibrate_frames : int
        Frames over which the girth is fitted (0: girth 1).
    roi : bool
        Work on a box around the last frame's person (capture/body/roi.py; the whole image when the person
        is lost or grows out of it).
    """

    def __init__(self, stride=2, stature_m=None, floor=None, find_floor=True, background_frames=0, smooth=True,
                 max_points=500, iterations=2, start_iterations=15, calibrate_frames=3,
                 filter_params=None, predict=0.5, points_cap=2000, roi=True):
        compiled.warm()                     # the fit's compiled tables, loaded before the first frame
        self.hip = HipTracker(stride=stride, stature_m=stature_m, floor=floor, find_floor=find_floor,
                              background_frames=background_frames, smooth=False, keep_mask=True, roi=roi)
        self.stride, self.max_points, self.iterations = int(stride), int(max_points), int(iterations)
        self.points_cap = max(int(points_cap), self.max_points)
        self.start_iterations = int(start_iterations)
        self.smooth = smooth
        fp = filter_params or {"min_cutoff_hz": 1.5, "beta": 2.0, "d_cutoff_hz": 1.0}
        self._filters = [OneEuro(**fp) for _ in JOINTS]
        self._rot_filter = OneEuro(min_cutoff_hz=1.5, beta=0.02, d_cutoff_hz=1.0)
        self.calibrate_frames = int(calibrate_frames)
        self.dims = None
        self.model = self.fitter = None
        self.state: BodyState | None = None
        self.predict = float(predict)
        self._prev = None                   # (t, state) of the frame before, when both were tracked
        self._calib = []
        self._last_t = None
        self._frames = 0

    @property
    def floor(self):
        return self.hip.floor

    @property
    def stature_m(self) -> float:
        return self.hip.stature_m

    def update(self, frame) -> SkeletonEstimate:
        k = frame.intrinsics
        return self.estimate(frame.depth, k.fx, k.fy, k.cx, k.cy, t=frame.timestamp, index=frame.index)

    def _lost(self, index, t, reason, hip=None):
        self.state = None if reason != "learning the background" else self.state
        if self.smooth and self._last_t is not None and t - self._last_t > 0.5:
            for f in self._filters:
                f.reset()
            self._rot_filter.reset()
        return SkeletonEstimate(index, t, "lost", reason=reason, stature_m=self.hip.stature_m, hip=hip)

    def estimate(self, depth, fx, fy, cx, cy, t=0.0, index=0) -> SkeletonEstimate:
        """The skeleton in a depth image (uint16 mm or float metres; 0/NaN invalid)."""
        t0 = time.perf_counter()
        view = self.hip.view(depth, fx, fy, cx, cy)
        hip = self.hip._estimate(view, float(t), int(index))
        if hip.status != "tracked" or hip.mask is None:
            est = self._lost(index, float(t), hip.reason, hip)
        else:
            est = self._track(hip, view, float(t), int(index))
        est.ms = (time.perf_counter() - t0) * 1000.0
        return est

    # ------------------------------------------------------------------ fit
    def _grow(self, mask, z, X, Y, hip_user=None, rounds=16, tol_m=0.06):
        """The hip's person mask grown through depth-continuous pixels above the floor: limbs whose steep
        depth (an arm pointing at the camera) made the segmentation's edge cut drop them."""
        user = self.hip.user
        up, lift = user.up, float(user.origin @ user.up)

        def above_floor(x, y, zz):                 # more than 6 cm above the floor (NaN, no depth: False)
            return x * up[0] + y * up[1] + zz * up[2] - lift > 0.06
        m = mask.copy()
        # a round adds at most one pixel around the mask: all of them happen inside its bounding box grown by
        # ``rounds`` pixels (and one more for the 3x3 neighbourhoods), so they are run on that crop alone;
        # valid: a depth, and (with a floor) more than 6 cm above it
        box = mask_box(mask, rounds + 1)
        zb = z[box]
        vb = np.isfinite(zb)
        if user.levelled:
            vb &= above_floor(X[box], Y[box], zb)
        grow_rings(m[box], vb, np.where(vb, zb, 0.0).astype(np.float32), rounds, tol_m)
        # arm-sized pieces in front of the body within a few pixels of it, above the hips and within an arm's
        # reach of the shoulders (an arm held towards the camera, cut off by its shadow and edge dropout)
        zb = float(np.median(z[m]))
        near = ~m & (z < zb - 0.05) & (z > zb - 1.0)                    # (NaN, no depth, compares False)
        if user.levelled:
            ii = np.flatnonzero(near)
            near.flat[ii[~above_floor(X.flat[ii], Y.flat[ii], z.flat[ii])]] = False
        if near.any() and self.hip.user.levelled and hip_user is not None:
            H = self.hip.stature_m
            shoulder = np.array([hip_user[0], hip_user[1] + 0.29 * H, hip_user[2]])
            n, lab, stats, _ = cv2.connectedComponentsWithStats(near.astype(np.uint8), connectivity=8)
            touch = cv2.dilate(m.astype(np.uint8), np.ones((15, 15), np.uint8)).astype(bool)
            for c in set(np.unique(lab[touch & near]).tolist()) - {0}:
                if stats[c, cv2.CC_STAT_AREA] < 4:
                    continue
                x0, y0, w, h = (int(v) for v in stats[c, :4])
                cb = (slice(y0, y0 + h), slice(x0, x0 + w))
                part = lab[cb] == c
                zc = z[cb][part]
                if float(np.sum((zc * self.stride / self._fx) ** 2)) >= 0.12:
                    continue
                q = self.hip.user.to_user(np.column_stack([X[cb][part], Y[cb][part], zc]))
                if (np.median(q[:, 1]) > 0.5 * H and
                        np.max(np.linalg.norm(q - shoulder, axis=1)) < 0.5 * H):
                    m[cb] |= part
        return m

    def point_budget(self, range_m):
        """How many of the person's points the fit takes with the hip ``range_m`` metres from the camera.

        A point's depth noise grows as z² (Khoshelham & Elberink 2012; :func:`~capture.body.segment.depth_sigma`),
        so a fit's variance grows as z⁴ / N: ``max_points`` up to 2.5 m, (z / 2.5 m)⁴ times as many beyond,
        at most ``points_cap``.  (A 1.95 m person 3.5 m away covers about 3300 pixels at stride 2; the
        budget there, about 1900, is most of them; docs/body.md, *Where the speed stands*.)"""
        return int(min(self.points_cap, self.max_points * max(1.0, float(range_m) / 2.5) ** 4))

    def _observation(self, mask, view, range_m=0.0):
        user = self.hip.user
        z, X, Y = view.z, view.X, view.Y
        idx = np.flatnonzero(mask)
        n = len(idx)
        budget = self.point_budget(range_m)
        if n > budget:                            # evenly spaced in the mask's row-major order
            idx = idx[np.linspace(0, n - 1, budget).astype(int)]
        P = np.column_stack([X.flat[idx], Y.flat[idx], z.flat[idx]])
        Xu = user.to_user(P)
        return Observation.build(Xu, mask, z, view.fx, view.cx, view.cy, self.stride, user.R, user.origin,
                                 (view.r0, view.c0), view.shape, view.depth if view.cropped else None), n

    def _ensure_model(self, stature):
        if self.model is None or abs(self.dims.stature - stature) > 0.03:
            arm, leg = (self.dims.arm, self.dims.leg) if self.dims else (1.0, 1.0)
            self.dims = BodyDims(stature, arm, leg, self.dims.girth if self.dims else 1.0)
            self.model = BodyModel(self.dims)
            self.fitter = Fitter(self.model)

    def _extremities(self, mask, hip, z, X, Y, H, offset=(0, 0)):
        """Geodesic extremities (capture/body/extremities.py) of the mask on a grid of every k-th pixel,
        k = :meth:`extremity_step` (twice the stride at 2.5 m and beyond; coarser nearer, where the person
        covers more pixels); the grid is the whole stride image's, for arrays cut from it at ``offset``
        (rows, columns)."""
        k = self.extremity_step(float(hip.raw_cam[2]))
        g = (slice((-offset[0]) % k, None, k), slice((-offset[1]) % k, None, k))
        m = mask[g]
        zz = z[g]
        P = np.stack([X[g], Y[g], zz], axis=-1)
        Q = np.zeros_like(P)
        Q[m] = self.hip.user.to_user(P[m])
        pts, graph = grid_graph(m, Q, zz)
        return extremities(pts, hip.raw_user, H, graph=graph)

    def extremity_step(self, range_m):
        """The extremity graph's pixel step (in stride pixels) for a hip ``range_m`` metres from the camera: the grid
        about :data:`EXTREMITY_SPACING_M` apart on the body, and never finer than every 2nd pixel (so 2 from
        2.2 m on, 3 at 2.0 m, 4 at 1.5 m at stride 2 and 525 px focal length: the graph of a person near the
        camera has about as many nodes as one at 2.5 m)."""
        spacing_px = EXTREMITY_SPACING_M * self._fx / (self.stride * max(float(range_m), 0.3))
        return max(2, int(spacing_px + 0.5))

    def _recover_limbs(self, obs, s, cost, best, part, ext):
        """Where a hand extremity lies far from the model's hand and off the model's surface (more than
        :data:`INLIER_M` from every part: a point the fit does not explain), try the arm reaching for it; keep
        the better.  An extremity on the surface is body the model already covers: no hand is missing there."""
        G, P = self.model.fk(s)
        far = {}
        for side in "LR":
            target = ext.get(f"Hand.{side}")
            if target is not None and np.linalg.norm(P[J[f"Hand.{side}"]] - target) >= 0.12:
                far[side] = np.asarray(target)
        if far:
            A, E, ex, ey = self.model.parts(s, G, P)
            r, _t = part_residuals(np.array(list(far.values())), A, E, ex, ey, self.model.ra, self.model.rb)
            far = {side: t for (side, t), ri in zip(far.items(), np.abs(r).min(axis=1)) if ri >= INLIER_M}
        for side, target in far.items():
            cand = self._reach(s, {f"Hand.{side}": target})
            c2 = self.fitter.fit(obs, cand, self.start_iterations // 3)
            if c2[1] < cost:
                s, cost, best, part = c2
        return s, cost, best, part

    def _uncross_legs(self, obs, s, cost, best, part):
        """Legs the fit left crossed (the left ankle beyond the right one across the hips' line, as a squat
        unfolded the wrong way leaves them: both legs still lie on the legs' points, so nothing reads as
        lost) are tried uncrossed, both from rest, refitted; the better fit is kept, so a person who does
        stand cross-legged keeps the crossed one."""
        _G, P = self.model.fk(s)
        if float((P[J["Ankle.L"]] - P[J["Ankle.R"]]) @ (P[J["Hip.L"]] - P[J["Hip.R"]])) >= 0.0:
            return s, cost, best, part
        cand = s.copy()
        for i in _LEG_BONES:
            cand.L[i] = np.eye(3)
            cand.hinge[i] = 0.0
        c2 = self.fitter.fit(obs, cand, self.start_iterations // 3)
        return c2 if c2[1] < cost else (s, cost, best, part)

    def _joint_radii(self):
        """Each joint's radius (metres): the largest of its parts' (the disc :func:`occlusion.hidden_share` looks in)."""
        return np.max(np.where(_JOINT_HAS_PART, np.maximum(self.model.ra, self.model.rb)[None], 0.0), axis=1)

    def _expected(self, obs, A, E, n_mask):
        """The number of a frame's points (P,) each part, fully in view, would give: its projected area at its
        depth (length with the caps times width, in stride pixels) times the share of the mask's pixels the
        points are."""
        C = obs.to_cam(0.5 * (A + E))
        Z = np.maximum(C[:, 2], 0.3)
        L = np.linalg.norm(E - A, axis=1) + 0.5 * (self.model.ra + self.model.rb)
        width = self.model.ra + self.model.rb
        frac = min(1.0, len(obs.X) / max(n_mask, 1))
        return L * width * (obs.f / Z) ** 2 * frac

    def _starts(self, obs, hip_user, H, ext):
        """Candidate start poses: rest turned to the torso's direction, and hands reaching for extremities."""
        Xu = obs.X
        band = Xu[(np.abs(Xu[:, 1] - 0.70 * H) < 0.08 * H) & (np.abs(Xu[:, 0] - hip_user[0]) < 0.25)]
        yaw = 0.0
        if len(band) > 20:
            q = band[:, [0, 2]] - band[:, [0, 2]].mean(axis=0)
            w, V = np.linalg.eigh(q.T @ q)
            ux, uz = V[:, 1]
            if ux < 0:
                ux, uz = -ux, -uz
            yaw = math.atan2(-uz, ux)
        t = np.array(hip_user, float)
        starts = []
        for dy in (0.0, math.radians(30), -math.radians(30)):
            st = BodyState(t.copy(), yaw_rotation(yaw + dy))
            starts.append(st)
        if ext:
            starts.append(self._reach(starts[0], ext))
        return starts

    def _reach(self, s0, ext):
        """``s0`` with each arm turned at the shoulder to point at the hand extremity on its side."""
        from .fit import _skew_exp
        s = s0.copy()
        G, P = self.model.fk(s)
        for side in "LR":
            target = ext.get(f"Hand.{side}")
            if target is None:
                continue
            i = [b[0] for b in BONES].index(f"upper_arm.{side}")
            k = [b[0] for b in BONES].index(f"forearm.{side}")
            sh = P[J[f"Shoulder.{side}"]]
            l1 = np.linalg.norm(P[J[f"Elbow.{side}"]] - sh)
            l2 = np.linalg.norm(P[J[f"Hand.{side}"]] - P[J[f"Elbow.{side}"]])
            dist = float(np.clip(np.linalg.norm(np.asarray(target) - sh), abs(l1 - l2) + 0.02, l1 + l2))
            phi = math.acos(np.clip((l1 * l1 + l2 * l2 - dist * dist) / (2 * l1 * l2), -1.0, 1.0))
            s.hinge[k] = max(-(math.pi - phi), math.radians(-155.0))
            s.L[k] = rot_x(s.hinge[k])
            G, P = self.model.fk(s)
            cur = P[J[f"Hand.{side}"]] - sh
            want = np.asarray(target) - sh
            if np.linalg.norm(want) < 0.1:
                continue
            a, b = cur / np.linalg.norm(cur), want / np.linalg.norm(want)
            ax = np.cross(a, b)
            sn, cs = np.linalg.norm(ax), float(a @ b)
            if sn < 1e-6:
                continue
            dR = _skew_exp(ax / sn * math.atan2(sn, cs))
            Gp = G[[bb[0] for bb in BONES].index(f"clavicle.{side}")]
            s.L[i] = Gp.T @ dR @ Gp @ s.L[i]
        return s

    def _start(self, t):
        """The fit's start: the last state carried on at the last frame's velocity (``predict`` of it)."""
        if self._prev is None or self._last_t is None or not self.predict:
            return self.state
        t0, s0 = self._prev
        dt0, dt = self._last_t - t0, t - self._last_t
        if not (dt0 > 0 and 0 < dt <= 3 * dt0):
            return self.state
        return extrapolate(s0, self.state, self.predict * dt / dt0)

    def _quality(self, obs, s):
        _s, _c, best, part = self.fitter.fit(obs, s, 0)
        return float(np.mean(best < INLIER_M)), part, best

    def _track(self, hip, view, t, index):
        H = self.hip.stature_m
        self._ensure_model(H)
        self._fx = view.fx
        mask = self._grow(hip.mask, view.z, view.X, view.Y, hip.raw_user)
        if view.touches_edge(mask):              # grown out of the box: the whole image
            hip_mask = view.paste(hip.mask)
            view.to_full()
            mask = self._grow(hip_mask, view.z, view.X, view.Y, hip.raw_user)
            hip.mask, hip.box = hip_mask, None
        self.hip.box = view.box_around(mask, hip.raw_cam[2])
        z, X, Y, at = view.z, view.X, view.Y, (view.r0, view.c0)
        reinit = self.state is None
        # a fresh start (several start poses, many steps each) keeps the near budget: its first frame stays
        # under half a second at any range
        obs, n_mask = self._observation(mask, view, 0.0 if reinit else float(hip.raw_cam[2]))
        # a hip behind furniture leaves the root's tilt to nothing but the trunk above it: hold it upright
        hip_hidden = float(hidden_share(obs, np.asarray(hip.raw_user, float)[None], [self.model.ra[0]],
                                        self.floor is not None)[0])
        self.fitter.tilt_weight = ROOT_TILT_WEIGHT if hip_hidden > HIP_HIDDEN else 0.0
        ext = None
        self._frames += 1
        if not reinit:
            s, cost, best, part = self.fitter.fit(obs, self._start(t), self.iterations)
            explained = float(np.mean(best < INLIER_M))
            if explained < LOST_EXPLAINED:
                reinit = True
            elif explained < EXTREMITY_CHECK or self._frames % 6 == 0:
                ext = self._extremities(mask, hip, z, X, Y, H, at)
                s, cost, best, part = self._recover_limbs(obs, s, cost, best, part, ext)
                explained = float(np.mean(best < INLIER_M))
            if not reinit:
                s, cost, best, part = self._uncross_legs(obs, s, cost, best, part)
                explained = float(np.mean(best < INLIER_M))
        if reinit and ext is None:
            ext = self._extremities(mask, hip, z, X, Y, H, at)
        if reinit:
            best_s, best_q = None, -1.0
            for st in self._starts(obs, hip.raw_user, H, ext) + ([s] if self.state is not None else []):
                cand, _c, bst, prt = self.fitter.fit(obs, st, self.start_iterations)
                q = (float(np.mean(bst < INLIER_M)), prt, bst)
                if q[0] > best_q:
                    best_s, best_q, qual = cand, q[0], q
            s = best_s
            explained, part, best = qual
        self._prev = None if reinit else (self._last_t, self.state)
        self.state = s
        if len(self._calib) < self.calibrate_frames:
            self._calib.append((obs, s))
            if len(self._calib) == self.calibrate_frames:
                self._calibrate()
                s = self.state
                explained, part, best = self._quality(obs, s)
        G, P = self.model.fk(s)
        conf, body, support = self._confidence(obs, s, part, best, explained, n_mask, G, P)
        if self._unseen_legs_to_rest(s, support):
            G, P = self.model.fk(s)
        joints_cam = self.hip.user.to_cam(P)
        vals = readings(G, s.R, P, JOINTS)
        raw = P.copy()
        if self.smooth:
            P = np.array([f(p, t) for f, p in zip(self._filters, P)])
            keys = [k for k in vals if ".rot." in k]
            sm = self._rot_filter(np.array([vals[k] for k in keys]), t)
            vals.update({k: float(v) for k, v in zip(keys, sm)})
            vals.update({f"kinect.{n}.loc.{a}": float(P[i, c]) for i, n in enumerate(JOINTS) for c, a in enumerate("xyz")})
            joints_cam = self.hip.user.to_cam(P)
        self._last_t = t
        status = "tracked" if body > 0.0 else "lost"
        return SkeletonEstimate(index, t, status, P, joints_cam, raw, conf, body, vals, H, reinit,
                                "" if status == "tracked" else "not a person's shape", hip=hip)

    def _confidence(self, obs, s, part, best, explained, n_mask, G, P):
        """Per-joint confidence and the body's (module docstring, step 4)."""
        A, E, ex, ey = self.model.parts(s, G, P)
        # the points within 3 cm of their part support it, but an arm's point that lies as near the trunk's
        # surface is the trunk's as much as the arm's: it does not show the arm (one the fit laid on the chest
        # or the belly, its real place hidden or out of the mask)
        cnt = best < 0.03
        arm = np.flatnonzero(cnt & np.isin(part, _ARM_PARTS))
        if len(arm):
            m = self.model
            rt, _t = part_residuals(obs.X[arm], A[_TRUNK], E[_TRUNK], ex[_TRUNK], ey[_TRUNK], m.ra[_TRUNK],
                                    m.rb[_TRUNK])
            cnt[arm[np.abs(rt).min(axis=1) < 0.03]] = False
        # counted by the half of its part each lies in: nearer its start (t < 1/2 along the axis) or its end
        pc = part[cnt]
        AB = E[pc] - A[pc]
        t = np.einsum("ij,ij->i", obs.X[cnt] - A[pc], AB) / np.maximum(np.einsum("ij,ij->i", AB, AB), 1e-9)
        n_half = np.bincount(2 * pc + (t >= 0.5), minlength=2 * len(PARTS)).reshape(-1, 2).astype(float)
        expected = self._expected(obs, A, E, n_mask)
        support = np.clip(n_half.sum(axis=1) / np.maximum(0.35 * expected, 1.0), 0.0, 1.0)
        half = np.clip(n_half / np.maximum(0.35 * 0.5 * expected, 1.0)[:, None], 0.0, 1.0)
        head = support[3]
        torso = float(np.mean(support[_TRUNK]))
        legs = float(np.mean(support[[i for i, p in enumerate(PARTS) if p[0].startswith(("thigh", "shin"))]]))
        shape = min(1.0, 2.0 * head) * min(1.0, 2.0 * torso) * min(1.0, 2.5 * legs)
        body = float(np.clip((explained - 0.6) / 0.3, 0.0, 1.0)) * shape
        conf = np.array([max(support[i] if e < 0 else half[i, e] for i, e in _JOINT_PARTS[j]) for j in JOINTS]) * body
        # a joint where a nearer surface lies (furniture) may be anywhere behind it: the points its parts
        # explain do not show where it is (module docstring, step 4)
        seen = np.clip(1.0 - HIDDEN_SLOPE * hidden_share(obs, P, self._joint_radii(), self.floor is not None),
                       0.0, 1.0)
        conf *= seen
        body *= float(np.mean(seen))               # a partly hidden person is less sure as a whole
        for a, b in _LEG_CHAIN:                    # a leg is no surer below a joint than at it
            conf[b] = min(conf[b], conf[a])
        return conf, body, support

    def _unseen_legs_to_rest(self, s, support, seen=0.15):
        """A shank (or a whole leg) that no points support goes straight (hangs at rest): hidden behind
        furniture it has nothing to be fitted to.  True when something changed."""
        changed = False
        names = [p[0] for p in PARTS]
        for side in "LR":
            thigh, shin = support[names.index(f"thigh.{side}")], support[names.index(f"shin.{side}")]
            bones = ([f"thigh.{side}", f"shin.{side}"] if thigh < seen and shin < seen
                     else [f"shin.{side}"] if shin < seen else [])
            for b in bones:
                i = [x[0] for x in BONES].index(b)
                s.L[i] = np.eye(3)
                s.hinge[i] = 0.0
                changed = True
        return changed

    def _fit_stature(self, steps=10):
        """The stature (metres) whose model, fitted to the last calibration frame (``steps`` Gauss-Newton steps
        from its pose, the hip's height scaled with the stature), explains its points best: the mean of
        min(|r|, 5 cm)² over a grid of 1.45-2.05 m, refined by the parabola through the grid's best and its
        neighbours.  For a person whose head the view cuts off, so that the hip tracker cannot measure it."""
        obs, s0 = self._calib[-1]
        base, grid, costs = self.dims, STATURE_GRID_M, []
        for H in grid:
            f = Fitter(BodyModel(BodyDims(float(H), base.arm, base.leg, base.girth)))
            s = s0.copy()
            s.t[1] *= H / base.stature
            best = f.fit(obs, s, steps)[2]
            costs.append(float(np.mean(np.minimum(best, 0.05) ** 2)))
        k = int(np.argmin(costs))
        H = float(grid[k])
        if 0 < k < len(grid) - 1:
            c0, c1, c2 = costs[k - 1:k + 2]
            den = c0 - 2.0 * c1 + c2
            if den > 0:
                H += 0.5 * (c0 - c2) / den * float(grid[1] - grid[0])
        return H

    def _calibrate(self):
        """The girth (radii and shoulder width, 0.85-1.2) that best explains the first frames' points at their
        fitted poses; the arm and leg lengths stay Drillis & Contini's for the stature.  When the hip tracker
        could not measure the stature (the head out of view), it is fitted first (:meth:`_fit_stature`),
        given to the hip tracker, and the first frames refitted with it."""
        best, best_cost = 1.0, None
        if self.hip.stature_unmeasured:
            H = self._fit_stature()
            self.hip.adopt_stature(H)
            self.dims = BodyDims(H, self.dims.arm, self.dims.leg, self.dims.girth)
            self.model = BodyModel(self.dims)
            self.fitter = Fitter(self.model)
            self._calib = [(obs, self.fitter.fit(obs, s, self.start_iterations // 3)[0]) for obs, s in self._calib]
            self.state = self._calib[-1][1]
        base = self.dims
        for girth in np.arange(0.85, 1.2001, 0.05):
            m = BodyModel(BodyDims(base.stature, base.arm, base.leg, float(girth)))
            cost = 0.0
            for obs, s in self._calib:
                A, E, ex, ey = m.parts(s)
                r, _t = part_residuals(obs.X, A, E, ex, ey, m.ra, m.rb)
                cost += float(np.mean(np.minimum(np.abs(r).min(axis=1), 0.05) ** 2))
            if best_cost is None or cost < best_cost:
                best, best_cost = float(girth), cost
        self.dims = BodyDims(base.stature, base.arm, base.leg, best)
        self.model = BodyModel(self.dims)
        self.fitter = Fitter(self.model)
        obs, _s = self._calib[-1]
        # the refit, unless it ends worse than it began (many steps let a hidden limb, or the root, wander)
        refit, cost = self.fitter.fit(obs, self.state, 2 * self.start_iterations // 3)[:2]
        if cost <= self.fitter.fit(obs, self.state, 0)[1]:
            self.state = refit


__all__ = ["SkeletonTracker", "SkeletonEstimate", "JOINTS", "B_TO_USER"]
