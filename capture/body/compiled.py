"""The skeleton tracker's inner loops, compiled: the fit's per-point tables, the forward kinematics, the ring growth.

Each Gauss-Newton step of capture/body/fit.py evaluates, for every one of the person's points (500-1900 a
frame), its signed distance to each of the 16 parts (:func:`~capture.body.fit.part_residuals`) and one row of
the Jacobian (:meth:`~capture.body.fit.Fitter._jacobian`).  As numpy expressions these are a few dozen N x P
temporaries a step, which on one core take longer than everything else the fit does.  Here the same
arithmetic runs point by point in loops that numba compiles (float32, as the numpy forms; ``fastmath`` lets
the loop over parts use the vector unit).  The numpy forms stay the reference the tests check these
against, and what runs where numba is not installed (:data:`AVAILABLE`).

Three more loops run here for the same reason, many small numpy calls where a loop does the work at once:
the forward kinematics (:meth:`~capture.body.fit.BodyModel.fk`, 20 bones, five times a frame), the
mask's ring growth (:func:`~capture.body.tracker.grow_rings`, a few hundred pixels a round) and the
share of each joint's disc a nearer surface hides (:func:`~capture.body.occlusion.hidden_share`, 20 x 97
pixels: 0.02 ms against 0.7 ms).  Both give
what their numpy forms give: the kinematics to within a few units in the last place (9e-16 m: numpy's
batched 3 x 3 products round differently), the rings the same pixels (the same float32 comparisons).

numba is imported, and the kernels compiled or loaded, on first use (:func:`kernels`; the skeleton tracker
does it when it is made, :func:`warm`), not when this module is: a command that tracks no body does not
pay for it.  The compiled code is cached beside this file (numba's ``cache=True``): the first run on a
machine compiles it (a few seconds), later runs load it (about a second with numba's import).
"""
from __future__ import annotations

import importlib.util

import numpy as np

AVAILABLE = importlib.util.find_spec("numba") is not None
_KERNELS = None


def _row(x0, x1, x2, Wx, Wy, Wz, c, r, t):
    """One point's (less the parts' centroid) signed distances ``r`` and clipped axis positions ``t`` (P,
    float32, filled) to every part: per part p the rows k of ``W*`` (5 x P: the axis u, the section axes
    ex, ey, the pair v1, v2 across the axis) and of ``c`` (11 x P), :func:`~capture.body.fit.part_residuals`'
    terms."""
    zero, one, eps = np.float32(0.0), np.float32(1.0), np.float32(1e-9)
    for p in range(Wx.shape[1]):
        qu = x0 * Wx[0, p] + x1 * Wy[0, p] + x2 * Wz[0, p] - c[0, p]
        tt = min(max(qu, zero), c[9, p])
        du = qu - tt
        d1 = x0 * Wx[3, p] + x1 * Wy[3, p] + x2 * Wz[3, p] - c[3, p]
        d2 = x0 * Wx[4, p] + x1 * Wy[4, p] + x2 * Wz[4, p] - c[4, p]
        dn = np.sqrt(du * du + d1 * d1 + d2 * d2) + eps
        dx = (x0 * Wx[1, p] + x1 * Wy[1, p] + x2 * Wz[1, p] - c[1, p]) * c[7, p] - tt * c[5, p]
        dy = (x0 * Wx[2, p] + x1 * Wy[2, p] + x2 * Wz[2, p] - c[2, p]) * c[8, p] - tt * c[6, p]
        dz = du * c[10, p]
        rho = np.sqrt(dx * dx + dy * dy + dz * dz) + eps
        r[p] = dn * (one - one / rho)
        t[p] = tt


def _residual_table(X, o, Wx, Wy, Wz, c):
    """r, t (N x P float32) of points ``X`` (N x 3 float32) less ``o`` (3,): :func:`_row` for each."""
    n, P = X.shape[0], Wx.shape[1]
    r = np.empty((n, P), np.float32)
    t = np.empty((n, P), np.float32)
    for i in range(n):
        _row(X[i, 0] - o[0], X[i, 1] - o[1], X[i, 2] - o[2], Wx, Wy, Wz, c, r[i], t[i])
    return r, t


