"""Fit the whole prop at once: one pose per root brick plus one angle per joint, from every frame's tags.

Registering brick by brick differences two noisy 3-DOF rotations per joint.
But a motor joint has one degree of freedom, and the prop is held still, so
:func:`fit_chain` fits the kinematic chain of the prop model directly to the
raw measurements of *all* frames: every detected tag corner (pixels, σ
``sigma_px``) and the depth on every tag's plane (metres, σ of the Kinect v1
model at that range, widened for the samples that share one correlation window
and for a tag whose depth scatters more than that:
:func:`capture.tags.depthfit.reliable_samples`).  Parameters:
per root brick a pose (rotation vector, translation), per jointed brick its
angle about the known motor axis.  A brick's position along the chain then
pins its parent's angle with a lever arm of centimetres, a leaf's angle comes
from its own tags against a parent pose the whole prop fixes, and every frame
adds independent sensor noise.

Robustness: a soft-L1 loss, tag sightings that still miss their corners by
more than ``reject_px`` after a first fit are dropped (a misread tag, a
reflection), and the start is the best of the roots implied by each tracked
brick at rest, so a brick whose own pose the tracker flipped cannot pull the
fit to a wrong branch.  Each brick is then also fitted on its own (6 DOF),
started at its chain pose: the tag-pose flip of a lone tag cannot happen there,
and the difference from the chain pose (swing, pivot) tells whether the brick
sits on its parent as the model says.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from scipy.optimize import least_squares
from scipy.spatial.transform import Rotation

from .geometry import invert, make_T, rotation_about

F_SCALE = 2.5


@dataclass
class TagSighting:
    """One detected tag in one frame: its layout, 4x2 corners (px) and depth samples inside it."""
    brick: str
    frame: int
    tag: object                  # capture.tags.TagLayout
    corners: np.ndarray          # 4x2 pixels, ArUco order, OpenCV convention
    uv: np.ndarray               # Nx2 pixels of the depth samples
    z: np.ndarray                # N depths (m)


@dataclass
class ChainFit:
    """The fitted prop: joint angles (degrees), root poses (camera frame), per-brick diagnostics."""
    angles: dict                         # brick id -> degrees
    T_cam_root: dict                     # root brick id -> 4x4
    T_cam_free: dict                     # brick id -> 4x4, the brick's own 6-DOF fit (None: not seen)
    angle_sigma_deg: dict                # brick id -> standard error of its angle (degrees)
    rms_px: dict                         # brick id -> corner RMS of the chain fit (pixels)
    sightings: dict                      # brick id -> tag sightings used
    rejected: int = 0                    # sightings dropped as outliers
    cost: float = float("nan")
    info: dict = field(default_factory=dict)


def _chain_T(model, bid, angles_deg):
    """T_root_brick of ``bid`` for the given joint angles (dict brick -> degrees)."""
    T = np.eye(4)
    for cid in model.chain(bid)[1:]:
        b = model.bricks[cid]
        T = T @ b.T_parent_brick
        if b.joint is not None:
            T = T @ rotation_about(b.joint.axis, b.joint.pivot, angles_deg.get(cid, 0.0))
    return T


class _Problem:
    """Residuals of the chain over the sightings, vectorised per brick."""

    def __init__(self, model, sightings, K, sigma_px, max_depth_per_tag):
        from waldo.capture.tags.depthfit import TagSamples, reliable_samples
        self.model, self.K, self.sigma_px = model, K, sigma_px
        self.roots = list(model.roots)
        self.joints = [bid for bid, b in model.bricks.items() if b.joint is not None]
        self.per_brick = {}
        for bid in model.bricks:
            ss = [s for s in sightings if s.brick == bid]
            if not ss:
                continue
            obj = np.vstack([s.tag.corners for s in ss])
            img = np.vstack([s.corners for s in ss])
            z, nb, cb, rays, wz = [], [], [], [], []
            for s in ss:
                k = np.arange(len(s.z))
                if len(k) > max_depth_per_tag:
                    k = np.linspace(0, len(s.z) - 1, max_depth_per_tag).astype(int)
                # on the tag's own plane only, each sample weighted by its reliability (correlated
                # Kinect noise, the tag's plane-fit scatter): capture.tags.depthfit.reliable_samples
                got = reliable_samples([TagSamples(s.tag, s.uv[k], s.z[k], np.asarray(s.corners, float))], K)
                if got is None:
                    continue
                zk, nbk, pbk, rk, wk, _ = got
                z.append(zk), nb.append(nbk), rays.append(rk), wz.append(wk)
                cb.append(np.einsum("ij,ij->i", nbk, pbk))
            cat = (lambda xs, shape: np.concatenate(xs) if xs else np.zeros(shape))
            self.per_brick[bid] = dict(obj=obj, img=img, rays=cat(rays, (0, 3)), z=cat(z, 0), nb=cat(nb, (0, 3)),
                                       cb=cat(cb, 0), wz=cat(wz, 0), n=len(ss))

    def unpack(self, x):
        roots = {r: make_T(Rotation.from_rotvec(x[6 * i:6 * i + 3]).as_matrix(), x[6 * i + 3:6 * i + 6])
                 for i, r in enumerate(self.roots)}
        off = 6 * len(self.roots)
        angles = {bid: float(np.degrees(x[off + i])) for i, bid in enumerate(self.joints)}
        return roots, angles

    def pack(self, roots, angles):
        x = []
        for r in self.roots:
            x += list(Rotation.from_matrix(roots[r][:3, :3]).as_rotvec()) + list(roots[r][:3, 3])
        x += [np.radians(angles.get(bid, 0.0)) for bid in self.joints]
        return np.array(x)

    def brick_residuals(self, bid, T):
        """Corner (px / σ) and depth (m / σ) residuals of brick ``bid`` at pose ``T`` (camera frame)."""
        d, K = self.per_brick[bid], self.K
        P = d["obj"] @ T[:3, :3].T + T[:3, 3]
        u = K[0, 0] * P[:, 0] / P[:, 2] + K[0, 2] - d["img"][:, 0]
        v = K[1, 1] * P[:, 1] / P[:, 2] + K[1, 2] - d["img"][:, 1]
        n = d["nb"] @ T[:3, :3].T
        num = d["cb"] + n @ T[:3, 3]
        den = np.einsum("ij,ij->i", n, d["rays"])
        with np.errstate(divide="ignore", invalid="ignore"):
            rz = np.where(np.abs(den) > 1e-6, (d["z"] - num / den) * d["wz"], 0.0)
        return np.concatenate([np.column_stack([u, v]).ravel() / self.sigma_px, rz])

    def poses(self, x):
        roots, angles = self.unpack(x)
        return {bid: roots[self.model.root_of(bid)] @ _chain_T(self.model, bid, angles) for bid in self.per_brick}

    def residuals(self, x):
        P = self.poses(x)
        return np.concatenate([self.brick_residuals(bid, P[bid]) for bid in self.per_brick])

    def x_scale(self):
        return ([0.01] * 3 + [0.001] * 3) * len(self.roots) + [0.01] * len(self.joints)


def _robust_cost(r):
    return float(np.sum(2.0 * F_SCALE ** 2 * (np.sqrt(1.0 + (r / F_SCALE) ** 2) - 1.0)))


def _solve(prob, x0):
    return least_squares(prob.residuals, x0, loss="soft_l1", f_scale=F_SCALE, x_scale=np.array(prob.x_scale()),
                         method="trf", max_nfev=60)


def _corner_rms_per_sighting(prob, sightings, poses, K):
    out = []
    for s in sightings:
        T = poses[s.brick]
        P = s.tag.corners @ T[:3, :3].T + T[:3, 3]
        uv = P[:, :2] / P[:, 2:3] * (K[0, 0], K[1, 1]) + (K[0, 2], K[1, 2])
        out.append(float(np.sqrt(np.mean(np.sum((uv - s.corners) ** 2, axis=1)))))
    return np.array(out)


def fit_chain(model, sightings, K, init_poses, sigma_px=0.35, reject_px=3.0, max_depth_per_tag=40) -> ChainFit:
    """Fit the prop model's chain to the tag sightings of all frames (see the module docstring).

    Parameters
    ----------
    model : PropModel
    sightings : list of TagSighting
    K : ndarray
        3x3 camera matrix (pixels).
    init_poses : dict
        brick id -> 4x4 T_cam_brick (e.g. the tracker's average), used to start the fit.
    sigma_px, reject_px : float
        Corner noise (pixels) and the corner RMS (pixels) beyond which a sighting is dropped.

    Raises
    ------
    ValueError
        When no brick of the model was sighted.
    """
    K = np.asarray(K, float)
    prob = _Problem(model, sightings, K, sigma_px, max_depth_per_tag)
    if not prob.per_brick:
        raise ValueError("no brick of the prop model was sighted")
    # start: for every tracked brick, the roots it implies with every joint at rest; keep the best two
    starts = []
    for bid, T in init_poses.items():
        if T is None or bid not in model.bricks:
            continue
        root = model.root_of(bid)
        roots = {r: None for r in prob.roots}
        roots[root] = T @ invert(_chain_T(model, bid, {}))
        starts.append((bid, roots))
    # roots a brick does not reach take any estimate of theirs
    full = []
    for bid, roots in starts:
        for r in prob.roots:
            if roots[r] is None:
                other = next((rr[r] for _, rr in starts if rr[r] is not None), None)
                roots[r] = other if other is not None else np.eye(4)
        x0 = prob.pack(roots, {})
        full.append((_robust_cost(prob.residuals(x0)), bid, x0))
    if not full:
        raise ValueError("no brick of the prop model has a starting pose")
    full.sort(key=lambda c: c[0])
    best = min((_solve(prob, x0) for _, _, x0 in full[:2]), key=lambda s: s.cost)
    # drop sightings that still miss their corners, then fit again
    poses = prob.poses(best.x)
    rms = _corner_rms_per_sighting(prob, sightings, poses, K)
    keep = [s for s, e in zip(sightings, rms) if e <= reject_px]
    rejected = len(sightings) - len(keep)
    if rejected:
        prob = _Problem(model, keep, K, sigma_px, max_depth_per_tag)
        best = _solve(prob, best.x)
    roots, angles = prob.unpack(best.x)
    poses = prob.poses(best.x)
    # standard errors from the Jacobian (the loss's effective residual scale)
    sig = {}
    try:
        J = best.jac
        dof = max(len(best.fun) - len(best.x), 1)
        s2 = 2.0 * best.cost / dof
        cov = np.linalg.pinv(J.T @ J) * s2
        off = 6 * len(prob.roots)
        sig = {bid: float(np.degrees(np.sqrt(max(cov[off + i, off + i], 0.0)))) for i, bid in enumerate(prob.joints)}
    except (np.linalg.LinAlgError, ValueError):
        pass
    rms_b = {}
    for bid in prob.per_brick:
        e = _corner_rms_per_sighting(prob, [s for s in keep if s.brick == bid], poses, K)
        rms_b[bid] = float(np.sqrt(np.mean(e ** 2)))
    free = {bid: _free_fit(prob, bid, poses[bid]) for bid in prob.per_brick}
    return ChainFit(angles, roots, free, sig, rms_b,
                    {bid: [s for s in keep if s.brick == bid] for bid in model.bricks},
                    rejected, float(best.cost), {"starts": [b for _, b, _ in full[:2]]})


def _free_fit(prob, bid, T0):
    """The brick's own 6-DOF pose from its sightings, started at its chain pose ``T0``."""
    def res(x):
        return prob.brick_residuals(bid, make_T(Rotation.from_rotvec(x[:3]).as_matrix() @ T0[:3, :3], T0[:3, 3] + x[3:]))
    sol = least_squares(res, np.zeros(6), loss="soft_l1", f_scale=F_SCALE,
                        x_scale=np.array([0.01, 0.01, 0.01, 0.001, 0.001, 0.001]), method="trf", max_nfev=40)
    x = sol.x
    return make_T(Rotation.from_rotvec(x[:3]).as_matrix() @ T0[:3, :3], T0[:3, 3] + x[3:])
