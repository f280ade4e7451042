"""A posable person with the Kinect v1 joint set, for rendered depth scenes with per-joint ground truth.

Proportions are fractions of the stature H from Drillis & Contini (1966) as drawn
in D. A. Winter, *Biomechanics and Motor Control of Human Movement* (4th ed.,
2009), Fig. 4.1 (the numbers of :mod:`render.person`): hip joints 0.530 H above
the floor, shoulders 0.818 H, head centre 0.935 H, thigh 0.245 H, shank 0.246 H,
upper arm 0.186 H, forearm 0.146 H, hand 0.108 H (the Kinect's Hand joint sits at
half of it).  :class:`BodyShape` varies the stature, the girth (every radius), the
arm and leg lengths and adds a clothing offset to the trunk, arms and thighs.

**Person frame** P (metres): origin on the floor under the hip centre, +x the
person's left, +y the person's back, +z up; the person faces -y.  With ``yaw``
0 it is the world frame of :mod:`render.person` shifted to the floor point
(x, y), so the person faces the camera; ``yaw`` turns the person about +z.

**Skeleton**: the 20 Kinect v1 joints, named as ``mapping/data/kinect_v1.json``
names them (:data:`JOINTS`; :data:`SDK_NAMES` gives the SDK's), and the bones
between them (:data:`BONES`: name, parent joint, child joint, parent bone).  Each
bone's local rotation (relative to its parent bone, about the rest axes of P) comes
from :class:`BodyPose` ``rot`` (Euler angles in degrees, R = Rx·Ry·Rz); the legs
hang from the root frame (hip centre, ``yaw``), the spine's two bones (pelvis:
Hip→Spine, chest: Spine→Shoulder) bend the trunk.  ``squat`` lowers the hip
centre with the feet kept flat on the floor (two-link IK of the legs).

Signs (rest pose: standing straight, arms hanging): bending forward is +x on
the trunk bones; raising an arm forward is -x on ``upper_arm.*``, sideways is
+y on ``upper_arm.R`` and -y on ``upper_arm.L``; bending the elbow is -x on
``forearm.*``; a thigh forward is -x, a knee bend +x on ``shin.*``; turning
(torso or head) to the person's left is +z.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from .geometry import box_mesh, euler_xyz_deg, make_T, rot_axis
from .person import SHIRT, SKIN, TROUSERS, ellipsoid, limb, loft

JOINTS = ("Hip", "Spine", "Shoulder", "Head",
          "Shoulder.L", "Elbow.L", "Wrist.L", "Hand.L", "Shoulder.R", "Elbow.R", "Wrist.R", "Hand.R",
          "Hip.L", "Knee.L", "Ankle.L", "Foot.L", "Hip.R", "Knee.R", "Ankle.R", "Foot.R")
SDK_NAMES = {"Hip": "HipCenter", "Spine": "Spine", "Shoulder": "ShoulderCenter", "Head": "Head",
             **{f"{j}.{s}": f"{j}{side}" for s, side in (("L", "Left"), ("R", "Right"))
                for j in ("Shoulder", "Elbow", "Wrist", "Hand", "Hip", "Knee", "Ankle", "Foot")}}
# (bone, parent joint, child joint, parent bone or None = the root frame)
BONES = (("pelvis", "Hip", "Spine", None), ("chest", "Spine", "Shoulder", "pelvis"),
         ("neck", "Shoulder", "Head", "chest"),
         *((f"clavicle.{s}", "Shoulder", f"Shoulder.{s}", "chest") for s in "LR"),
         *((f"upper_arm.{s}", f"Shoulder.{s}", f"Elbow.{s}", f"clavicle.{s}") for s in "LR"),
         *((f"forearm.{s}", f"Elbow.{s}", f"Wrist.{s}", f"upper_arm.{s}") for s in "LR"),
         *((f"hand.{s}", f"Wrist.{s}", f"Hand.{s}", f"forearm.{s}") for s in "LR"),
         *((f"hip.{s}", "Hip", f"Hip.{s}", None) for s in "LR"),
         *((f"thigh.{s}", f"Hip.{s}", f"Knee.{s}", f"hip.{s}") for s in "LR"),
         *((f"shin.{s}", f"Knee.{s}", f"Ankle.{s}", f"thigh.{s}") for s in "LR"),
         *((f"foot.{s}", f"Ankle.{s}", f"Foot.{s}", f"shin.{s}") for s in "LR"))
BONE_INDEX = {b[0]: i for i, b in enumerate(BONES)}


@dataclass(frozen=True)
class BodyShape:
    """Stature (metres), girth (radius factor), arm and leg length factors, clothing offset (metres)."""
    stature: float = 1.75
    girth: float = 1.0
    arm: float = 1.0
    leg: float = 1.0
    clothing_m: float = 0.0
    chest_depth: float = 0.13          # fractions of the stature
    pelvis_depth: float = 0.14
    hip_width: float = 0.191


def rest_joints(shape: BodyShape) -> dict:
    """Rest-pose joint positions (metres, person frame P) of ``shape``."""
    H, g = shape.stature, shape.girth
    hip_h = (0.039 + (0.245 + 0.246) * shape.leg) * H
    ja = {"Hip": (0, 0, hip_h), "Spine": (0, 0, hip_h + 0.11 * H), "Shoulder": (0, 0, hip_h + 0.288 * H),
          "Head": (0, 0.005 * H, hip_h + 0.405 * H)}
    sx = (0.0955 * g + 0.027 * g + 0.004) * H + shape.clothing_m
    for s, sg in (("L", 1.0), ("R", -1.0)):
        x = sg * sx
        z0 = hip_h + 0.268 * H
        ja[f"Shoulder.{s}"] = (x, 0, z0)
        ja[f"Elbow.{s}"] = (x, 0, z0 - 0.186 * H * shape.arm)
        ja[f"Wrist.{s}"] = (x, 0, z0 - 0.332 * H * shape.arm)
        ja[f"Hand.{s}"] = (x, 0, z0 - 0.386 * H * shape.arm)
        hx = sg * 0.05 * H
        ja[f"Hip.{s}"] = (hx, 0, hip_h)
        ja[f"Knee.{s}"] = (hx, 0, hip_h - 0.245 * H * shape.leg)
        ja[f"Ankle.{s}"] = (hx, 0, 0.039 * H)
        ja[f"Foot.{s}"] = (hx, -0.085 * H, 0.015 * H)
    return {k: np.array(v, float) for k, v in ja.items()}


@dataclass(frozen=True)
class BodyPose:
    """Floor point (x, y) of the hip centre (world, metres), ``yaw`` (degrees, about +z; 0 faces the camera),
    ``squat`` (metres the hip centre drops, feet flat) and ``rot``: bone -> (rx, ry, rz) degrees."""
    x: float = 0.0
    y: float = 2.5
    yaw: float = 0.0
    squat: float = 0.0
    rot: dict = field(default_factory=dict)

    def moved(self, **kw) -> "BodyPose":
        d = dict(x=self.x, y=self.y, yaw=self.yaw, squat=self.squat, rot=self.rot)
        d.update(kw)
        return BodyPose(**d)


def _leg_ik(L1, L2, L):
    """(thigh, knee) angles (radians) of a two-link leg whose hip-ankle distance is ``L`` (knee forward)."""
    L = min(L, L1 + L2 - 1e-9)
    a1 = math.acos(max(-1.0, min(1.0, (L1 * L1 + L * L - L2 * L2) / (2 * L1 * L))))
    a2 = math.acos(max(-1.0, min(1.0, (L2 * L2 + L * L - L1 * L1) / (2 * L2 * L))))
    return a1, a2


def forward_kinematics(shape: BodyShape, pose: BodyPose):
    """(joint positions {name: world xyz}, bone world rotations {bone: 3x3 relative to rest}) of ``pose``."""
    rest = rest_joints(shape)
    rot = {b: euler_xyz_deg(v) for b, v in pose.rot.items()}
    if pose.squat > 0:
        H = shape.stature
        L1, L2 = 0.245 * H * shape.leg, 0.246 * H * shape.leg
        a1, a2 = _leg_ik(L1, L2, L1 + L2 - pose.squat)
        for s in "LR":
            rot[f"thigh.{s}"] = rot_axis("x", -a1)
            rot[f"shin.{s}"] = rot_axis("x", a1 + a2)
            rot[f"foot.{s}"] = rot_axis("x", -a2)
    G_root = rot_axis("z", math.radians(pose.yaw))
    origin = np.array([pose.x, pose.y, 0.0])
    joints = {"Hip": origin + G_root @ (rest["Hip"] - np.array([0, 0, pose.squat]))}
    G = {}
    for name, pj, cj, parent in BONES:
        Gp = G_root if parent is None else G[parent]
        G[name] = Gp @ rot.get(name, np.eye(3))
        joints[cj] = joints[pj] + G[name] @ (rest[cj] - rest[pj])
    return joints, G


def _trunk_rings(shape, lo, hi):
    H, g, c = shape.stature, shape.girth, shape.clothing_m
    a_hip, b_hip, b_ch = shape.hip_width / 2 * H, shape.pelvis_depth / 2 * H, shape.chest_depth / 2 * H
    table = [(0.465, 0.75, 0.80), (0.530, 1.0, 1.0), (0.60, 0.88, 0.93), (0.65, 0.80, 0.90),
             (0.72, 0.95, 1.0), (0.79, 1.0, 0.95), (0.823, 0.80, 0.75)]
    zs = np.linspace(lo, hi, 5)
    f = [t[0] for t in table]
    out = []
    for z in zs:
        wa, wb = np.interp(z, f, [t[1] for t in table]), np.interp(z, f, [t[2] for t in table])
        b = b_hip if z <= 0.62 else b_ch
        out.append((z * H, 0.0, 0.0, a_hip * wa * g + c, b * wb * g + c))
    return out


def _parts(shape: BodyShape):
    """[(mesh, colour, bone or None (root), T_P_part at rest)]: meshes in rest person-frame coordinates."""
    H, g, c = shape.stature, shape.girth, shape.clothing_m
    rj = rest_joints(shape)
    dz = rj["Hip"][2] - 0.530 * H              # leg length moves the trunk
    lift = make_T(t=(0, 0, dz))
    parts = [(loft(_trunk_rings(shape, 0.465, 0.585)), TROUSERS, None, lift),
             (loft(_trunk_rings(shape, 0.565, 0.68)), SHIRT, "pelvis", lift),
             (loft(_trunk_rings(shape, 0.66, 0.823)), SHIRT, "chest", lift)]
    parts.append((limb(0.07 * H, 0.033 * H * g, 0.03 * H * g), SKIN, "neck", make_T(t=rj["Shoulder"] - (0, 0, 0.02 * H))))
    parts.append((ellipsoid((0.044 * H, 0.055 * H, 0.065 * H)), SKIN, "neck", make_T(t=rj["Head"])))
    seg = {"upper_arm": (0.027, 0.023, c, SHIRT), "forearm": (0.022, 0.018, 0.0, SKIN),
           "hand": (0.017, 0.014, 0.0, SKIN), "thigh": (0.045, 0.034, c, TROUSERS),
           "shin": (0.032, 0.024, 0.0, TROUSERS)}
    for name, pj, cj, _parent in BONES:
        kind = name.split(".")[0]
        if kind in seg:
            r0, r1, off, col = seg[kind]
            p, q = rj[pj], rj[cj]
            L = float(np.linalg.norm(q - p))
            parts.append((limb(L, r0 * H * g + off, r1 * H * g + off), col, name, make_T(_down(), p)))
        elif kind == "foot":
            a = rj[pj]
            parts.append((box_mesh((0.055 * H * g, 0.152 * H, 0.039 * H), (0, -0.045 * H, 0.039 * H / 2)),
                          (0.1, 0.1, 0.1), name, make_T(t=(a[0], a[1], 0.0))))
    return parts


def _down():
    """Rotation taking local +z to -z (limbs hang down at rest), keeping x."""
    return rot_axis("x", math.pi)


class ArticulatedBody:
    """The rigid parts of a :class:`BodyShape` and their world poses for a :class:`BodyPose`."""

    def __init__(self, shape: BodyShape = BodyShape()):
        self.shape = shape
        self.rest = rest_joints(shape)
        self.parts = _parts(shape)

    def part_poses(self, pose: BodyPose):
        """[(mesh, colour, T_world_part)] for ``pose``."""
        joints, G = forward_kinematics(self.shape, pose)
        G_root = rot_axis("z", math.radians(pose.yaw))
        out = []
        for mesh, col, bone, T_rest in self.parts:
            if bone is None:
                R, pivot_rest, pivot = G_root, self.rest["Hip"], joints["Hip"]
            else:
                _n, pj, _c, _p = BONES[BONE_INDEX[bone]]
                R, pivot_rest, pivot = G[bone], self.rest[pj], joints[pj]
            M = make_T(R, pivot) @ make_T(t=-pivot_rest)
            out.append((mesh, col, M @ T_rest))
        return out

    def truth(self, pose: BodyPose, T_cam_world, T_user_world) -> dict:
        """Joint positions (camera and user frame, metres) and bone directions and rotations of ``pose``."""
        joints, G = forward_kinematics(self.shape, pose)
        P = np.array([joints[j] for j in JOINTS])
        cam = P @ T_cam_world[:3, :3].T + T_cam_world[:3, 3]
        user = P @ T_user_world[:3, :3].T + T_user_world[:3, 3]
        Ru = T_user_world[:3, :3]
        bones = {}
        for name, pj, cj, _p in BONES:
            d = joints[cj] - joints[pj]
            bones[name] = {"joints": [pj, cj], "dir_user": (Ru @ d / np.linalg.norm(d)).tolist(),
                           "R_world": G[name].tolist()}
        return {"joints": list(JOINTS), "joints_cam": cam.tolist(), "joints_user": user.tolist(),
                "joints_world": P.tolist(), "bones": bones, "yaw": pose.yaw,
                "shape": {"stature": self.shape.stature, "girth": self.shape.girth, "arm": self.shape.arm,
                          "leg": self.shape.leg, "clothing_m": self.shape.clothing_m}}
