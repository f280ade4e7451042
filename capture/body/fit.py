"""Articulated fit of the body model (capture/body/skeleton.py) to a person's depth points.

Gauss-Newton (Levenberg-damped) on two kinds of residual, in the user frame
(metres):

* **data**: each of the person's points against the nearest body part, the
  signed distance to the part's surface (elliptic segment: |d|·(1 − 1/ρ),
  d the offset from the axis, ρ its elliptic norm), Huber-weighted (2 cm) and
  ignored beyond 15 cm (pieces the segmentation left on);
* **silhouette**: points along every part's axis against the person's mask:
  the image distance (converted to metres at the point's depth) to the nearest
  mask pixel, counted only where the camera sees past the point (the depth there
  is more than 15 cm behind it, or invalid): a nearer surface (a chair) hides the
  part, one at its depth is body the segmentation left out, so a limb behind a
  chair is not pulled out of hiding (a sample beyond the box the frame is
  worked in is judged on the whole image: :meth:`Observation.beyond`);
* **priors**: a weak pull of every joint to rest, and, while the tracker finds
  the hip hidden, of the root upright and facing as the lower trunk does
  (:meth:`Fitter._hidden_root_prior`).

Each step moves the root (translation and rotation about the hip centre), the
ball joints (a rotation vector about the joint, world axes) and the hinges
(about the bone's x axis); a point responds to the joints above its part
(articulated ICP, Jacobian ω·((X − o) × g)).  Hinges are kept inside
:data:`~capture.body.skeleton.HINGE_LIMITS`, ball joints of the spine and neck
within 60°, the shoulders and hips within 170° and 130° of rest.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

import cv2
import numpy as np

from . import compiled as _compiled
from .roi import depth_at

from .skeleton import (ANCESTORS, BONES, DOFS, HINGE_LIMITS, J, PART_BONE, PARTS, PARENT, BodyDims,
                       part_geometry, rest_joints)

N_BONES = len(BONES)
PJ = np.array([J[b[1]] for b in BONES])
CJ = np.array([J[b[2]] for b in BONES])
_DOF_BONE = np.array([-1 if d[0] == "root" else [b[0] for b in BONES].index(d[0]) for d in DOFS])
_BALL_LIMIT_DEG = {"pelvis": 60.0, "chest": 60.0, "neck": 75.0, "upper_arm": 175.0, "thigh": 130.0}
HUBER_M, OUTLIER_M = 0.02, 0.5
_ANC_EXT = np.vstack([ANCESTORS, np.zeros((1, N_BONES), bool)])     # row -1: a root part
_MOVING = np.array([i for i, b in enumerate(BONES) if b[4] in ("ball", "hinge")])
_BALL_SEL = np.array([k for k, i in enumerate(_MOVING) if BONES[i][4] == "ball"])
_HINGE_SEL = np.array([k for k, i in enumerate(_MOVING) if BONES[i][4] == "hinge"])
_PJ_MOVING = PJ[_MOVING]
_ANC_MOVING = _ANC_EXT[:, _MOVING].astype(np.float32)                  # part's bone (row; -1 root) x moving joint
_ANC_PART = np.ascontiguousarray(_ANC_MOVING[PART_BONE])            # part x moving joint: the joint is above it
_BALL_BONES = _MOVING[_BALL_SEL]
_HINGE_BONES = _MOVING[_HINGE_SEL]
_BALL_PARENT = np.array([-1 if PARENT[i] is None else PARENT[i] for i in _BALL_BONES])


def _levels():
    """The bones by depth in the tree (how many ancestors they have): (bones, their parents (-1: the root),
    parent and child joints)."""
    depth = ANCESTORS.sum(axis=1) - 1
    out = []
    for d in range(int(depth.max()) + 1):
        b = np.nonzero(depth == d)[0]
        out.append((b, np.array([-1 if PARENT[i] is None else PARENT[i] for i in b]), PJ[b], CJ[b]))
    return tuple(out)


_LEVELS = _levels()
_FK_ORDER = np.concatenate([lv[0] for lv in _LEVELS])              # every bone after its parent
_FK_PARENT = np.array([-1 if p is None else p for p in PARENT])


def _columns():
    ball, hinge, col = [], [], 6
    for b in BONES:
        if b[4] == "ball":
            ball.append([col, col + 1, col + 2])
            col += 3
        elif b[4] == "hinge":
            hinge.append(col)
            col += 1
    return np.array(ball), np.array(hinge)


_BALL_COLS, _HINGE_COLS = _columns()
_PRIOR_DIAG = np.concatenate([_BALL_COLS.ravel(), _HINGE_COLS])
# per bone: (kind, parent bone, limit: the ball's largest turn from rest (radians), the hinge's range)
_APPLY = tuple((kind, PARENT[i],
                math.radians(_BALL_LIMIT_DEG.get(name.split(".")[0], 180.0)) if kind == "ball" else
                tuple(math.radians(v) for v in HINGE_LIMITS[name.split(".")[0]]) if kind in ("hinge", "flat")
                else None)
               for i, (name, _pj, _cj, _p, kind) in enumerate(BONES))


def cross(a, b):
    """Row-wise cross product of broadcastable (..., 3) arrays (numpy.cross without its overhead)."""
    a0, a1, a2 = a[..., 0], a[..., 1], a[..., 2]
    b0, b1, b2 = b[..., 0], b[..., 1], b[..., 2]
    return np.stack([a1 * b2 - a2 * b1, a2 * b0 - a0 * b2, a0 * b1 - a1 * b0], axis=-1)


def _skew_exp(w):
    R, _ = cv2.Rodrigues(np.asarray(w, float).reshape(3, 1))
    return R


def rotations(v):
    """Rotation matrices (K x 3 x 3) of rotation vectors ``v`` (K x 3, radians): Rodrigues' formula."""
    th = np.linalg.norm(v, axis=1)
    small = th < 1e-12
    k = v / np.where(small, 1.0, th)[:, None]
    Kx = np.zeros((len(v), 3, 3))
    Kx[:, 0, 1], Kx[:, 0, 2], Kx[:, 1, 2] = -k[:, 2], k[:, 1], -k[:, 0]
    Kx[:, 1, 0], Kx[:, 2, 0], Kx[:, 2, 1] = k[:, 2], -k[:, 1], k[:, 0]
    sn, cs = np.sin(th)[:, None, None], (1.0 - np.cos(th))[:, None, None]
    return np.eye(3) + sn * Kx + cs * (Kx @ Kx)


