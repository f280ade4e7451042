"""The tracker's kinematic body model: the 20 Kinect v1 joints, bones, degrees of freedom and body parts.

Rest pose (the "canonical rest": standing straight, arms hanging, facing the
camera) in the **body frame** B: +x the person's left, +y the person's back, +z
up, metres, origin on the floor under the hip centre.  Joint heights and bone
lengths are fractions of the stature H after Drillis & Contini (1966) as drawn in
D. A. Winter, *Biomechanics and Motor Control of Human Movement* (4th ed.,
2009), Fig. 4.1: hip joints 0.530 H, shoulders 0.818 H, thigh 0.245 H, shank
0.246 H, upper arm 0.186 H, forearm 0.146 H; the Kinect's Hand joint at half the
hand (0.054 H past the wrist), its Spine joint 0.11 H above the hip centre and
its Head joint at the head's centre (0.935 H).  Per person the tracker scales
them by the stature and by arm and leg factors fitted at start
(:class:`BodyDims`).

Bones (:data:`BONES`) carry the body parts the fit uses (:data:`PARTS`): elliptic
segments (a capsule when both radii agree) whose axis runs along the bone.  The
degrees of freedom (:data:`DOFS`): the root (hip centre) position and rotation,
ball joints (3 rotations) at the lumbar spine (pelvis), the thoracic spine
(chest), the neck, the shoulders and the hips, and hinges (1 rotation about the
bone's x axis) at the elbows and knees.  The clavicles, hands and the
hip-joint offsets are rigid; the feet ("flat") turn at the ankle to stay level (the floor
cut leaves too little of them to fit).
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

JOINTS = ("Hip", "Spine", "Shoulder", "Head",
          "Shoulder.L", "Elbow.L", "Wrist.L", "Hand.L", "Shoulder.R", "Elbow.R", "Wrist.R", "Hand.R",
          "Hip.L", "Knee.L", "Ankle.L", "Foot.L", "Hip.R", "Knee.R", "Ankle.R", "Foot.R")
J = {n: i for i, n in enumerate(JOINTS)}
# bone, parent joint, child joint, parent bone (None: the root frame), kind of joint at its start
BONES = (("pelvis", "Hip", "Spine", None, "ball"), ("chest", "Spine", "Shoulder", "pelvis", "ball"),
         ("neck", "Shoulder", "Head", "chest", "ball"),
         *((f"clavicle.{s}", "Shoulder", f"Shoulder.{s}", "chest", "rigid") for s in "LR"),
         *((f"upper_arm.{s}", f"Shoulder.{s}", f"Elbow.{s}", f"clavicle.{s}", "ball") for s in "LR"),
         *((f"forearm.{s}", f"Elbow.{s}", f"Wrist.{s}", f"upper_arm.{s}", "hinge") for s in "LR"),
         *((f"hand.{s}", f"Wrist.{s}", f"Hand.{s}", f"forearm.{s}", "rigid") for s in "LR"),
         *((f"hip.{s}", "Hip", f"Hip.{s}", None, "rigid") for s in "LR"),
         *((f"thigh.{s}", f"Hip.{s}", f"Knee.{s}", f"hip.{s}", "ball") for s in "LR"),
         *((f"shin.{s}", f"Knee.{s}", f"Ankle.{s}", f"thigh.{s}", "hinge") for s in "LR"),
         *((f"foot.{s}", f"Ankle.{s}", f"Foot.{s}", f"shin.{s}", "flat") for s in "LR"))
B = {b[0]: i for i, b in enumerate(BONES)}
PARENT = [None if b[3] is None else B[b[3]] for b in BONES]
# hinge limits (degrees about the bone's rest x axis, relative to the parent)
HINGE_LIMITS = {"forearm": (-155.0, 5.0), "shin": (-5.0, 150.0), "foot": (-60.0, 60.0)}


@dataclass(frozen=True)
class BodyDims:
    """Stature (metres), arm and leg length factors and girth (radius factor) of one person."""
    stature: float = 1.75
    arm: float = 1.0
    leg: float = 1.0
    girth: float = 1.0


def rest_joints(d: BodyDims) -> np.ndarray:
    """20x3 rest joint positions (metres, body frame B)."""
    H = d.stature
    hip = (0.039 + 0.491 * d.leg) * H
    sx = 0.127 * H * d.girth
    P = {"Hip": (0, 0, hip), "Spine": (0, 0, hip + 0.11 * H), "Shoulder": (0, 0, hip + 0.288 * H),
         "Head": (0, 0.005 * H, hip + 0.405 * H)}
    for s, sg in (("L", 1.0), ("R", -1.0)):
        z0 = hip + 0.268 * H
        P[f"Shoulder.{s}"] = (sg * sx, 0, z0)
        P[f"Elbow.{s}"] = (sg * sx, 0, z0 - 0.186 * H * d.arm)
        P[f"Wrist.{s}"] = (sg * sx, 0, z0 - 0.332 * H * d.arm)
        P[f"Hand.{s}"] = (sg * sx, 0, z0 - 0.386 * H * d.arm)
        P[f"Hip.{s}"] = (sg * 0.05 * H, 0, hip)
        P[f"Knee.{s}"] = (sg * 0.05 * H, 0, hip - 0.245 * H * d.leg)
        P[f"Ankle.{s}"] = (sg * 0.05 * H, 0, 0.039 * H)
        P[f"Foot.{s}"] = (sg * 0.05 * H, -0.085 * H, 0.015 * H)
    return np.array([P[n] for n in JOINTS], float)


# body parts: (bone, start, end, radius a (lateral), radius b (front-back)); start/end are
# (joint, offset along +z in H) or heights in H on the trunk's axis; radii in H
PARTS = (("hip", ("z", 0.475), ("z", 0.575), 0.0955, 0.070),
         ("pelvis", ("z", 0.585), ("z", 0.67), 0.078, 0.063),
         ("chest", ("z", 0.68), ("z", 0.80), 0.090, 0.063),
         ("neck", ("j", "Head", -0.03), ("j", "Head", 0.03), 0.046, 0.052),
         *((f"upper_arm.{s}", ("j", f"Shoulder.{s}", 0.0), ("j", f"Elbow.{s}", 0.0), 0.025, 0.025) for s in "LR"),
         *((f"forearm.{s}", ("j", f"Elbow.{s}", 0.0), ("j", f"Wrist.{s}", 0.0), 0.020, 0.020) for s in "LR"),
         *((f"hand.{s}", ("j", f"Wrist.{s}", 0.0), ("j", f"Hand.{s}", -0.02), 0.0155, 0.0155) for s in "LR"),
         *((f"thigh.{s}", ("j", f"Hip.{s}", -0.01), ("j", f"Knee.{s}", 0.0), 0.040, 0.040) for s in "LR"),
         *((f"shin.{s}", ("j", f"Knee.{s}", 0.0), ("j", f"Ankle.{s}", 0.0), 0.028, 0.028) for s in "LR"),
         *((f"foot.{s}", ("j", f"Ankle.{s}", -0.02), ("j", f"Foot.{s}", 0.0), 0.026, 0.026) for s in "LR"))
PART_BONE = np.array([-1 if p[0] == "hip" else B[p[0]] for p in PARTS])       # -1: the root frame


def part_geometry(d: BodyDims, rest: np.ndarray):
    """(A, E, a, b): rest start and end points (Px3, body frame B) and radii (P,) of :data:`PARTS` in metres."""
    H = d.stature
    A, E = np.zeros((len(PARTS), 3)), np.zeros((len(PARTS), 3))
    hip_shift = rest[J["Hip"], 2] - 0.530 * H
    for i, (_b, s, e, _a, _bb) in enumerate(PARTS):
        for out, spec in ((A, s), (E, e)):
            if spec[0] == "z":
                out[i] = (0, 0, spec[1] * H + hip_shift)
            else:
                out[i] = rest[J[spec[1]]] + (0, 0, spec[2] * H)
    a = np.array([p[3] for p in PARTS]) * H * d.girth
    b = np.array([p[4] for p in PARTS]) * H * d.girth
    return A, E, a, b


def _dofs():
    out = [("root", "t", i) for i in range(3)] + [("root", "r", i) for i in range(3)]
    for name, _pj, _cj, _par, kind in BONES:
        if kind == "ball":
            out += [(name, "r", i) for i in range(3)]
        elif kind == "hinge":
            out.append((name, "h", 0))
    return tuple(out)


DOFS = _dofs()


def _ancestors():
    """Bone x bone: True where the column bone is the row bone or one of its ancestors."""
    n = len(BONES)
    A = np.zeros((n, n), bool)
    for i in range(n):
        k = i
        while k is not None:
            A[i, k] = True
            k = PARENT[k]
    return A


ANCESTORS = _ancestors()
