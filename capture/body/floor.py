"""Back-projection, the floor plane (RANSAC on depth) and the floor-aligned user frame.

Camera frame: OpenCV's (x right, y down, z forward), metres.  A floor is the
plane n·p + d = 0 with the unit normal n pointing up (towards the camera's
side), so d > 0 is the optical centre's height above the floor and n·p + d the
height of a point p.

The **user frame** (docs/body.md) is floor-aligned and right-handed like the
Kinect SDK's skeleton space: origin on the floor directly below the camera,
+y up (n), +z the camera's optical axis made horizontal (away from the
camera), +x = y × z, which is the camera's left and the right hand of a person
facing the camera.  Without a floor the origin is the optical centre and "up"
is -y of the camera (or the given tilt), so only heights lose their zero.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np


def backproject(z, fx, fy, cx, cy, stride=1):
    """(X, Y) in metres of a depth image ``z`` (metres, NaN invalid) sampled every ``stride`` pixels.

    ``z`` is the already-subsampled image; pixel (i, j) of it is full-resolution
    pixel (stride·j, stride·i).
    """
    h, w = z.shape
    u = (np.arange(w, dtype=np.float32) * stride - cx) / fx
    v = (np.arange(h, dtype=np.float32) * stride - cy) / fy
    return z * u[None, :], z * v[:, None]


@dataclass(frozen=True)
class Floor:
    """The plane n·p + d = 0 (camera frame; n unit, pointing up; d metres = camera height)."""
    normal: tuple
    d: float
    inliers: int = 0
    rms_m: float = float("nan")

    @classmethod
    def from_tilt(cls, pitch_deg: float, height_m: float, roll_deg: float = 0.0) -> "Floor":
        """The floor of a camera pitched down by ``pitch_deg`` (and rolled) at ``height_m`` above it."""
        p, r = math.radians(pitch_deg), math.radians(roll_deg)
        n = np.array([math.sin(r) * math.cos(p), -math.cos(r) * math.cos(p), -math.sin(p)])
        return cls(tuple(n / np.linalg.norm(n)), float(height_m))

    def height(self, pts) -> np.ndarray:
        """Height above the floor (metres) of Nx3 points."""
        return np.asarray(pts) @ np.asarray(self.normal) + self.d

    @property
    def pitch_deg(self) -> float:
        """Downward pitch of the camera (degrees) implied by this floor."""
        return math.degrees(math.asin(-self.normal[2]))


def image_triplets(valid, rng, n=300, spacing=(3, 10)):
    """``n`` index triplets into ``valid``'s True pixels (row-major order): a random pixel and two more
    ``spacing`` pixels above or below and beside it, so that the three usually lie on one surface (a
    floor that fills a tenth of the view is then hit by a tenth of the triplets, not a thousandth; a
    close spacing also fits a floor seen as a thin strip).  The refits of :func:`fit_floor` remove
    the noise of the short baselines."""
    h, w = valid.shape
    order = np.full(valid.shape, -1, np.int64)
    order[valid] = np.arange(int(valid.sum()))
    ii, jj = np.nonzero(valid)
    if len(ii) == 0:
        return np.zeros((0, 3), np.int64)
    k = rng.integers(0, len(ii), size=4 * n)
    di = rng.integers(spacing[0], spacing[1] + 1, size=4 * n)
    dj = rng.integers(spacing[0], spacing[1] + 1, size=4 * n) * rng.choice([-1, 1], size=4 * n)
    i1, j1 = np.clip(ii[k] - di * rng.choice([-1, 1], size=4 * n), 0, h - 1), jj[k]
    i2, j2 = ii[k], np.clip(jj[k] + dj, 0, w - 1)
    t = np.column_stack([order[ii[k], jj[k]], order[i1, j1], order[i2, j2]])
    t = t[(t >= 0).all(axis=1)]
    return t[:n]


def _plane(p3):
    n = np.cross(p3[:, 1] - p3[:, 0], p3[:, 2] - p3[:, 0])
    ln = np.linalg.norm(n, axis=1)
    ok = ln > 1e-9
    n[ok] /= ln[ok, None]
    return n, ok


def fit_floor(pts, rng=None, iterations=300, threshold_m=0.025, max_tilt_deg=35.0, min_height_m=0.2,
              min_inliers=400, triplets=None):
    """RANSAC floor of Nx3 camera-frame points (metres); None when no plane qualifies.

    Candidate planes go through ``triplets`` (Kx3 indices into ``pts``; default
    ``iterations`` random ones).  A candidate plane must face up within
    ``max_tilt_deg`` (the Kinect v1 tilt motor reaches ±27°) of the camera's -y
    axis and lie at least ``min_height_m`` below the optical centre; the one with
    the most inliers (distance < ``threshold_m``) wins and is refitted by least
    squares (SVD) on its inliers.  The threshold is a fixed distance: depth
    noise moves a point along its ray, which meets a floor seen from height h
    at range z under a grazing angle, so the point's distance from the floor
    changes by only h/z of its depth error (0.6 cm for a Kinect v1 at 3.5 m, 1 m high).
    The refits use 0.6 of the threshold, which keeps the lower edge of a wall
    and the feet out of the fit.  With many points the candidates are first ranked on about 2000 of them
    (every k-th) and only the ten best are counted on all (preemptive RANSAC, Nistér 2005).
    """
    rng = np.random.default_rng(0) if rng is None else rng
    pts = np.asarray(pts, np.float64)
    if len(pts) < max(min_inliers, 3):
        return None
    thr = np.full(len(pts), threshold_m)
    idx = rng.integers(0, len(pts), size=(iterations, 3)) if triplets is None else np.asarray(triplets)
    n, ok = _plane(pts[idx])
    flip = n[:, 1] > 0                                   # make n point up (camera -y)
    n[flip] *= -1
    d = -np.einsum("ij,ij->i", n, pts[idx[:, 0]])
    ok &= (-n[:, 1] >= math.cos(math.radians(max_tilt_deg))) & (d >= min_height_m)
    if not ok.any():
        return None
    n, d = n[ok], d[ok]
    if len(n) > 10 and len(pts) > 4000:              # preemptive scoring: every k-th point ranks the
        sub = pts[::len(pts) // 2000]                # candidates, the ten best are counted on all points
        top = np.argsort(-(np.abs(sub @ n.T + d) < threshold_m).sum(axis=0), kind="stable")[:10]
        n, d = n[top], d[top]
    counts = (np.abs(pts @ n.T + d) < thr[:, None]).sum(axis=0)
    best = int(np.argmax(counts))
    if counts[best] < min_inliers:
        return None
    inl = np.abs(pts @ n[best] + d[best]) < thr
    for shrink in (1.0, 0.6, 0.6):                       # least-squares refits with a tighter threshold
        q = pts[inl]
        c = q.mean(axis=0)
        nn = np.linalg.svd(q - c, full_matrices=False)[2][2]
        if nn[1] > 0:
            nn = -nn
        dd = -float(nn @ c)
        inl = np.abs(pts @ nn + dd) < thr * shrink
    res = pts[inl] @ nn + dd
    return Floor(tuple(float(v) for v in nn), dd, int(inl.sum()), float(np.sqrt(np.mean(res ** 2))))


class UserFrame:
    """Rotation and origin of the user frame (module docstring) in the camera frame.

    Parameters
    ----------
    floor : Floor or None
        With a floor the origin is on it below the camera; without one, ``up``
        (camera frame, default (0, -1, 0)) gives the vertical and the origin is the camera.
    """

    def __init__(self, floor: Floor | None = None, up=(0.0, -1.0, 0.0)):
        self.floor = floor
        u = np.asarray(floor.normal if floor is not None else up, float)
        u /= np.linalg.norm(u)
        f = np.array([0.0, 0.0, 1.0]) - u[2] * u
        f /= np.linalg.norm(f)
        self.R = np.vstack([np.cross(u, f), u, f])       # rows: user x, y, z axes in camera coordinates
        self.origin = -u * floor.d if floor is not None else np.zeros(3)
        self.levelled = floor is not None

    @property
    def up(self) -> np.ndarray:
        return self.R[1]

    def to_user(self, p) -> np.ndarray:
        """Camera-frame point(s) (metres) to the user frame."""
        return (np.asarray(p, float) - self.origin) @ self.R.T

    def to_cam(self, q) -> np.ndarray:
        """User-frame point(s) (metres) to the camera frame."""
        return np.asarray(q, float) @ self.R + self.origin