def _nearest_part(X, o, Wx, Wy, Wz, c, Ac):
    """Per point, its :func:`_row` reduced to its nearest part (the first smallest |r|, as numpy's argmin):
    the part, r, the offset from the part's axis (``Ac``: the parts' start points less ``o``; P x 3) and its
    length (:func:`~capture.body.fit.nearest_part`)."""
    n, P = X.shape[0], Wx.shape[1]
    part = np.empty(n, np.int64)
    r = np.empty(n, np.float32)
    d = np.empty((n, 3), np.float32)
    dn = np.empty(n, np.float32)
    row = np.empty(P, np.float32)
    trow = np.empty(P, np.float32)
    for i in range(n):
        x0, x1, x2 = X[i, 0] - o[0], X[i, 1] - o[1], X[i, 2] - o[2]
        _row(x0, x1, x2, Wx, Wy, Wz, c, row, trow)
        bp, best = 0, abs(row[0])
        for p in range(1, P):
            if abs(row[p]) < best:
                bp, best = p, abs(row[p])
        part[i], r[i] = bp, row[bp]
        e0 = x0 - Ac[bp, 0] - trow[bp] * Wx[0, bp]
        e1 = x1 - Ac[bp, 1] - trow[bp] * Wy[0, bp]
        e2 = x2 - Ac[bp, 2] - trow[bp] * Wz[0, bp]
        d[i, 0], d[i, 1], d[i, 2] = e0, e1, e2
        dn[i] = np.sqrt(e0 * e0 + e1 * e1 + e2 * e2) + np.float32(1e-9)
    return part, r, d, dn


def _jacobian(X, g, part, sign, t, O, anc, ball_k, ball_cols, hinge_k, hinge_cols, ax, D):
    """N x D float32 Jacobian rows (:meth:`~capture.body.fit.Fitter._jacobian`): points ``X`` and residual
    gradients ``g`` (N x 3), their parts and signs; the root at ``t``; the moving joints' centres ``O``
    (K x 3); ``anc`` (parts x K: the joint is above the part); the ball joints' indices in K and their three
    columns, the hinges' and their column and axis ``ax`` (world, H x 3)."""
    n = X.shape[0]
    J = np.zeros((n, D), np.float32)
    for i in range(n):
        s = sign[i]
        x0, x1, x2 = X[i, 0], X[i, 1], X[i, 2]
        g0, g1, g2 = g[i, 0], g[i, 1], g[i, 2]
        c0 = x1 * g2 - x2 * g1                                  # X × g
        c1 = x2 * g0 - x0 * g2
        c2 = x0 * g1 - x1 * g0
        J[i, 0], J[i, 1], J[i, 2] = s * g0, s * g1, s * g2
        J[i, 3] = s * (c0 - (t[1] * g2 - t[2] * g1))
        J[i, 4] = s * (c1 - (t[2] * g0 - t[0] * g2))
        J[i, 5] = s * (c2 - (t[0] * g1 - t[1] * g0))
        p = part[i]
        for j in range(ball_k.shape[0]):
            k = ball_k[j]
            if anc[p, k] != 0:
                J[i, ball_cols[j, 0]] = s * (c0 - (g2 * O[k, 1] - g1 * O[k, 2]))      # (X − o) × g
                J[i, ball_cols[j, 1]] = s * (c1 - (g0 * O[k, 2] - g2 * O[k, 0]))
                J[i, ball_cols[j, 2]] = s * (c2 - (g1 * O[k, 0] - g0 * O[k, 1]))
        for j in range(hinge_k.shape[0]):
            k = hinge_k[j]
            if anc[p, k] != 0:
                e0 = c0 - (g2 * O[k, 1] - g1 * O[k, 2])
                e1 = c1 - (g0 * O[k, 2] - g2 * O[k, 0])
                e2 = c2 - (g1 * O[k, 0] - g0 * O[k, 1])
                J[i, hinge_cols[j]] = s * (e0 * ax[j, 0] + e1 * ax[j, 1] + e2 * ax[j, 2])
    return J


