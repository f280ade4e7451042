"""Pose of one brick from its detected tags (a tag bundle): PnP candidates and refinement.

A single square tag seen nearly face-on has two poses that explain its
corners almost equally well (the IPPE pair, mirror images in tilt).  Every tag
of the bundle contributes both of its IPPE solutions as candidates for the
brick pose; each candidate is refined with Levenberg-Marquardt on all corners
of the bundle, and :mod:`capture.tags.depthfit` picks between them with the
depth inside the tags.
"""
from __future__ import annotations

import math

import cv2
import numpy as np


def to_T(rvec, tvec) -> np.ndarray:
    T = np.eye(4)
    T[:3, :3] = cv2.Rodrigues(np.asarray(rvec, float).reshape(3, 1))[0]
    T[:3, 3] = np.ravel(tvec)
    return T


def from_T(T):
    rvec, _ = cv2.Rodrigues(np.asarray(T[:3, :3], float))
    return rvec.ravel(), T[:3, 3].copy()


def bundle_points(brick, detections):
    """(object points Nx3 in the brick frame, image points Nx2, matched tag layouts) for detected tags."""
    by_id = {t.id: t for t in brick.tags}
    obj, img, tags = [], [], []
    for d in detections:
        t = by_id.get(d.id)
        if t is not None:
            obj.append(t.corners)
            img.append(d.corners)
            tags.append((t, d))
    if not tags:
        return None, None, []
    return np.vstack(obj), np.vstack(img), tags


def reprojection_rms(T, obj, img, K) -> float:
    """RMS corner reprojection error (pixels) of pose T_cam_brick (pinhole, no distortion)."""
    P = obj @ T[:3, :3].T + T[:3, 3]
    iz = 1.0 / P[:, 2]
    du = (P[:, 0] * iz) * K[0, 0] + K[0, 2] - img[:, 0]     # elementwise on a few corners: numpy's
    dv = (P[:, 1] * iz) * K[1, 1] + K[1, 2] - img[:, 1]     # reductions cost more than the arithmetic
    return math.sqrt((du @ du + dv @ dv) / len(obj))


def candidates(tags, obj, img, K):
    """Refined candidate poses T_cam_brick (list of 4x4), duplicates removed."""
    out = []
    for t, d in tags:
        n, rvecs, tvecs, _ = cv2.solvePnPGeneric(_tag_frame_corners(t.size), d.corners, K, None,
                                                 flags=cv2.SOLVEPNP_IPPE_SQUARE)
        T_tb = np.linalg.inv(t.T_brick_tag)
        for rv, tv in zip(rvecs[:n], tvecs[:n]):
            T_ct = to_T(rv, tv)
            T_cb = T_ct @ T_tb
            if len(tags) > 1:
                rv2, tv2 = from_T(T_cb)
                rv2, tv2 = cv2.solvePnPRefineLM(obj, img, K, None, rv2.reshape(3, 1), tv2.reshape(3, 1))
                T_cb = to_T(rv2, tv2)
            if T_cb[2, 3] <= 0:
                continue
            if not any(_close(T_cb, o) for o in out):
                out.append(T_cb)
    return out


def _tag_frame_corners(size):
    s = size / 2.0
    return np.array([[-s, s, 0.0], [s, s, 0.0], [s, -s, 0.0], [-s, -s, 0.0]])


def _close(A, B, t_tol=1e-4, r_tol_deg=0.05):
    d = A[:3, 3] - B[:3, 3]
    if not float(d @ d) < t_tol ** 2:
        return False
    c = (float((A[:3, :3] * B[:3, :3]).sum()) - 1) / 2      # trace(A^T B) = 1 + 2 cos(angle)
    return math.degrees(math.acos(min(1.0, max(-1.0, c)))) < r_tol_deg