def rotvecs(R):
    """Rotation vectors (K x 3, radians) of rotation matrices ``R`` (K x 3 x 3); within 1e-4 rad of a half
    turn, where the skew part vanishes, cv2.Rodrigues."""
    cs = np.clip(0.5 * (np.trace(R, axis1=1, axis2=2) - 1.0), -1.0, 1.0)
    th = np.arccos(cs)
    w = np.stack([R[:, 2, 1] - R[:, 1, 2], R[:, 0, 2] - R[:, 2, 0], R[:, 1, 0] - R[:, 0, 1]], axis=1)
    sn = np.sin(th)
    f = np.where(th < 1e-6, 0.5, th / (2.0 * np.maximum(sn, 1e-12)))
    v = w * f[:, None]
    for i in np.nonzero(th > math.pi - 1e-4)[0]:
        v[i] = cv2.Rodrigues(np.ascontiguousarray(R[i]))[0].ravel()
    return v


def rot_x(a):
    c, s = math.cos(a), math.sin(a)
    return np.array([[1, 0, 0], [0, c, -s], [0, s, c]], float)


@dataclass
class BodyState:
    """Root position ``t`` (user frame, metres), root rotation ``R`` (body frame B -> user), per-bone local
    rotations ``L`` (N_BONES x 3 x 3, relative to the parent, identity at rest) and hinge angles (radians)."""
    t: np.ndarray
    R: np.ndarray
    L: np.ndarray = field(default_factory=lambda: np.tile(np.eye(3), (N_BONES, 1, 1)))
    hinge: np.ndarray = field(default_factory=lambda: np.zeros(N_BONES))

    def copy(self):
        return BodyState(self.t.copy(), self.R.copy(), self.L.copy(), self.hinge.copy())


#: body frame B (x left, y back, z up) in the user frame (x the person's right when facing the camera, y up,
#: z away from the camera): the rotation of a person facing the camera
B_TO_USER = np.array([[-1.0, 0, 0], [0, 0, 1.0], [0, 1.0, 0]])


def yaw_rotation(yaw_rad):
    """Root rotation of a person facing the camera turned by ``yaw_rad`` to their left (about up)."""
    c, s = math.cos(yaw_rad), math.sin(yaw_rad)
    return B_TO_USER @ np.array([[c, -s, 0], [s, c, 0], [0, 0, 1.0]])


