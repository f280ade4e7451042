"""The next step's ghost in real LDraw geometry, at the pose it must take on the tracked sub-assembly.

Two sources, the first that applies:

* the **LEGO plan** (:class:`LegoGhost`, issue "Buildable props"): the step's own LEGO parts (the block of
  :mod:`assist.assembly.lego` that adds its element, and the tag panel of the link it drives) at rest
  relative to the tracked link they are pinned to, when the tracker follows the LEGO prop's links
  (its ``layout.json``);
* the **boxes plan**: the real part of the step's device (95658 large motor, 99455 medium motor, ...,
  :data:`assist.assembly.lego.parts.DEVICE_PART`) placed where the plan's brick goes:
  ``T_cam_parent @ mount.T_parent_brick``, with the part's output hub along the brick's x (the plan's
  joint axis) and its up (LDraw −y) along the brick's z, the centre of the part's bounding box on the
  brick's origin.

Without an LDraw library the engine draws the plan's box outline instead (:mod:`render.instructions`).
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


class LegoGhost:
    """The LEGO plan's own parts of a step (issue "Buildable props", :mod:`assist.assembly.lego`).

    For the step that adds element ``e``: the pieces of its block (the motor, its pins, axle and
    liftarm, the child link's beam) and of the tag panel that makes the new link trackable, placed at
    rest relative to the link the block's housing is pinned to.  That link is tracked by its own tag
    panel under its brick id (:func:`assist.assembly.lego.tags.brick_id`: ``base`` or the element that
    turns it), as the LEGO prop's ``layout.json`` names it; its brick frame is
    :func:`assist.assembly.lego.tags.brick_frames`' (prop axes, metres, origin on the joint's pivot).
    """

    def __init__(self, prop):
        from waldo.assist.assembly.lego.tags import brick_frames, brick_id
        self.prop = prop
        self.frames = brick_frames(prop)
        self.brick_id = lambda link: brick_id(prop, link)
        self.blocks = {b.element: b for b in prop.blocks if b.element}
        self._by_id = {b.id: b for b in prop.blocks}

    def pieces(self, element) -> list:
        """Indices into ``prop.pieces`` of the step that adds ``element`` (its block, then its child's panel)."""
        blk = self.blocks.get(element)
        if blk is None:
            return []
        out = list(blk.pieces)
        panel = self.prop.tags.get(blk.child) if blk.child else None
        if panel is not None and panel.get("block") in self._by_id:
            out += self._by_id[panel["block"]].pieces
        return out

    def built(self, steps) -> set:
        """Brick ids of the links that ``steps`` build: the base, then the link each element turns."""
        out = {"base"} if steps else set()
        for s in steps:
            blk = self.blocks.get(s.get("element"))
            if blk is not None and blk.child:
                out.add(self.brick_id(blk.child))
        return out

    def parent(self, element) -> str | None:
        """The brick id of the tracked link the step's block goes on, or None."""
        blk = self.blocks.get(element)
        return None if blk is None else self.brick_id(blk.link)

    def pose_step(self, step) -> dict | None:
        """The plan step's pose check on the LEGO prop, as :func:`assist.assembly.verify.check_pose` takes it.

        The step's block makes its child link trackable (its tag panel, brick id the element): the child
        must sit on the link the block is pinned to as the design has it at rest, with the joint free.
        Brick frames have the prop's axes with their origin on the link's pivot, so the planned pose of
        the child in its parent's frame is the pivots' offset (no rotation), the joint axis is the child
        link's own (prop frame = brick frame axes) and it turns about the child's origin.  None when the
        step adds no new tracked link (a sensor on a link already there) or has no LEGO block.
        """
        blk = self.blocks.get(step.get("element"))
        if blk is None or not blk.child or blk.child not in self.prop.tags:
            return None
        child = self.prop.links[blk.child]
        T = np.linalg.inv(self.frames[blk.link]) @ self.frames[blk.child]
        out = {"index": 1, "brick": self.brick_id(blk.child), "parent": self.brick_id(blk.link),
               "type": step.get("type"), "mount": {"T_parent_brick": T.tolist()}, "joint": None}
        if child.axis is not None:
            out["joint"] = {"axis": (np.asarray(child.axis, float) / np.linalg.norm(child.axis)).tolist(),
                            "pivot": [0.0, 0.0, 0.0]}
        return out

    def placements(self, step, poses) -> list | None:
        """``[(part, colour, matrix part -> camera, LDU)]`` of the step's pieces, or None (no LEGO block for
        it, or its parent link is not tracked in ``poses`` {brick id: T_cam_brick, m})."""
        element = step.get("element")
        blk = self.blocks.get(element)
        T = poses.get(self.parent(element)) if blk is not None else None
        if T is None:
            return None
        T_cam_prop = np.asarray(T, float) @ np.linalg.inv(self.frames[blk.link])      # metres
        S = T_cam_prop.copy()
        S[:3, 3] = T_cam_prop[:3, 3] / LDU_M                                           # camera LDU
        out = []
        for i in self.pieces(element):
            p = self.prop.pieces[i]
            out.append((p.part, int(p.colour), S @ p.T))
        return out