def _fk(R, t, L, offsets, order, parent, pj, cj, n_joints, hip):
    """(G: bones x 3 x 3 world rotations, P: ``n_joints`` x 3 positions) of the root ``R``, ``t`` and the
    bones' local rotations ``L``, taken in ``order`` (every bone after its ``parent``, -1: the root):
    G_i = G_parent·L_i, P_child = P_parent + G_i·offset_i (:meth:`~capture.body.fit.BodyModel.fk`)."""
    nb = L.shape[0]
    G = np.empty((nb, 3, 3))
    P = np.empty((n_joints, 3))
    P[hip, 0], P[hip, 1], P[hip, 2] = t[0], t[1], t[2]
    for q in range(order.shape[0]):
        i = order[q]
        p = parent[i]
        Gp = R if p < 0 else G[p]
        for a in range(3):
            for b in range(3):
                G[i, a, b] = Gp[a, 0] * L[i, 0, b] + Gp[a, 1] * L[i, 1, b] + Gp[a, 2] * L[i, 2, b]
        for a in range(3):
            P[cj[i], a] = P[pj[i], a] + (G[i, a, 0] * offsets[i, 0] + G[i, a, 1] * offsets[i, 1] +
                                         G[i, a, 2] * offsets[i, 2])
    return G, P


def _grow_rings(mp, vp, zp, ring, rounds, tol, offsets):
    """:func:`~capture.body.tracker.grow_rings` on the padded flat mask ``mp`` (in place), validity ``vp``,
    depths ``zp`` (float32), from the mask's edge pixels ``ring``, ``tol`` float32 metres; ``offsets``: the
    3x3 neighbourhood's flat offsets.  Returns ``mp``."""
    n = mp.shape[0]
    seen = np.zeros(n, np.bool_)
    cand = np.empty(n, np.int64)
    cur = np.empty(n, np.int64)
    nr = ring.shape[0]
    cur[:nr] = ring
    zero, far = np.float32(0.0), np.float32(1e3)
    for _ in range(rounds):
        nc = 0
        for q in range(nr):                          # the pixels next to the last ring, once each
            for o in offsets:
                j = cur[q] + o
                if not seen[j]:
                    seen[j] = True
                    cand[nc] = j
                    nc += 1
        nn = 0
        for q in range(nc):                          # judged against the mask as the round began
            c = cand[q]
            seen[c] = False
            if not vp[c] or mp[c]:
                continue
            hi, lo = zero, far
            for o in offsets:
                k = c + o
                if mp[k]:
                    hi = max(hi, zp[k])
                    lo = min(lo, zp[k])
            zc = zp[c]
            if hi > zero and zc >= lo - tol and zc <= hi + tol:
                cand[nn] = c                         # (nn <= q: the candidates still to judge lie beyond)
                nn += 1
        if nn == 0:
            break
        for q in range(nn):
            mp[cand[q]] = True
            cur[q] = cand[q]
        nr = nn
    return mp