class BodyModel:
    """Forward kinematics and part geometry of one person (:class:`~capture.body.skeleton.BodyDims`)."""

    def __init__(self, dims: BodyDims):
        self.dims = dims
        self.rest = rest_joints(dims)
        self.A, self.E, self.ra, self.rb = part_geometry(dims, self.rest)
        self.part_pivot = np.array([J["Hip"] if b < 0 else PJ[b] for b in PART_BONE])
        self.offsets = self.rest[CJ] - self.rest[PJ]

    def fk(self, s: BodyState, compiled=None):
        """(G: N_BONES x 3 x 3 world bone rotations, P: 20 x 3 joint positions), user frame (compiled:
        capture/body/compiled.py; ``compiled=False``: numpy's, a level of the tree at a time)."""
        kern = _compiled.kernels() if compiled is not False else None
        if kern is not None:
            return kern[2](np.ascontiguousarray(s.R, float), np.ascontiguousarray(s.t, float),
                           np.ascontiguousarray(s.L, float), self.offsets, _FK_ORDER, _FK_PARENT, PJ, CJ,
                           len(self.rest), J["Hip"])
        G = np.empty((N_BONES + 1, 3, 3))             # row -1: the root's rotation (the parent of the roots)
        G[-1] = s.R
        P = np.empty((len(self.rest), 3))
        P[J["Hip"]] = s.t
        for bones, parents, pj, cj in _LEVELS:        # a level's parents are all in the levels before it
            Gi = G[parents] @ s.L[bones]
            G[bones] = Gi
            P[cj] = P[pj] + np.einsum("kij,kj->ki", Gi, self.offsets[bones])
        return G[:-1], P

    def parts(self, s: BodyState, G=None, P=None):
        """World (A, E, ex, ey) of every part: start, end points and cross-section axes (P x 3 each)."""
        if G is None:
            G, P = self.fk(s)
        Gp = np.concatenate([s.R[None], G])[PART_BONE + 1]
        piv_rest = self.rest[self.part_pivot]
        piv = P[self.part_pivot]
        A = piv + np.einsum("pij,pj->pi", Gp, self.A - piv_rest)
        E = piv + np.einsum("pij,pj->pi", Gp, self.E - piv_rest)
        return A, E, Gp[:, :, 0], Gp[:, :, 1]


def _part_frame(A, E, ex, ey, ra, rb, dt):
    """The parts' terms of :func:`part_residuals`' table: their centroid ``o``, the axes (5 x P x 3: u,
    ex, ey, v1, v2) and the 11 x P constants (A·u, A·ex, A·ey, A·v1, A·v2 about ``o``, u·ex / ra,
    u·ey / rb, 1 / ra, 1 / rb, the axis length, 2 / (ra + rb)) in precision ``dt``."""
    o = A.mean(axis=0)
    A, E = A - o, E - o
    u = E - A
    L = np.linalg.norm(u, axis=1)
    u = u / L[:, None]
    v1 = ex - np.einsum("pc,pc->p", ex, u)[:, None] * u
    v1 /= np.linalg.norm(v1, axis=1)[:, None]
    v2 = np.column_stack([u[:, 1] * v1[:, 2] - u[:, 2] * v1[:, 1], u[:, 2] * v1[:, 0] - u[:, 0] * v1[:, 2],
                          u[:, 0] * v1[:, 1] - u[:, 1] * v1[:, 0]])                 # u × v1
    W5 = np.stack([u, ex, ey, v1, v2])                                  # 5 x P x 3
    uxy = np.einsum("kpc,pc->kp", W5[1:3], u)                           # u·ex, u·ey
    c = np.concatenate([np.einsum("kpc,pc->kp", W5, A), [uxy[0] / ra, uxy[1] / rb, 1.0 / ra, 1.0 / rb, L,
                                                         2.0 / (ra + rb)]]).astype(dt)
    return o, W5, c


