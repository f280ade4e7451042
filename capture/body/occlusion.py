"""How much of each joint's neighbourhood in the image a nearer surface hides (docs/body.md, *Robustness*).

A limb behind furniture has nothing to be fitted to: the fit lays it on whatever points the rest of the
model leaves (a strip of hip beside a chair's back, a hand), so the points a hidden joint's parts explain
do not show where it is.  What the image does show is that something nearer than the joint lies where the
joint projects: the pixels of a disc around the joint's projection (its part's radius plus
:data:`MARGIN_M`, at its depth) that hold a valid depth more than :data:`NEARER_M` nearer than the joint,
are not the person's mask, and are not the floor (more than :data:`FLOOR_M` above it, when the floor is
known: the floor in front of the feet is nearer than the feet).  The tracker lowers a joint's confidence
by that share (:func:`hidden_share`).
"""
from __future__ import annotations

import numpy as np

from .compiled import kernels
from .roi import depth_at

MARGIN_M = 0.06      # the disc around a joint: its part's radius plus this (metres)
NEARER_M = 0.15      # a surface this much nearer than the joint hides it (metres)
FLOOR_M = 0.10       # a point this high above the known floor is not the floor (metres)


_G = np.linspace(-1.0, 1.0, 11)
_GX, _GY = np.meshgrid(_G, _G)
_DISC = np.column_stack([_GX.ravel(), _GY.ravel()])[(_GX ** 2 + _GY ** 2).ravel() <= 1.0]   # 97 points of the unit disc


def hidden_share(obs, joints_user, radii_m, floor_known=True, compiled=None):
    """The share (0-1) of each joint's disc that a nearer surface covers, measured at 97 points of the disc
    (an 11 x 11 grid over it, whatever its size in pixels).

    Parameters
    ----------
    obs : capture.body.fit.Observation
        The frame: the mask and depth of its box (stride pixels), the whole image's depth when the box is a
        part of it (``obs.depth``), the intrinsics at the stride and the user frame.
    joints_user : numpy.ndarray
        J x 3 joint positions (metres, user frame).
    radii_m : numpy.ndarray
        J radii (metres) of the part at each joint.
    floor_known : bool
        Whether the user frame stands on a fitted floor (its y is the height above it); else no pixel is
        taken for the floor.

    compiled : bool or None
        None: the compiled loop (capture/body/compiled.py) when numba is installed; False: these numpy
        expressions, the reference the tests check it against.

    Returns
    -------
    numpy.ndarray
        J shares; 0 for a joint nearer than 0.3 m or whose disc lies outside the image.
    """
    C = obs.to_cam(np.asarray(joints_user, float))
    kern = kernels() if compiled is not False else None
    if kern is not None:
        depth = obs.depth if obs.depth is not None else np.zeros((1, 1), np.uint16)
        div = 1000.0 if np.issubdtype(depth.dtype, np.integer) else 1.0
        (r0, c0), (H, W) = obs.offset, obs.shape
        return kern[5](np.ascontiguousarray(C), np.asarray(radii_m, float), float(obs.f), float(obs.cx),
                       float(obs.cy), int(H), int(W), int(r0), int(c0), obs.z, obs.mask, depth, div, int(obs.stride),
                       obs.depth is not None, _DISC, bool(floor_known), np.asarray(obs.R_user, float),
                       np.asarray(obs.origin, float), MARGIN_M, NEARER_M, FLOOR_M)
    z = C[:, 2]
    ok = z >= 0.3
    zs = np.where(ok, z, 1.0)
    rad = (np.asarray(radii_m, float) + MARGIN_M) * obs.f / zs
    u = obs.f * C[:, 0] / zs + obs.cx
    v = obs.f * C[:, 1] / zs + obs.cy
    uu = np.rint(u[:, None] + rad[:, None] * _DISC[None, :, 0]).astype(int)
    vv = np.rint(v[:, None] + rad[:, None] * _DISC[None, :, 1]).astype(int)
    H, W = obs.shape
    (r0, c0), (bh, bw) = obs.offset, obs.mask.shape
    inside = ok[:, None] & (vv >= 0) & (vv < H) & (uu >= 0) & (uu < W)
    ib = inside & (vv >= r0) & (vv < r0 + bh) & (uu >= c0) & (uu < c0 + bw)
    zd = np.full(uu.shape, np.nan)
    inmask = np.zeros(uu.shape, bool)
    zd[ib] = obs.z[vv[ib] - r0, uu[ib] - c0]
    inmask[ib] = obs.mask[vv[ib] - r0, uu[ib] - c0]
    far = inside & ~ib
    if obs.depth is not None and far.any():            # beyond the box: the whole image's depth
        s = obs.stride
        zd[far] = depth_at(obs.depth, vv[far] * s, uu[far] * s)
    near = np.isfinite(zd) & ~inmask & (zd < z[:, None] - NEARER_M)
    if floor_known and near.any():
        zn = zd[near]
        pc = np.column_stack([(uu[near] - obs.cx) / obs.f * zn, (vv[near] - obs.cy) / obs.f * zn, zn])
        height = ((pc - obs.origin) @ obs.R_user.T)[:, 1]
        near[near] = height > FLOOR_M
    n = inside.sum(axis=1)
    return np.where(n > 0, near.sum(axis=1) / np.maximum(n, 1), 0.0)


__all__ = ["hidden_share", "MARGIN_M", "NEARER_M", "FLOOR_M"]