def _hidden_share(C, radii, f, cx, cy, H, W, r0, c0, zb, mb, depth, divisor, stride, use_depth, disc,
                  floor_known, R, origin, margin, nearer, floor_m):
    """:func:`~capture.body.occlusion.hidden_share` joint by joint, point by point of the disc: the same
    pixels, depths and comparisons in float64 (the whole image's depth over ``divisor`` in float32, as
    :func:`~capture.body.roi.depth_at`: 1000 for millimetres)."""
    n_j, n_k = C.shape[0], disc.shape[0]
    bh, bw = zb.shape
    out = np.zeros(n_j)
    for j in range(n_j):
        z = C[j, 2]
        if z < 0.3:
            continue
        rad = (radii[j] + margin) * f / z
        u = f * C[j, 0] / z + cx
        v = f * C[j, 1] / z + cy
        n = 0
        hid = 0
        for k in range(n_k):
            uu = int(np.rint(u + rad * disc[k, 0]))
            vv = int(np.rint(v + rad * disc[k, 1]))
            if vv < 0 or vv >= H or uu < 0 or uu >= W:
                continue
            n += 1
            rb, cb = vv - r0, uu - c0
            if 0 <= rb < bh and 0 <= cb < bw:
                if mb[rb, cb]:
                    continue
                zd = np.float64(zb[rb, cb])
            elif use_depth:
                raw = depth[vv * stride, uu * stride]
                if not raw > 0:
                    continue
                zd = np.float64(np.float32(raw) / np.float32(divisor))     # as roi.depth_at: float32 metres
            else:
                continue
            if not zd < z - nearer:                      # NaN: no depth, not nearer
                continue
            if floor_known:
                px = (uu - cx) / f * zd
                py = (vv - cy) / f * zd
                h = (px - origin[0]) * R[1, 0] + (py - origin[1]) * R[1, 1] + (zd - origin[2]) * R[1, 2]
                if h <= floor_m:
                    continue
            hid += 1
        if n:
            out[j] = hid / n
    return out


def kernels():
    """(residual_table, jacobian, fk, grow_rings, nearest_part, hidden_share) compiled by numba (loaded from
    its cache when there is one), or None without numba."""
    global _KERNELS
    if _KERNELS is None and AVAILABLE:
        import numba
        fast = numba.njit(cache=True, fastmath=True, nogil=True)
        exact = numba.njit(cache=True, nogil=True)               # IEEE arithmetic: numpy's values
        globals()["_row"] = fast(_row)                           # called by the two below, compiled in
        _KERNELS = (fast(_residual_table), fast(_jacobian), exact(_fk), exact(_grow_rings), fast(_nearest_part),
                    exact(_hidden_share))
    return _KERNELS


def warm():
    """Compile or load the kernels now (on tiny inputs), so that no frame waits for it."""
    k = kernels()
    if k is None:
        return
    f4, n, P = np.float32, 2, 16
    k[0](np.zeros((n, 3), f4), np.zeros(3, f4), *[np.zeros((5, P), f4)] * 3, np.zeros((11, P), f4))
    k[4](np.zeros((n, 3), f4), np.zeros(3, f4), *[np.zeros((5, P), f4)] * 3, np.zeros((11, P), f4),
         np.zeros((P, 3), f4))
    k[1](np.zeros((n, 3), f4), np.zeros((n, 3), f4), np.zeros(n, np.int64), np.ones(n, f4), np.zeros(3, f4),
         np.zeros((1, 3), f4), np.zeros((P, 1), f4), np.zeros(1, np.int64), np.array([[6, 7, 8]]),
         np.zeros(0, np.int64), np.zeros(0, np.int64), np.zeros((0, 3), f4), 9)
    idx = np.zeros(1, np.int64)
    k[2](np.eye(3), np.zeros(3), np.eye(3)[None], np.zeros((1, 3)), idx, idx - 1, idx, idx + 1, 2, 0)
    k[3](np.zeros(9, bool), np.zeros(9, bool), np.zeros(9, f4), np.array([4]), 1, f4(0.06), np.arange(9) - 4)
    for depth in (np.zeros((2, 2), np.uint16), np.zeros((2, 2), f4)):          # the frames' two depth types
        k[5](np.ones((1, 3)), np.ones(1), 1.0, 0.0, 0.0, 2, 2, 0, 0, np.zeros((1, 1), f4), np.zeros((1, 1), bool),
             depth, 1.0, 1, True, np.zeros((1, 2)), True, np.eye(3), np.zeros(3), 0.06, 0.15, 0.1)