def part_residuals(X, A, E, ex, ey, ra, rb, compiled=None):
    """Signed surface distances (N x P, metres) of points ``X`` (N x 3) to every part, and the points'
    positions along the part axes (N x P, metres, clipped to the segment).

    Every term is a dot product of a point with a part's axis u, its cross-section axes or an orthonormal
    pair (v1, v2) across the axis, so the whole N x P table comes from one (N x 3) @ (3 x 5P) product: with
    q = X − A and t the clipped q·u, |d|² = (q·u − t)² + (q·v1)² + (q·v2)² (a sum of squares: no
    cancellation near the axis); d·ex = q·ex − t·(u·ex), the same for ey; d·u = q·u − t.  The table is
    computed in ``X``'s precision: float32 for an :class:`Observation`'s points, whose N x P temporaries,
    half the size, stay in a core's cache; the part geometry is reduced to it after its float64 per-part
    terms, and taken about the parts' centroid, so the coordinates are a metre across, not 4 m."""
    dt = np.dtype(np.float32 if X.dtype == np.float32 else np.float64)
    o, W5, c = _part_frame(A, E, ex, ey, ra, rb, dt)
    Pn = len(A)
    kern = _compiled.kernels() if dt == np.float32 and compiled is not False else None
    if kern is not None:                                                # capture/body/compiled.py
        Wc = np.ascontiguousarray(W5.transpose(2, 0, 1), np.float32)    # 3 x 5 x P
        return kern[0](np.ascontiguousarray(X), o.astype(np.float32), Wc[0], Wc[1], Wc[2], c)
    if compiled:
        raise RuntimeError("numba is not installed: the compiled residual table is not available")
    X = X - o.astype(dt)
    W = W5.reshape(-1, 3).astype(dt)                                    # 5P x 3
    XW = X @ W.T                                                        # N x 5P
    qu = XW[:, :Pn] - c[0]
    t = np.minimum(np.maximum(qu, dt.type(0.0)), c[9])
    du = qu - t
    d1 = XW[:, 3 * Pn:4 * Pn] - c[3]
    d2 = XW[:, 4 * Pn:] - c[4]
    dn = du * du
    dn += d1 * d1
    dn += d2 * d2
    np.sqrt(dn, out=dn)
    dn += dt.type(1e-9)
    dx = (XW[:, Pn:2 * Pn] - c[1]) * c[7] - t * c[5]
    dy = (XW[:, 2 * Pn:3 * Pn] - c[2]) * c[8] - t * c[6]
    dz = du * c[10]
    rho = dx * dx
    rho += dy * dy
    rho += dz * dz
    np.sqrt(rho, out=rho)
    rho += dt.type(1e-9)
    return dn * (1.0 - 1.0 / rho), t


def nearest_part(X, A, E, ex, ey, ra, rb, compiled=None):
    """Each point's nearest part and what the fit's step needs of it, without the N x P table: (part (N,),
    the first of the parts with the smallest |signed distance|; that signed distance (N,, metres); the
    point's offset from that part's axis (N x 3, metres) and its length (N,)): what :func:`part_residuals`,
    the table's argmin and :func:`nearest_offsets` give (compiled for float32 points,
    capture/body/compiled.py; numpy's path otherwise, or with ``compiled=False``)."""
    dt = np.dtype(np.float32 if X.dtype == np.float32 else np.float64)
    kern = _compiled.kernels() if dt == np.float32 and compiled is not False else None
    if kern is not None:
        o, W5, c = _part_frame(A, E, ex, ey, ra, rb, dt)
        Wc = np.ascontiguousarray(W5.transpose(2, 0, 1), np.float32)
        return kern[4](np.ascontiguousarray(X), o.astype(np.float32), Wc[0], Wc[1], Wc[2], c,
                       np.ascontiguousarray(A - o, np.float32))
    r_all, t = part_residuals(X, A, E, ex, ey, ra, rb, compiled=compiled)
    part = np.argmin(np.abs(r_all), axis=1)
    d, dn = nearest_offsets(X, A, E, t, part)
    return part, r_all[np.arange(len(X)), part], d, dn


def nearest_offsets(X, A, E, t, part):
    """Offsets (N x 3, metres) of points ``X`` from the axis of their part ``part`` (N,), at the clipped axis
    positions ``t`` (N x P) :func:`part_residuals` returned, and their lengths (N,)."""
    u = E[part] - A[part]
    u /= np.linalg.norm(u, axis=1)[:, None]
    d = X - A[part] - t[np.arange(len(X)), part][:, None] * u
    return d, np.linalg.norm(d, axis=1) + 1e-9


