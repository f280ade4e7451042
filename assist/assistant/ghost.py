"""The next step's part in real LDraw geometry, at the pose the plan gives it on its tracked parent.

The tag layout and the pose checks know the plan's boxes prop model (docs/assembly.md); the LEGO
model's tags are not placed yet.  So the ghost is the real part of the step's device (95658 large
motor, 99455 medium motor, ..., :data:`assist.assembly.lego.parts.DEVICE_PART`) placed where the
plan's brick goes: ``T_cam_parent @ mount.T_parent_brick``, with the part's output hub along the
brick's x (the plan's joint axis) and its up (LDraw −y) along the brick's z, the centre of the part's
bounding box on the brick's origin.
"""
from __future__ import annotations

import numpy as np

from waldo.assist.assembly.lego.design import _frame
from waldo.assist.assembly.lego.parts import DEVICE_PART, LDU_M, MOTORS

HUB = {t: m.hub for t, m in MOTORS.items()}        # part-frame direction of the output
UP = np.array([0.0, -1.0, 0.0])                    # LDraw's up


def part_of(step) -> str | None:
    """The LDraw part of a step's device, or None (a passive base or an unknown type)."""
    return DEVICE_PART.get(step.get("type"))


def T_brick_part(lib, part: str, typ: str) -> np.ndarray:
    """4x4 part frame (LDU) -> brick frame (metres, rotation only scaled on translation)."""
    hub = HUB.get(typ, np.array([0.0, 0, -1]))
    R = _frame((hub, UP), ((1.0, 0, 0), (0, 0, 1.0)))
    b = lib.part(part).bbox
    c = (b[0] + b[1]) / 2 * LDU_M
    T = np.eye(4)
    T[:3, :3] = R
    T[:3, 3] = -R @ c
    return T


def placement(lib, step, T_cam_parent) -> tuple | None:
    """``(part, colour, matrix)`` with the matrix mapping the part frame to the camera frame in LDU, or None."""
    part = part_of(step)
    if part is None or step.get("mount") is None or T_cam_parent is None:
        return None
    T = np.asarray(T_cam_parent, float) @ np.asarray(step["mount"]["T_parent_brick"], float) \
        @ T_brick_part(lib, part, step["type"])
    M = T.copy()
    M[:3, 3] = T[:3, 3] / LDU_M
    return part, 71, M
