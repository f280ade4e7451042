"""Small rigid-body helpers of the registration: similarity fit, swing-twist, bone rest frames.

Conventions: 4x4 homogeneous matrices ``T_a_b`` map points of frame ``b`` into
frame ``a`` (column vectors, metres); rotations are scipy
:class:`~scipy.spatial.transform.Rotation` or 3x3 matrices; angles in degrees
unless a name says ``_rad``.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.spatial.transform import Rotation
from waldo.render.geometry import invert, make_T  # noqa: F401  (4x4 rigid poses, shared with render/)


def apply(T, p) -> np.ndarray:
    """Points ``p`` (Nx3 or 3) mapped by the 4x4 pose ``T``."""
    p = np.asarray(p, float)
    return p @ T[:3, :3].T + T[:3, 3]


def rotation_about(axis, pivot, angle_deg) -> np.ndarray:
    """4x4 rotation by ``angle_deg`` about the line through ``pivot`` along unit ``axis``."""
    R = Rotation.from_rotvec(np.radians(angle_deg) * np.asarray(axis, float)).as_matrix()
    c = np.asarray(pivot, float)
    return make_T(R, c - R @ c)


def angle_deg(R) -> float:
    """Rotation angle (degrees, 0..180) of a 3x3 rotation matrix."""
    return float(np.degrees(Rotation.from_matrix(np.asarray(R, float)).magnitude()))


def swing_twist(R, axis) -> tuple[float, float]:
    """Split rotation ``R`` into a twist about unit ``axis`` and a swing perpendicular to it.

    Returns
    -------
    twist_deg : float
        Signed twist angle about ``axis`` (right hand), in (-180, 180].
    swing_deg : float
        Angle of the remaining swing (0..180): how far ``R`` is from a pure
        rotation about ``axis``.
    """
    a = np.asarray(axis, float)
    a = a / np.linalg.norm(a)
    x, y, z, w = Rotation.from_matrix(np.asarray(R, float)).as_quat()
    v = np.array([x, y, z])
    p = float(v @ a)
    twist = 2.0 * np.arctan2(p, w)
    twist = (twist + np.pi) % (2 * np.pi) - np.pi
    if twist <= -np.pi + 1e-15:
        twist = np.pi
    Rt = Rotation.from_rotvec(twist * a)
    swing = Rotation.from_matrix(np.asarray(R, float)) * Rt.inv()
    return float(np.degrees(twist)), float(np.degrees(swing.magnitude()))


@dataclass(frozen=True)
class Similarity:
    """``y = scale * R @ x + t``: a rotation, a translation (target units) and a uniform scale."""
    R: np.ndarray
    t: np.ndarray
    scale: float

    def __call__(self, x) -> np.ndarray:
        return self.scale * np.asarray(x, float) @ self.R.T + self.t

    def inverse(self) -> "Similarity":
        Ri = self.R.T
        return Similarity(Ri, -(Ri @ self.t) / self.scale, 1.0 / self.scale)

    def compose(self, T) -> "Similarity":
        """This similarity after the rigid pose ``T`` (x -> self(T x))."""
        return Similarity(self.R @ T[:3, :3], self(T[:3, 3]), self.scale)

    def matrix(self) -> np.ndarray:
        """4x4 matrix [sR t; 0 1]."""
        M = np.eye(4)
        M[:3, :3] = self.scale * self.R
        M[:3, 3] = self.t
        return M


def fit_similarity(x, y) -> Similarity:
    """Least-squares similarity with ``y ≈ s R x + t`` (Umeyama 1991), ``x``, ``y`` Nx3.

    Raises
    ------
    ValueError
        When the points are too few or collinear (the rotation is undetermined).
    """
    x, y = np.asarray(x, float), np.asarray(y, float)
    if x.shape != y.shape or x.ndim != 2 or x.shape[1] != 3 or len(x) < 3:
        raise ValueError("a similarity fit needs at least 3 point pairs")
    mx, my = x.mean(axis=0), y.mean(axis=0)
    xc, yc = x - mx, y - my
    var_x = float(np.mean(np.sum(xc ** 2, axis=1)))
    sv = np.linalg.svd(xc, compute_uv=False)
    if var_x <= 0 or sv[1] < 1e-6 * max(sv[0], 1e-12):
        raise ValueError("the points are collinear: the rotation about their line is undetermined")
    C = yc.T @ xc / len(x)
    U, D, Vt = np.linalg.svd(C)
    S = np.eye(3)
    if np.linalg.det(U) * np.linalg.det(Vt) < 0:
        S[2, 2] = -1.0
    R = U @ S @ Vt
    s = float(np.trace(np.diag(D) @ S) / var_x)
    return Similarity(R, my - s * R @ mx, s)


def mean_pose(Ts, weights=None) -> np.ndarray:
    """Average of rigid poses: chordal rotation mean (scipy) and weighted mean translation."""
    Ts = np.asarray(Ts, float)
    w = None if weights is None else np.asarray(weights, float)
    R = Rotation.from_matrix(Ts[:, :3, :3]).mean(weights=w).as_matrix()
    t = np.average(Ts[:, :3, 3], axis=0, weights=w)
    return make_T(R, t)


def bone_rest_matrix(head, tail, roll_rad) -> np.ndarray:
    """3x3 rest orientation of a Blender bone in armature space (columns: bone x, y, z).

    Blender's ``vec_roll_to_mat3_normalized``: the smallest rotation taking +y to
    the unit bone vector, then a rotation by ``roll_rad`` about the bone vector.
    """
    v = np.asarray(tail, float) - np.asarray(head, float)
    n = float(np.linalg.norm(v))
    if n < 1e-12:
        raise ValueError("a bone of zero length has no orientation")
    x, y, z = v / n
    theta, theta_alt = 1.0 + y, x * x + z * z
    if theta > 1e-5 or ((x or z) and theta > 1e-9):
        if theta <= 1e-5:
            theta = theta_alt * 0.5 + theta_alt * theta_alt * 0.125
        B = np.array([[1 - x * x / theta, x, -x * z / theta],
                      [-x, y, -z],
                      [-x * z / theta, z, 1 - z * z / theta]])
    else:
        B = np.diag([-1.0, -1.0, 1.0])
    Rroll = Rotation.from_rotvec(roll_rad * v / n).as_matrix()
    return Rroll @ B