@dataclass
class Observation:
    """One frame's person: points ``X`` (N x 3, user frame), the mask (stride image, or a box of it), its
    distance transform (pixels, float32), the depth (metres, NaN invalid), camera intrinsics at the stride
    (of the whole image), the user frame, and where the box lies: its corner ``offset`` (rows, columns) in
    the whole stride image of ``shape``."""
    X: np.ndarray
    mask: np.ndarray
    dt: np.ndarray
    z: np.ndarray
    f: float
    cx: float
    cy: float
    R_user: np.ndarray
    origin: np.ndarray
    offset: tuple = (0, 0)
    shape: tuple | None = None
    depth: np.ndarray | None = None
    stride: int = 1

    @classmethod
    def build(cls, X, mask, z, fx, cx, cy, stride, R_user, origin, offset=(0, 0), shape=None, depth=None):
        """``depth``: the whole full-resolution depth image (uint16 millimetres or float metres) when ``mask``
        is a box of the stride image, for the silhouette samples beyond the box (:meth:`beyond`)."""
        dt = cv2.distanceTransform((~mask).astype(np.uint8), cv2.DIST_L2, 3)
        return cls(np.asarray(X, np.float32), mask, dt, z, fx / stride, cx / stride, cy / stride,
                   np.asarray(R_user), np.asarray(origin), tuple(offset), tuple(shape or mask.shape),
                   depth, int(stride))

    def beyond(self, u, v):
        """Silhouette samples at whole-stride-image pixels (``u``, ``v``; inside the image) that lie beyond the
        box: (depth there (metres, NaN invalid), distance to the mask (pixels), its gradient (x, y)).  The mask
        lies inside the box, so the distance is the least, over the box's border pixels b, of the distance
        transform at b plus the straight distance from b; the depth is read from the whole image (a chair
        beside the box still hides a limb behind it)."""
        (r0, c0), (h, w) = self.offset, self.mask.shape
        rr = np.arange(h)
        cc = np.arange(w)
        br = np.concatenate([np.zeros(w, int), np.full(w, h - 1), rr, rr])
        bc = np.concatenate([cc, cc, np.zeros(h, int), np.full(h, w - 1)])
        du = u[:, None] - (bc + c0)[None, :]
        dv = v[:, None] - (br + r0)[None, :]
        run = np.hypot(du, dv)
        tot = self.dt[br, bc][None, :] + run
        k = np.argmin(tot, axis=1)
        i = np.arange(len(u))
        n = np.maximum(run[i, k], 1e-9)
        s = self.stride
        ri = np.clip(np.rint(v).astype(int) * s, 0, self.depth.shape[0] - 1)
        ci = np.clip(np.rint(u).astype(int) * s, 0, self.depth.shape[1] - 1)
        return depth_at(self.depth, ri, ci), tot[i, k], du[i, k] / n, dv[i, k] / n

    def gradient(self, vi, ui):
        """The distance transform's gradient (x, y; pixels per pixel) at pixels (``vi``, ``ui``): the 3x3
        Sobel filter / 8 with the image's border reflected (cv2.Sobel's default), taken at those pixels alone
        (the silhouette samples: tens, not the whole image)."""
        h, w = self.dt.shape
        r = [_reflect(vi + k, h) for k in (-1, 0, 1)]
        c = [_reflect(ui + k, w) for k in (-1, 0, 1)]
        D = {(a, b): self.dt[r[a], c[b]].astype(np.float64) for a in range(3) for b in range(3) if (a, b) != (1, 1)}
        gx = ((D[0, 2] - D[0, 0]) + 2.0 * (D[1, 2] - D[1, 0]) + (D[2, 2] - D[2, 0])) / 8.0
        gy = ((D[2, 0] - D[0, 0]) + 2.0 * (D[2, 1] - D[0, 1]) + (D[2, 2] - D[0, 2])) / 8.0
        return gx, gy

    def to_cam(self, Xu):
        return Xu @ self.R_user + self.origin


def _reflect(i, n):
    """Indices ``i`` (at most one beyond either end) reflected into 0..n-1 about the end pixels (..., 1, 0, 1, ...)."""
    i = np.abs(i)
    return np.where(i > n - 1, 2 * (n - 1) - i, i)


SIL_SAMPLES = np.array([0.0, 0.5, 1.0])


