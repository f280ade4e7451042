"""Use the depth inside the tags: resolve the IPPE pose flip, then fuse corners and depth.

The depth image is registered to colour (same intrinsics).  Inside each
detected tag the measured depth must lie on the tag's plane; of all candidate
poses we keep the one whose tag planes agree best with it (median absolute
difference), which resolves the flip of a nearly fronto-parallel tag.

Then :func:`fuse_position` (the tracker's default) keeps the corners'
rotation and refines only the position, by robust least squares over the
corner reprojection errors (weighted by ``sigma_px``) and the depth residuals:
corners fix the lateral position, depth fixes the range, which the corners of
a small tag pin down poorly.  Depth never touches the rotation because a real
Kinect's depth errors are correlated over its 9x9 px correlation window: over
a tag a few windows across they tilt the measured plane by degrees
(render/noise.py; bench/tracking.py measures it), far more than the corners'
rotation error.  Each depth sample is weighted by its reliability: the Kinect
noise at its range, the number of samples that share one correlation window
(they are not independent), and the tag's own plane-fit scatter against the
expected noise; samples off the tag's plane (something in front of it) are
dropped first.  :func:`fuse` is the earlier 6-parameter fusion, kept for
comparison.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from functools import lru_cache

import cv2
import numpy as np
from scipy.optimize import least_squares

from .pose import from_T, to_T

KINECT_FB = 0.075           # projector-camera baseline (m); disparity noise below in pixels
SIGMA_DISPARITY = 1.0 / 16.0
DISPARITY_STEP = 1.0 / 8.0


def depth_sigma(z, fx):
    """Kinect v1 depth standard deviation (m) at range z (m): noise plus quantisation."""
    return z * z * (math.sqrt(SIGMA_DISPARITY ** 2 + DISPARITY_STEP ** 2 / 12.0) / (fx * KINECT_FB))


@dataclass
class TagSamples:
    """Valid depth pixels inside one detected tag: ``uv`` Nx2 px, ``z`` N (m), the tag layout and its corners (px)."""
    tag: object
    uv: np.ndarray
    z: np.ndarray
    tag_corners_px: np.ndarray | None = None


def tag_samples(tags, depth_mm, shrink=0.85, max_per_tag=150, rng=None, even=False):
    """Depth samples inside each detected tag's quad, shrunk towards its centre by ``shrink``.

    At most ``max_per_tag`` per tag: a random subset (``rng``, seed 0 by default)
    or, with ``even``, evenly spaced in raster order (no generator: the tracker's
    per-frame path).
    """
    h, w = depth_mm.shape
    out = []
    for t, d in tags:
        c = d.center
        quad = c + shrink * (d.corners - c)
        (qx0, qy0), (qx1, qy1) = quad.min(0).tolist(), quad.max(0).tolist()
        x0, y0 = max(math.floor(qx0), 0), max(math.floor(qy0), 0)
        x1, y1 = min(math.ceil(qx1) + 1, w), min(math.ceil(qy1) + 1, h)
        if x1 <= x0 or y1 <= y0:
            continue
        mask = np.zeros((y1 - y0, x1 - x0), np.uint8)
        cv2.fillConvexPoly(mask, np.round((quad - (x0, y0)) * 16).astype(np.int32), 1, shift=4)
        sub = depth_mm[y0:y1, x0:x1]
        vv, uu = np.nonzero(mask & (sub > 0))
        if len(uu) == 0:
            continue
        if len(uu) > max_per_tag:
            keep = (_even_subset(len(uu), max_per_tag) if even else
                    (rng or np.random.default_rng(0)).choice(len(uu), max_per_tag, replace=False))
            uu, vv = uu[keep], vv[keep]
        uv = np.empty((len(uu), 2))
        uv[:, 0], uv[:, 1] = uu + x0, vv + y0
        out.append(TagSamples(t, uv, sub[vv, uu] / 1000.0, np.asarray(d.corners, float)))
    return out


@lru_cache(maxsize=1024)
def _even_subset(n, k):
    """``k`` indices evenly spaced over ``range(n)`` (cached: a tag's sample count repeats frame to frame)."""
    idx = np.linspace(0, n - 1, k).astype(int)
    idx.setflags(write=False)
    return idx


def _rays(uv, K):
    """Nx3 normalised rays (x, y, 1) of pixels ``uv`` (Nx2) for camera matrix ``K``."""
    rays = np.ones((len(uv), 3))
    rays[:, :2] = (uv - K[:2, 2]) / K[[0, 1], [0, 1]]
    return rays


def predicted_depth(T_cam_brick, tag, uv, K):
    """Depth (m) of the tag's plane along the rays of pixels ``uv`` for pose T_cam_brick."""
    T = T_cam_brick @ tag.T_brick_tag
    n, p = T[:3, 2], T[:3, 3]
    denom = _rays(uv, K) @ n
    with np.errstate(divide="ignore", invalid="ignore"):
        z = (n @ p) / denom
    return np.where(np.abs(denom) > 1e-6, z, np.inf)


def depth_disagreement(T, samples, K) -> float:
    """Median |measured − predicted| depth (m) over all samples; inf without samples."""
    return depth_disagreements([T], samples, K)[0]


def depth_disagreements(Ts, samples, K) -> list:
    """:func:`depth_disagreement` of several poses at once (one pass over the samples)."""
    if not samples:
        return [float("inf")] * len(Ts)
    Ts = np.asarray(Ts, float)
    res = np.empty((sum(len(s.z) for s in samples), len(Ts)))
    at = 0
    for s in samples:
        P = Ts @ s.tag.T_brick_tag                                        # k x 4 x 4
        n, p = P[:, :3, 2], P[:, :3, 3]
        den = _rays(s.uv, K) @ n.T                                        # m x k
        bad = np.abs(den) <= 1e-6                                         # a ray along the tag's plane
        along = bad.any()
        if along:
            den[bad] = 1.0
        z = (n * p).sum(axis=1) / den
        if along:
            z[bad] = np.inf
        np.abs(s.z[:, None] - z, out=res[at:at + len(s.z)])
        at += len(s.z)
    return _median_columns(res)


def choose(cands, samples, K):
    """The candidate that agrees best with the depth: (T, disagreement m, runner-up disagreement m)."""
    scores = [depth_disagreement(T, samples, K) for T in cands]
    order = np.argsort(scores)
    second = scores[order[1]] if len(order) > 1 else float("inf")
    return cands[order[0]], scores[order[0]], second


def _quad_area(quad) -> float:
    """Area (px^2) of a 4x2 polygon (shoelace)."""
    (x0, y0), (x1, y1), (x2, y2), (x3, y3) = np.asarray(quad, float).tolist()
    return 0.5 * abs(x0 * y1 + x1 * y2 + x2 * y3 + x3 * y0 - (y0 * x1 + y1 * x2 + y2 * x3 + y3 * x0))


@lru_cache(maxsize=512)
def _triples(n, tries):
    """The RANSAC's sample triples for n samples (fixed seed n; cached: making a generator costs more)."""
    idx = np.random.default_rng(n).integers(0, n, (tries, 3))
    idx.setflags(write=False)
    return idx


def _median(x) -> float:
    """``float(np.median(x))`` of a small 1-D array, bit for bit, without np.median's per-call overhead
    (64 samples: 64 µs against 9 µs here, this machine; six calls per tag per frame)."""
    x = np.sort(np.ravel(x))
    n, h = len(x), len(x) // 2
    if n == 0:
        return float("nan")
    return float(x[h]) if n % 2 else float((x[h - 1] + x[h]) / 2)


def _median_columns(a) -> list:
    """``np.median(a, axis=0)`` of a small 2-D array as floats, bit for bit (see :func:`_median`)."""
    a = np.sort(a, axis=0)
    n, h = len(a), len(a) // 2
    if n == 0:
        return [float("nan")] * a.shape[1]
    return (a[h] if n % 2 else (a[h - 1] + a[h]) / 2).tolist()


def _plane_residuals(A, z, tol=0.004, tries=24):
    """Depth residuals (m) against the tag's own plane, found robustly.

    For a plane 1/z is affine in the normalised pixel coordinates (``A``, the
    samples' rays as :func:`_rays` makes them).  A small RANSAC (``tries``
    triples of samples, fixed seed) picks the plane with the most samples
    within ``tol`` metres, which a patch of something in front of the tag
    cannot drag; a least-squares refit on those gives the residuals.
    """
    inv_z = 1.0 / z
    idx = _triples(len(z), tries)                        # a repeated sample makes a singular triple: skipped
    M = A[idx]                                            # tries x 3 x 3
    ok = np.abs(np.linalg.det(M)) > 1e-12
    Ab, bb = A, inv_z
    if ok.any():
        if not ok.all():
            M, idx = M[ok], idx[ok]
        coefs = np.linalg.solve(M, inv_z[idx][..., None])[..., 0]             # k x 3
        pred = A @ coefs.T                                                      # n x k
        res = z[:, None] - 1.0 / np.where(np.abs(pred) > 1e-9, pred, 1e-9)
        inl = np.abs(res) <= tol
        best = inl[:, int(np.argmax(inl.sum(axis=0)))]
        if np.count_nonzero(best) >= 3:
            Ab, bb = A[best], inv_z[best]
    done, coef = cv2.solve(Ab.T @ Ab, Ab.T @ bb)        # least squares by its 3x3 normal equations
    if done:
        coef = coef[:, 0]
    else:                                                 # singular: the minimum-norm solution
        coef, *_ = np.linalg.lstsq(Ab, bb, rcond=None)
    inv = A @ coef
    return z - 1.0 / np.where(np.abs(inv) > 1e-9, inv, 1e-9)


def reliable_samples(samples, K, window_px=9, shrink=0.85):
    """Depth samples on each tag's own plane, with weights (1/m) for the position fit.

    Parameters
    ----------
    samples : list of TagSamples
    K : ndarray
        3x3 camera matrix (pixels).
    window_px : int
        Side of the depth camera's correlation window (pixels); samples closer
        together than that share most of their error.
    shrink : float
        The factor :func:`tag_samples` shrank each quad by (for its area).

    Returns
    -------
    (z, nb, pb, rays, w_z, kept_fraction) or None
        Arrays as :func:`fuse` uses them; ``w_z`` per sample is
        1 / (sigma_z · sqrt(samples per window) · max(1, scatter / sigma_z)).

    Notes
    -----
    Nothing here depends on a candidate pose, so candidates are compared on
    equal terms.  Each tag's samples are fitted with their own plane (1/z
    affine in the pixel coordinates); those further from it than
    max(3 robust sigmas, 3 sigma_z, 4 mm) -- something in front of the tag, a
    depth edge -- are dropped, and the robust scatter of the rest against the
    expected Kinect noise scales the tag's weight down.  The plane is found
    by a small RANSAC (:func:`_plane_residuals`), so a patch in front of the tag
    cannot drag it.
    """
    zs, frames, counts, rays, ws, n_all = [], [], [], [], [], 0
    for s in samples:
        n_all += len(s.z)
        if len(s.z) < 8:
            continue
        sig = depth_sigma(np.maximum(s.z, 0.3), K[0, 0])
        A = _rays(s.uv, K)
        r = _plane_residuals(A, s.z, tol=max(0.004, 3.0 * _median(sig)))
        ar = np.abs(r)
        bound = 3.0 * sig                                 # max(3 robust sigmas, 3 sigma_z, 4 mm)
        np.maximum(bound, max(3.0 * 1.4826 * _median(ar), 0.004), out=bound)
        keep = ar <= bound
        n = int(np.count_nonzero(keep))
        if n < 8:
            continue
        rk, sk = r[keep], sig[keep]
        scatter = 1.4826 * _median(np.abs(rk - _median(rk)))
        sig_med = _median(sk)
        area = _quad_area(s.tag_corners_px) * shrink ** 2 if s.tag_corners_px is not None else float(n)
        per_window = max(1.0, n * window_px ** 2 / max(area, 1.0))
        factor = 1.0 / (math.sqrt(per_window) * max(1.0, scatter / max(sig_med, 1e-6)))
        zs.append(s.z[keep])
        rays.append(A[keep])
        frames.append(s.tag.T_brick_tag[:3, 2:4].T)       # the tag's normal and origin in the brick frame
        counts.append(n)
        ws.append(factor / sk)
    if not zs:
        return None
    z = zs[0] if len(zs) == 1 else np.concatenate(zs)
    per = np.repeat(np.asarray(frames), counts, axis=0)  # N x 2 x 3
    return (z, per[:, 0], per[:, 1], rays[0] if len(rays) == 1 else np.vstack(rays),
            ws[0] if len(ws) == 1 else np.concatenate(ws), len(z) / max(n_all, 1))


def fuse_position(T0, obj, img, samples, K, sigma_px=0.35, window_px=9, iterations=10, rotate=False):
    """Refine the position of T_cam_brick from corners and in-tag depth, keeping T0's rotation.

    Parameters
    ----------
    T0 : ndarray
        4x4 pose from the corners (the candidate the depth chose).
    obj, img : ndarray
        Bundle corners: Nx3 brick-frame points (m), Nx2 detected pixels.
    samples : list of TagSamples, or what :func:`reliable_samples` made of them
    K : ndarray
        3x3 camera matrix (pixels).
    sigma_px : float
        Corner noise (pixels).
    window_px : int
        Depth correlation window (pixels), see :func:`reliable_samples`.
    iterations : int
        Gauss-Newton iterations at most.
    rotate : bool
        Refine the rotation too, with the same reliability weights (for
        comparison: bench/tracking.py).

    Returns
    -------
    (T, info)
        The refined pose (rotation exactly T0's unless ``rotate``) and
        {"depth_kept": fraction of samples used, "depth_samples": count,
        "cost": the soft-L1 cost of corners and depth at T, "depth_cost": its
        depth part}; T0 itself (cost of the corners alone) when no sample is reliable.
    """
    got = samples if isinstance(samples, tuple) else reliable_samples(samples, K, window_px)
    if got is None:
        r = _corner_residuals(T0, obj, img, K, sigma_px)
        return T0.copy(), {"depth_kept": 0.0, "depth_samples": 0, "cost": _soft_l1(r), "depth_cost": 0.0}
    z, nb, pb, rays, w_z, kept = got
    R, t = T0[:3, :3].copy(), T0[:3, 3].copy()
    c_b = np.einsum("ij,ij->i", nb, pb)
    if not rotate:
        t, r = _position_gn(R, t, obj, img, z, nb @ R.T, c_b, rays, w_z, K, sigma_px, iterations)
        T = T0.copy()
        T[:3, 3] = t
        m = 2 * len(obj)
        return T, {"depth_kept": float(kept), "depth_samples": int(len(z)), "cost": _soft_l1(r),
                   "depth_cost": _soft_l1(r[m:])}
    cols = slice(0, 6)
    for _ in range(iterations):
        r, J = _residuals_jacobian(R, t, obj, img, z, nb, c_b, rays, w_z, K, sigma_px)
        J = J[:, cols]
        w = 1.0 / np.sqrt(1.0 + (r / F_SCALE) ** 2)       # soft-L1 IRLS weights
        Jw = J * w[:, None]
        H = Jw.T @ J
        H[np.diag_indices(J.shape[1])] *= 1.0 + 1e-6
        try:
            dx = -np.linalg.solve(H, Jw.T @ r)
        except np.linalg.LinAlgError:
            break
        if rotate:
            R = cv2.Rodrigues(dx[:3])[0] @ R
        t = t + dx[-3:]
        if np.abs(dx).max() < 1e-6:                      # a micrometre (micro-radian)
            break
    r, _ = _residuals_jacobian(R, t, obj, img, z, nb, c_b, rays, w_z, K, sigma_px)
    T = np.eye(4)
    T[:3, :3], T[:3, 3] = R, t
    return T, {"depth_kept": float(kept), "depth_samples": int(len(z)), "cost": _soft_l1(r),
               "depth_cost": _soft_l1(r[2 * len(obj):])}


def range_fitted_cost(T0, reliable):
    """Depth cost of candidate ``T0`` once its range is fitted to the depth: compares plane tilts only.

    ``reliable`` is what :func:`reliable_samples` returned.  The translation is
    scaled by the one factor s that best explains the samples (the depth of each
    sample's tag plane is affine in s: closed-form weighted least squares, one
    soft-L1 reweighting), so a small far tag's range error (centimetres from its
    corners) does not decide between candidates; returns the soft-L1 cost of the
    weighted residuals at that s (the units of ``fuse_position``'s ``depth_cost``)
    and s: ``(cost, s)``.
    """
    z, nb, pb, rays, w_z, _ = reliable
    R, t = T0[:3, :3], T0[:3, 3]
    den = np.einsum("ij,ij->i", rays @ R, nb)                   # (R nb) . ray
    den[np.abs(den) <= 1e-6] = 1e-6
    k = w_z / den
    y = z * w_z - np.einsum("ij,ij->i", nb, pb) * k             # residual at s = 0 ...
    x = (nb @ (R.T @ t)) * k                                     # ... minus s times this
    s = float(x @ y) / max(float(x @ x), 1e-12)
    r = y - s * x
    ax = x / np.sqrt(1.0 + (r * r) * (1.0 / F_SCALE ** 2))       # one soft-L1 reweighting
    s = float(ax @ y) / max(float(ax @ x), 1e-12)
    return _soft_l1(y - s * x), s


def _position_gn(R, t, obj, img, z, n, c_b, rays, w_z, K, sigma_px, iterations):
    """Gauss-Newton on the translation alone; returns (t, final scaled residuals).

    With the rotation fixed each depth residual is linear in t:
    (z - (c_b + n.t) / (n.ray)) * w, so only the 2 x (corners) rows change shape.
    """
    f = K[[0, 1], [0, 1]] / sigma_px                      # pixels per unit of x/z, in sigmas
    Q = obj @ R.T
    den = np.einsum("ij,ij->i", n, rays)
    ok = np.abs(den) > 1e-6
    if not ok.all():
        n, c_b, den, z, w_z = n[ok], c_b[ok], den[ok], z[ok], w_z[ok]
    k = w_z / den
    a = z * w_z - c_b * k                                 # depth residuals: a + Jz t
    m = len(obj)
    # rows: the corners' u residuals, then their v residuals, then the depth samples
    J = np.zeros((2 * m + len(z), 3))
    J[2 * m:] = n * -k[:, None]
    Jz = J[2 * m:]
    r = np.empty(2 * m + len(z))
    rc = r[:2 * m].reshape(2, m)
    off = ((img - K[:2, 2]) / sigma_px).T                # 2 x m: the detected corners, in sigmas from the centre
    for it in range(iterations + 1):
        P = Q + t
        iz = 1.0 / P[:, 2]
        xy = P[:, :2].T * iz                               # 2 x m
        np.subtract(xy * f[:, None], off, out=rc)
        np.add(a, Jz @ t, out=r[2 * m:])
        if it == iterations:
            break
        ab = f[:, None] * iz                               # 2 x m
        J[:m, 0], J[m:2 * m, 1] = ab[0], ab[1]
        J[:2 * m, 2] = (-ab * xy).ravel()
        dt = _irls_step(J, r)
        if dt is None:
            break
        t = t + dt
        if max(map(abs, dt.tolist())) < 1e-5:            # 10 micrometres
            iterations = it + 1
    return t, r


def _soft_l1(r) -> float:
    """Sum of the soft-L1 loss (scale F_SCALE) of scaled residuals."""
    r = np.asarray(r, float)
    return 2.0 * F_SCALE ** 2 * (float(np.sqrt(1.0 + (r * r) * (1.0 / F_SCALE ** 2)).sum()) - len(r))


def _corner_residuals(T, obj, img, K, sigma_px):
    P = obj @ T[:3, :3].T + T[:3, 3]
    uv = P[:, :2] / P[:, 2:3] * (K[0, 0], K[1, 1]) + (K[0, 2], K[1, 2])
    return ((uv - img) / sigma_px).ravel()


def _fuse_inputs(samples, K, max_samples):
    uv = np.vstack([s.uv for s in samples])
    z = np.concatenate([s.z for s in samples])
    nb = np.vstack([np.broadcast_to(s.tag.T_brick_tag[:3, 2], (len(s.z), 3)) for s in samples])
    pb = np.vstack([np.broadcast_to(s.tag.T_brick_tag[:3, 3], (len(s.z), 3)) for s in samples])
    if len(z) > max_samples:
        keep = np.linspace(0, len(z) - 1, max_samples).astype(int)
        uv, z, nb, pb = uv[keep], z[keep], nb[keep], pb[keep]
    rays = _rays(uv, K)
    w_z = 1.0 / depth_sigma(np.maximum(z, 0.3), K[0, 0])
    return z, nb, pb, rays, w_z


def fuse(T0, obj, img, samples, K, sigma_px=0.35, max_samples=240, method="gn", iterations=10):
    """Robust least squares over corners and in-tag depth; returns the refined T_cam_brick.

    Residuals: corner reprojection (pixels / ``sigma_px``) and depth along
    each sample's ray to its tag plane (metres / Kinect sigma at that range),
    under the soft-L1 loss with scale 2.5.  ``method="gn"`` (default)
    minimises it by iteratively reweighted Gauss-Newton with analytic
    Jacobians (3-6 iterations, ~1 ms); ``"scipy"`` by ``scipy.optimize.least_squares``
    (same cost function, ~4x slower; kept as the reference).
    """
    z, nb, pb, rays, w_z = _fuse_inputs(samples, K, max_samples)
    if method == "scipy":
        return _fuse_scipy(T0, obj, img, z, nb, pb, rays, w_z, K, sigma_px)
    if method != "gn":
        raise ValueError(f"unknown fuse method {method!r} (use 'gn' or 'scipy')")
    return _fuse_gn(T0, obj, img, z, nb, pb, rays, w_z, K, sigma_px, iterations)


F_SCALE = 2.5


def _cross(a, b):
    """Row-wise cross product of Nx3 arrays (np.cross's overhead dominates at these sizes)."""
    out = np.empty((len(a), 3))
    out[:, 0] = a[:, 1] * b[:, 2] - a[:, 2] * b[:, 1]
    out[:, 1] = a[:, 2] * b[:, 0] - a[:, 0] * b[:, 2]
    out[:, 2] = a[:, 0] * b[:, 1] - a[:, 1] * b[:, 0]
    return out


def _residuals_jacobian(R, t, obj, img, z, nb, c_b, rays, w_z, K, sigma_px):
    """Scaled residuals r (2M+N) and Jacobian J (2M+N x 6) w.r.t. (left rotation increment, translation)."""
    fx, fy, cx, cy = K[0, 0], K[1, 1], K[0, 2], K[1, 2]
    m, nz = len(obj), len(z)
    r = np.empty(2 * m + nz)
    J = np.empty((2 * m + nz, 6))
    Q = obj @ R.T                                    # R X; P = Q + t
    P = Q + t
    iz = 1.0 / P[:, 2]
    x, y = P[:, 0] * iz, P[:, 1] * iz
    r[0:2 * m:2] = (fx * x + cx - img[:, 0]) / sigma_px
    r[1:2 * m:2] = (fy * y + cy - img[:, 1]) / sigma_px
    # dP/d(omega) = -[Q]x for the left increment R <- exp(omega) R, dP/dt = I;
    # so d(res)/d(omega) = Q x d(res)/dP
    a, b = fx * iz / sigma_px, fy * iz / sigma_px
    du = np.zeros((m, 3))
    du[:, 0], du[:, 2] = a, -a * x
    dv = np.zeros((m, 3))
    dv[:, 1], dv[:, 2] = b, -b * y
    J[0:2 * m:2, :3], J[0:2 * m:2, 3:] = _cross(Q, du), du
    J[1:2 * m:2, :3], J[1:2 * m:2, 3:] = _cross(Q, dv), dv
    # depth: zp = (c + n.t) / (n.ray) with n = R nb, c = nb.pb
    n = nb @ R.T
    num = c_b + n @ t
    den = np.einsum("ij,ij->i", n, rays)
    r[2 * m:] = (z - num / den) * w_z
    k = -w_z / den
    J[2 * m:, 3:] = n * k[:, None]
    J[2 * m:, :3] = (_cross(n, t[None, :]) - _cross(n, rays) * (num / den)[:, None]) * k[:, None]
    return r, J


def _irls_step(J, r):
    """One soft-L1 reweighted Gauss-Newton step ``dx`` (None when the normal equations are singular)."""
    w = 1.0 / np.sqrt(1.0 + (r * r) * (1.0 / F_SCALE ** 2))
    Jw = J * w[:, None]
    H = Jw.T @ J
    H.flat[::J.shape[1] + 1] *= 1.0 + 1e-6
    done, dx = cv2.solve(H, Jw.T @ r)                     # LU: 3x3 or 6x6, a small part of numpy's cost
    return -dx[:, 0] if done else None


def _fuse_gn(T0, obj, img, z, nb, pb, rays, w_z, K, sigma_px, iterations):
    R, t = T0[:3, :3].copy(), T0[:3, 3].copy()
    c_b = np.einsum("ij,ij->i", nb, pb)
    for _ in range(iterations):
        r, J = _residuals_jacobian(R, t, obj, img, z, nb, c_b, rays, w_z, K, sigma_px)
        dx = _irls_step(J, r)
        if dx is None:
            break
        dR, _ = cv2.Rodrigues(dx[:3])
        R, t = dR @ R, t + dx[3:]
        if np.abs(dx).max() < 1e-5:                     # 10 micro-radians / 10 micrometres
            break
    T = np.eye(4)
    T[:3, :3], T[:3, 3] = R, t
    return T


def _fuse_scipy(T0, obj, img, z, nb, pb, rays, w_z, K, sigma_px):
    rv0, tv0 = from_T(T0)
    fx, fy, cx, cy = K[0, 0], K[1, 1], K[0, 2], K[1, 2]

    def resid(x):
        R, _ = cv2.Rodrigues(x[:3])
        t = x[3:]
        P = obj @ R.T + t
        r_px = np.column_stack([fx * P[:, 0] / P[:, 2] + cx - img[:, 0], fy * P[:, 1] / P[:, 2] + cy - img[:, 1]])
        n = nb @ R.T
        p = pb @ R.T + t
        zp = np.einsum("ij,ij->i", n, p) / np.einsum("ij,ij->i", n, rays)
        return np.concatenate([r_px.ravel() / sigma_px, (z - zp) * w_z])

    sol = least_squares(resid, np.concatenate([rv0, tv0]), loss="soft_l1", f_scale=F_SCALE, method="trf",
                        x_scale=np.array([0.01, 0.01, 0.01, 0.001, 0.001, 0.001]), max_nfev=30)
    return to_T(sol.x[:3], sol.x[3:])
