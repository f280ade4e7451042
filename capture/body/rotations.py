"""The ``kinect.<Joint>.rot.<axis>`` and ``kinect.<Joint>.loc.<axis>`` readings of a fitted skeleton.

As the Kinect SDK's hierarchical rotations, the rotation of joint J is the
rotation of the bone that **ends** at J relative to its parent bone (Elbow.R:
the right upper arm relative to the shoulder girdle; Hip: the whole body).
Waldo's readings are, per joint (docs/body.md, *Joint rotations*):

1. ΔR_b = G_b·G_b0ᵀ, the world rotation of bone b since the canonical rest
   (standing straight, arms hanging, facing the camera), and ΔR_p the same of
   its parent bone (identity for Hip);
2. written in the **character frame** C (x the person's left, y their back, z
   up: Blender's armature space of a character facing -Y), and in the rest axes
   M of the matching bone of Blender's Rigify human metarig (``basic_human``:
   y along the bone, x and z from its head, tail and roll, :data:`RIGIFY`):
   R = Mᵀ·(ΔR_pᵀ·ΔR_b)·M, the pose rotation that turns that bone as the
   person's bone turned;
3. decomposed as R = Rx(θx)·Ry(θy)·Rz(θz) (the rig map's slot convention,
   docs/formats.md §3.3), θ in degrees: ``kinect.J.rot.x`` = θx, ...

A rig map binding ``kinect.Elbow.R.rot.x`` to a bone whose rest axes are those
of Rigify's ``upper_arm.R`` then turns it with the animator's upper arm; the
live session's registration offsets remove the animator's own rest pose.
Locations: ``kinect.J.loc.<a>`` is joint J in the user frame (metres).
"""
from __future__ import annotations

import math

import numpy as np

from .fit import B_TO_USER
from .skeleton import B as BONE

# joint -> (Rigify bone, head, tail, roll (rad)) of basic_human (armature space, metres; exported by
# `waldo blender export-armature` into examples/rigify/basic_human.json)
RIGIFY = {
    "Hip": ("spine", [0.0, 0.0552, 1.0099], [0.0, 0.0172, 1.1573], 0.0),
    "Head": ("spine.004", [0.0, 0.0114, 1.6582], [0.0, -0.013, 1.7197], 0.0),
    "Shoulder.L": ("shoulder.L", [0.0183, -0.0684, 1.6051], [0.1694, 0.0205, 1.605], 0.0004),
    "Elbow.L": ("upper_arm.L", [0.1953, 0.0267, 1.5846], [0.4424, 0.0885, 1.4491], 2.0724),
    "Wrist.L": ("forearm.L", [0.4424, 0.0885, 1.4491], [0.6594, 0.0492, 1.3061], 2.1535),
    "Hand.L": ("hand.L", [0.6594, 0.0492, 1.3061], [0.7234, 0.0412, 1.2585], 2.2103),
    "Shoulder.R": ("shoulder.R", [-0.0183, -0.0684, 1.6051], [-0.1694, 0.0205, 1.605], -0.0004),
    "Elbow.R": ("upper_arm.R", [-0.1953, 0.0267, 1.5846], [-0.4424, 0.0885, 1.4491], -2.0724),
    "Wrist.R": ("forearm.R", [-0.4424, 0.0885, 1.4491], [-0.6594, 0.0492, 1.3061], -2.1535),
    "Hand.R": ("hand.R", [-0.6594, 0.0492, 1.3061], [-0.7234, 0.0412, 1.2585], -2.2103),
    "Knee.L": ("thigh.L", [0.098, 0.0124, 1.072], [0.098, -0.0286, 0.5372], 0.0),
    "Ankle.L": ("shin.L", [0.098, -0.0286, 0.5372], [0.098, 0.0162, 0.0852], 0.0),
    "Foot.L": ("foot.L", [0.098, 0.0162, 0.0852], [0.098, -0.0934, 0.0167], 0.0),
    "Knee.R": ("thigh.R", [-0.098, 0.0124, 1.072], [-0.098, -0.0286, 0.5372], 0.0),
    "Ankle.R": ("shin.R", [-0.098, -0.0286, 0.5372], [-0.098, 0.0162, 0.0852], 0.0),
    "Foot.R": ("foot.R", [-0.098, 0.0162, 0.0852], [-0.098, -0.0934, 0.0167], 0.0),
}
# joint -> (tracker bone ending at it, parent bone); None: the root
JOINT_BONES = {"Hip": (None, None), "Head": ("neck", "chest"),
               **{f"Shoulder.{s}": (f"clavicle.{s}", "chest") for s in "LR"},
               **{f"Elbow.{s}": (f"upper_arm.{s}", f"clavicle.{s}") for s in "LR"},
               **{f"Wrist.{s}": (f"forearm.{s}", f"upper_arm.{s}") for s in "LR"},
               **{f"Hand.{s}": (f"hand.{s}", f"forearm.{s}") for s in "LR"},
               **{f"Knee.{s}": (f"thigh.{s}", f"hip.{s}") for s in "LR"},
               **{f"Ankle.{s}": (f"shin.{s}", f"thigh.{s}") for s in "LR"},
               **{f"Foot.{s}": (f"foot.{s}", f"shin.{s}") for s in "LR"}}