class Fitter:
    """Gauss-Newton fit of a :class:`BodyModel` to an :class:`Observation` (module docstring)."""

    def __init__(self, model: BodyModel, sil_weight=0.5, damping=1e-3, rest_weight=1e-5, tilt_weight=0.0):
        self.model = model
        self.sil_weight, self.damping, self.rest_weight = sil_weight, damping, rest_weight
        self.tilt_weight = tilt_weight
        self.last_cost = None

    def _sil(self, obs, A, E):
        S = (A[:, None, :] + SIL_SAMPLES[None, :, None] * (E - A)[:, None, :]).reshape(-1, 3)
        part = np.repeat(np.arange(len(A)), len(SIL_SAMPLES))
        C = obs.to_cam(S)
        Z = np.maximum(C[:, 2], 0.3)
        u = obs.f * C[:, 0] / Z + obs.cx                              # the whole stride image's pixels
        v = obs.f * C[:, 1] / Z + obs.cy
        h, w = obs.shape
        outside = (u < 0) | (u > w - 1) | (v < 0) | (v > h - 1)
        (r0, c0), (h, w) = obs.offset, obs.mask.shape                 # the box's
        ui0, vi0 = np.rint(u).astype(int) - c0, np.rint(v).astype(int) - r0
        ui, vi = np.clip(ui0, 0, w - 1), np.clip(vi0, 0, h - 1)
        zd = obs.z[vi, ui]
        inmask = obs.mask[vi, ui]
        dpx = obs.dt[vi, ui]
        gx, gy = obs.gradient(vi, ui)
        out_box = ((ui0 != ui) | (vi0 != vi)) & ~outside
        if obs.depth is not None and out_box.any():                   # beyond the box: as in the whole image
            zd = zd.astype(np.float64)
            dpx = dpx.astype(np.float64)
            zb, db, bx, by = obs.beyond(u[out_box], v[out_box])
            zd[out_box], dpx[out_box], gx[out_box], gy[out_box] = zb, db, bx, by
            inmask = inmask & ~out_box
        # only seeing past the point (the background, or nothing in range) says the part is not there: a
        # nearer surface hides it, one at its depth is a piece of the body the segmentation left out
        occluded = np.isfinite(zd) & (zd < Z + 0.15) & ~inmask
        k = ~(occluded | outside)
        dt = dpx * Z / obs.f
        g_cam = np.column_stack([gx, gy, -(gx * C[:, 0] + gy * C[:, 1]) / Z])
        g = g_cam @ obs.R_user.T
        return S[k], part[k], dt[k], g[k]

    def _jacobian(self, X, g, part, sign, G, P, s, compiled=None):
        """N x D Jacobian of residuals at points ``X`` with gradients ``g`` (rows), parts ``part`` and signs
        ``sign`` (N,: −1 data, +1 silhouette), in ``X``'s precision (float32 in :meth:`step`).  A ball
        joint's columns are (X − o) × g, a hinge's that projected on its axis, zero where the joint is not
        above the point's part; the cross products are taken component by component as N x K outer products
        (K moving joints)."""
        n, dt = len(X), X.dtype
        kern = _compiled.kernels() if dt == np.float32 and compiled is not False else None
        if kern is not None:                                            # capture/body/compiled.py
            return kern[1](np.ascontiguousarray(X), np.ascontiguousarray(g, np.float32), part,
                           np.ascontiguousarray(sign, np.float32), s.t.astype(np.float32),
                           P[_PJ_MOVING].astype(np.float32), _ANC_PART, _BALL_SEL, _BALL_COLS, _HINGE_SEL, _HINGE_COLS,
                           G[_MOVING[_HINGE_SEL], :, 0].astype(np.float32), len(DOFS))
        if compiled:
            raise RuntimeError("numba is not installed: the compiled Jacobian is not available")
        sg = sign[:, None]
        Xg = cross(X, g)
        Jm = np.empty((n, len(DOFS)), dt)
        Jm[:, 0:3] = sg * g                  # data (sign -1): dr = -n·δt; silhouette (+1): dr = g·δt
        Jm[:, 3:6] = sg * (Xg - cross(s.t[None].astype(dt), g))
        O = P[_PJ_MOVING].astype(dt)                                # joint centres of the moving bones
        m = _ANC_MOVING[PART_BONE[part]] * sg                       # N x K: the joint is above the part
        g0, g1, g2 = g[:, 0:1], g[:, 1:2], g[:, 2:3]
        o0, o1, o2 = O[:, 0], O[:, 1], O[:, 2]
        C = ((Xg[:, 0:1] - (g2 * o1 - g1 * o2)) * m,                 # ((X - o) x g)_c, N x K each
             (Xg[:, 1:2] - (g0 * o2 - g2 * o0)) * m,
             (Xg[:, 2:3] - (g1 * o0 - g0 * o1)) * m)
        for c in range(3):
            Jm[:, _BALL_COLS[:, c]] = C[c][:, _BALL_SEL]
        ax = G[_MOVING[_HINGE_SEL], :, 0].astype(dt)
        Jm[:, _HINGE_COLS] = sum(C[c][:, _HINGE_SEL] * ax[:, c] for c in range(3))
        return Jm

    def step(self, obs, s: BodyState):
        """One damped Gauss-Newton step; returns (new state, cost before the step, per-point residuals)."""
        G, P = self.model.fk(s)
        A, E, ex, ey = self.model.parts(s, G, P)
        part, r, d, dn = nearest_part(obs.X, A, E, ex, ey, self.model.ra, self.model.rb)
        nd = len(obs.X)
        a = np.abs(r)
        w = np.where(a < HUBER_M, 1.0, HUBER_M / np.maximum(a, 1e-9))
        w[a > OUTLIER_M] = 0.0
        # data: the point is fixed, the model moves (sign -1), the residual grows along the offset's
        # direction; silhouette (+1): the sample moves with the model along the mask's distance gradient
        S, sp, rs, gs = self._sil(obs, A, E)
        scale = 1.0 / max(nd, 1)
        sw2 = self.sil_weight ** 2 * 40 * scale
        # the Jacobian and its normal equations in float32 (the N x D products are the step's largest arrays),
        # solved in float64
        f4 = np.float32
        Jm = self._jacobian(np.concatenate([obs.X, S.astype(f4)]), np.concatenate([d / dn[:, None], gs]).astype(f4),
                            np.concatenate([part, sp]), np.concatenate([-np.ones(nd, f4), np.ones(len(S), f4)]),
                            G, P, s)
        wt = np.concatenate([w * scale, np.full(len(S), sw2)])
        res = np.concatenate([r, rs])
        Jw = Jm * wt.astype(f4)[:, None]
        H = (Jw.T @ Jm).astype(np.float64)
        b = (Jw.T @ res.astype(f4)).astype(np.float64)
        cost = float(np.sum(wt * res * res))
        lam = self.damping * (np.trace(H) / len(H) + 1e-9)
        H[np.diag_indices_from(H)] += lam + 1e-6
        self._rest_prior(s, G, H, b)
        ok, delta = cv2.solve(H, -b.reshape(-1, 1), flags=cv2.DECOMP_CHOLESKY)
        if not ok or not np.all(np.isfinite(delta)):
            return s, cost, r
        delta = delta.ravel()
        return self.apply(s, delta), cost, r

    def _rest_prior(self, s, G, H, b):
        """A weak pull of every joint towards the rest pose (``rest_weight`` per rad²): a limb that no point
        sees (hidden behind furniture) stays where a standing person's would be instead of drifting.
        ``G``: the state's world bone rotations (:meth:`BodyModel.fk`)."""
        w = self.rest_weight
        Gp = np.concatenate([s.R[None], G])[_BALL_PARENT + 1]                # parents' world rotations
        v = rotvecs(s.L[_BALL_BONES])
        H[_PRIOR_DIAG, _PRIOR_DIAG] += w                  # w·I on every ball's 3x3 block and every hinge
        b[_BALL_COLS] += w * np.einsum("kij,kj->ki", Gp, v)
        b[_HINGE_COLS] += w * s.hinge[_HINGE_BONES]
        if self.tilt_weight:
            self._hidden_root_prior(s, H, b)

    def _hidden_root_prior(self, s, H, b):
        """While the hip is hidden behind furniture (the tracker sets ``tilt_weight``), nothing but the trunk
        above holds the root, which then leans or turns to lay the hidden legs on stray points: two pulls of
        ``tilt_weight`` per rad² hold it, its up axis towards the user's up (its turn about the vertical
        free) and the lumbar joint (the pelvis bone, the root's child) towards rest, so that the root
        faces as the lower trunk does.  The step's root rotation (world axes, columns 3-5) that undoes the
        tilt is the rotation vector taking the body's up onto the user's."""
        w = self.tilt_weight
        a = s.R[:, 2]                                     # the body's up (z of the body frame) in the user frame
        axis = np.cross(a, (0.0, 1.0, 0.0))
        sn = float(np.linalg.norm(axis))
        theta = axis * (math.atan2(sn, float(a[1])) / sn) if sn > 1e-9 else np.zeros(3)
        H[3:6, 3:6] += w * np.diag((1.0, 0.0, 1.0))
        b[3:6] -= w * theta
        c = _BALL_COLS[0]                                 # the pelvis bone's ball (its parent: the root)
        H[c, c] += w
        b[c] += w * (s.R @ rotvecs(s.L[_BALL_BONES[:1]])[0])

    def apply(self, s: BodyState, delta):
        s = s.copy()
        s.t = s.t + delta[0:3]
        s.R = _skew_exp(delta[3:6]) @ s.R
        dRs = rotations(delta[_BALL_COLS])
        hinge_d = delta[_HINGE_COLS]
        kb = kh = 0
        Gw = [None] * N_BONES
        for i, (kind, p, lim) in enumerate(_APPLY):
            Gp = s.R if p is None else Gw[p]
            if kind == "ball":
                L = Gp.T @ dRs[kb] @ Gp @ s.L[i]
                s.L[i] = _limit(L, lim)
                kb += 1
            elif kind == "hinge":
                s.hinge[i] = min(max(s.hinge[i] + hinge_d[kh], lim[0]), lim[1])
                s.L[i] = rot_x(s.hinge[i])
                kh += 1
            elif kind == "flat":                 # level foot: its up axis as near the user's up as the hinge allows
                u = Gp[1]                        # Gp.T @ (0, 1, 0)
                s.hinge[i] = min(max(math.atan2(-u[1], u[2]), lim[0]), lim[1])
                s.L[i] = rot_x(s.hinge[i])
            Gw[i] = Gp @ s.L[i]
        return s

    def fit(self, obs, s: BodyState, iterations=8, tol=1e-7):
        """Iterate :meth:`step`; returns (state, its cost, its per-point residuals (N,), their parts (N,))."""
        prev = None
        for _ in range(iterations):
            s_new, cost, r = self.step(obs, s)
            if prev is not None and cost > prev * 1.5:
                break
            s = s_new
            if prev is not None and abs(prev - cost) < tol:
                break
            prev = cost
        A, E, ex, ey = self.model.parts(s)
        part, r, _d, _dn = nearest_part(obs.X, A, E, ex, ey, self.model.ra, self.model.rb)
        best = np.abs(r)
        self.last_cost = float(np.mean(np.minimum(best, OUTLIER_M) ** 2))
        return s, self.last_cost, best, part