def _axis_angle(axis, angle):
    a = np.asarray(axis, float) / np.linalg.norm(axis)
    K = np.array([[0, -a[2], a[1]], [a[2], 0, -a[0]], [-a[1], a[0], 0]])
    return np.eye(3) + math.sin(angle) * K + (1 - math.cos(angle)) * K @ K


def bone_matrix(head, tail, roll) -> np.ndarray:
    """Blender's rest rotation of a bone (columns: its x, y, z axes in armature space): the shortest
    rotation taking +Y to the bone's direction, then ``roll`` radians about it (``vec_roll_to_mat3``)."""
    y = np.asarray(tail, float) - np.asarray(head, float)
    y /= np.linalg.norm(y)
    c = np.cross([0.0, 1.0, 0.0], y)
    s, cth = float(np.linalg.norm(c)), float(y[1])
    M0 = np.eye(3) if s < 1e-9 and cth > 0 else (np.diag([-1.0, -1.0, 1.0]) if s < 1e-9
                                                    else _axis_angle(c, math.atan2(s, cth)))
    return _axis_angle(y, roll) @ M0


RIGIFY_M = {j: bone_matrix(h, t, r) for j, (_b, h, t, r) in RIGIFY.items()}


def euler_xyz(R) -> np.ndarray:
    """(θx, θy, θz) degrees with R = Rx(θx)·Ry(θy)·Rz(θz), of one rotation (3 x 3) or K of them (K x 3 x 3:
    K x 3); at gimbal lock (|R[0, 2]| ≥ 0.999999) all of the turn about x."""
    R = np.asarray(R, float)
    Rk = R.reshape(-1, 3, 3)
    sy = np.clip(Rk[:, 0, 2], -1.0, 1.0)
    lock = np.abs(sy) >= 0.999999
    tx = np.where(lock, np.arctan2(Rk[:, 2, 1], Rk[:, 1, 1]), np.arctan2(-Rk[:, 1, 2], Rk[:, 2, 2]))
    tz = np.where(lock, 0.0, np.arctan2(-Rk[:, 0, 1], Rk[:, 0, 0]))
    E = np.degrees(np.column_stack([tx, np.arcsin(sy), tz]))
    return E[0] if R.ndim == 2 else E


def _bone_row(bone):
    """Row of a bone in ``G`` stacked over the root's rotation (row -1): hip.* are the root's."""
    return -1 if bone is None or bone.startswith("hip.") else BONE[bone]


_JOINTS_READ = list(JOINT_BONES)
_BONE_ROWS = np.array([_bone_row(b) for b, _p in JOINT_BONES.values()])
_PARENT_ROWS = np.array([_bone_row(p) for _b, p in JOINT_BONES.values()])
_HAS_PARENT = np.array([b is not None for b, _p in JOINT_BONES.values()])      # (the root's ΔP: identity)
_M = np.array([RIGIFY_M[j] for j in _JOINTS_READ])


def _joint_matrices(G, R_root):
    """:func:`joint_rotations` as a K x 3 x 3 array, in ``JOINT_BONES`` order: every bone's ΔR in the
    character frame C (B_TO_USERᵀ·(G·B_TO_USERᵀ)·B_TO_USER) at once, then Mᵀ·(ΔR_pᵀ·ΔR_b)·M per joint."""
    Gs = np.concatenate([G, np.asarray(R_root, float)[None]])            # row -1: the root
    D = B_TO_USER.T @ (Gs @ B_TO_USER.T) @ B_TO_USER
    dP = np.where(_HAS_PARENT[:, None, None], D[_PARENT_ROWS], np.eye(3))
    return np.swapaxes(_M, 1, 2) @ (np.swapaxes(dP, 1, 2) @ D[_BONE_ROWS]) @ _M


def joint_rotations(G, R_root) -> dict:
    """{joint: R (3x3, character bone axes)} from world bone rotations ``G`` (user frame) and the root's."""
    return dict(zip(_JOINTS_READ, _joint_matrices(G, R_root)))


def readings(G, R_root, joints_user, names) -> dict:
    """``{"kinect.J.rot.a": degrees, "kinect.J.loc.a": metres}`` of every joint (``names``: the 20 joints)."""
    vals = {}
    for j, e in zip(_JOINTS_READ, euler_xyz(_joint_matrices(G, R_root)).tolist()):
        vals[f"kinect.{j}.rot.x"], vals[f"kinect.{j}.rot.y"], vals[f"kinect.{j}.rot.z"] = e
    for j, p in zip(names, np.asarray(joints_user, float).tolist()):
        vals[f"kinect.{j}.loc.x"], vals[f"kinect.{j}.loc.y"], vals[f"kinect.{j}.loc.z"] = p
    return vals