def extrapolate(prev: BodyState, cur: BodyState, a: float) -> BodyState:
    """``cur`` carried on by the fraction ``a`` of the motion from ``prev`` to it (constant velocity: a = 1
    when the next frame comes after the same time step): the root's translation and rotation, every ball
    joint's local rotation (``cur.L · (prev.Lᵀ·cur.L)^a``) and hinge angle, inside the joints' limits."""
    s = cur.copy()
    if a <= 0.0:
        return s
    s.t = cur.t + a * (cur.t - prev.t)
    s.R = _skew_exp(a * rotvecs((cur.R @ prev.R.T)[None])[0]) @ cur.R
    D = rotations(a * rotvecs(np.transpose(prev.L[_BALL_BONES], (0, 2, 1)) @ cur.L[_BALL_BONES]))
    for k, i in enumerate(_BALL_BONES):
        s.L[i] = _limit(cur.L[i] @ D[k], _APPLY[i][2])
    for i in _HINGE_BONES:
        lo, hi = _APPLY[i][2]
        s.hinge[i] = min(max(cur.hinge[i] + a * (cur.hinge[i] - prev.hinge[i]), lo), hi)
        s.L[i] = rot_x(s.hinge[i])
    return s


def _limit(L, max_rad):
    """``L`` turned back to ``max_rad`` (radians) from the identity when it turns farther."""
    if 0.5 * (L[0, 0] + L[1, 1] + L[2, 2] - 1.0) >= math.cos(max_rad) or max_rad >= math.pi:
        return L
    v, _ = cv2.Rodrigues(L)
    ang = float(np.linalg.norm(v))
    if ang <= max_rad:
        return L
    return _skew_exp(v * (max_rad / ang))
