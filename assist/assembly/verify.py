"""Is the prop built as planned?  A step against the brick's port inventory and against tracked tag poses.

Ports (:func:`check_ports`): every step up to the one being checked must find
its device type on its port (EV3 type codes from ``Client.inventory()``), and no
device on a port the plan leaves free may change the ids the brick gives the
planned ones (:func:`capture.ev3.stream.elements_for` numbers per type in port
order).  Poses (:func:`check_pose`): the new brick must be tracked, and its
pose relative to its parent's must match the plan's ``T_parent_brick`` within
a tolerance.  A motor's joint may be at any angle, so only its *swing* (the
rotation that is not about the joint axis) and the place of its pivot count,
as registration does (docs/registration.md, ``swing`` and ``pivot``); a rigid
mount counts whole.  Every problem is one sentence saying what to do.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from waldo.assist.registration.geometry import angle_deg, apply, invert, swing_twist
from waldo.capture.ev3 import opcodes as op
from waldo.capture.ev3.client import PortInfo
from waldo.capture.ev3.stream import elements_for

from .mounts import FACES, FEATURE
from .ports import PORTS, a, short_name

MAX_DEG = 10.0         # default rotation tolerance (swing of a motor, whole rotation of a rigid mount)
MAX_MM = 10.0          # default position tolerance (pivot of a motor, origin of a rigid mount)


@dataclass
class StepCheck:
    """The verdict on one step: ``ok`` and, if not, what to fix (one sentence each)."""
    index: int
    what: str
    ok: bool
    problems: list = field(default_factory=list)


@dataclass
class PortReport:
    steps: list                                   # StepCheck per step checked
    problems: list = field(default_factory=list)  # strays that change the numbering
    notes: list = field(default_factory=list)     # harmless strays

    @property
    def ok(self) -> bool:
        return all(s.ok for s in self.steps) and not self.problems


def _type_ids(inventory) -> dict:
    """{port: EV3 type code} from a list of PortInfo (or a {port: code} dict); missing ports are empty."""
    if isinstance(inventory, dict):
        got = {str(k): int(v) for k, v in inventory.items()}
    else:
        got = {i.port: int(i.type_id) for i in inventory}
    return {p: got.get(p, op.TYPE_NONE) for p in PORTS}


def _empty(tid) -> bool:
    return tid in (op.TYPE_NONE, 0)


def port_problem(step: dict, actual: int) -> str | None:
    """What is wrong with ``step``'s port when the brick reports type code ``actual`` there (None: right)."""
    p, want, name, el = step["port"], step["type_id"], step["device"], step["element"]
    if actual == want:
        return None
    if _empty(actual):
        return f"port {p} has nothing; plug the {name} ({el}) into {p}"
    if actual == op.TYPE_PORT_ERROR:
        return f"port {p} reports a port error; unplug what is in {p} and plug the {name} ({el}) in again"
    return f"port {p} has {a(short_name(actual))}, expected {a(name)} ({el}); plug the {name} into {p} instead"


def step_label(step: dict) -> str:
    if step.get("port"):
        return f"{step['element']} on port {step['port']}"
    return str(step.get("brick"))


def check_ports(plan: dict, inventory, upto: int | None = None) -> PortReport:
    """Check steps 1..``upto`` (default all) of ``plan`` against a port inventory."""
    steps = plan["steps"][: (len(plan["steps"]) if upto is None else upto)]
    tids = _type_ids(inventory)
    out = []
    for s in steps:
        prob = port_problem(s, tids[s["port"]]) if s.get("port") else None
        out.append(StepCheck(s["index"], step_label(s), prob is None, [prob] if prob else []))
    report = PortReport(out)
    planned = {s["port"]: s for s in plan["steps"] if s.get("port")}
    final = {p: (planned[p]["type_id"] if p in planned else tids[p]) for p in PORTS}
    ids = {e.port: e.id for e in elements_for([PortInfo(p, final[p], 0) for p in PORTS])}
    shifted = {p: s for p, s in planned.items() if ids.get(p) != s["element"]}
    for p in PORTS:
        if p in planned or _empty(tids[p]):
            continue
        name = short_name(tids[p])
        hit = [q for q, s in shifted.items() if final[q] == tids[p] and PORTS.index(q) > PORTS.index(p)]
        if hit:
            q = hit[0]
            report.problems.append(f"port {p} has {a(name)}, which the plan does not use: the brick would call it "
                                   f"{ids.get(p)} and the {name} on port {q} {ids.get(q)} instead of "
                                   f"{planned[q]['element']}; unplug it")
        else:
            report.notes.append(f"port {p} has {a(name)} that this configuration does not use"
                                + (f" (the brick calls it {ids[p]})" if p in ids else "") + "; it does no harm")
    return report


# ---------------------------------------------------------------- poses
@dataclass
class PoseCheck:
    """``status``: ``ok``, ``off`` (not as planned), ``unseen`` (cannot tell) or ``skipped`` (nothing to see)."""
    index: int
    brick: str | None
    status: str
    problems: list = field(default_factory=list)
    rotation_deg: float | None = None      # swing (motor) or whole rotation (rigid) off the plan
    position_mm: float | None = None       # pivot (motor) or origin (rigid) off the plan
    twist_deg: float | None = None         # a motor's joint angle (free; for information)


def _pose(poses, bid):
    v = poses.get(bid)
    if v is None:
        return None
    if hasattr(v, "status"):               # a capture.tags BrickPose
        return None if v.status != "tracked" else np.asarray(v.T_cam_brick, float)
    return np.asarray(v, float)


def _face(v) -> str:
    return max(FACES, key=lambda f: float(np.asarray(FACES[f], float) @ np.asarray(v, float)))


def _moves(delta, parent) -> str:
    big = max(float(np.max(np.abs(delta))), 1e-9)
    parts = [f"{abs(v) * 1000:.0f} mm towards {parent}'s {_face(np.sign(v) * np.eye(3)[i])} face"
             for i, v in enumerate(delta) if abs(v) >= max(0.003, 0.3 * big)]
    return " and ".join(parts)


def _feature(step, axis_index) -> str:
    if axis_index == 0:
        return FEATURE.get(step["type"], "front")
    return "top" if axis_index == 2 else "right side"


def check_pose(plan: dict, index: int, poses: dict, max_deg=MAX_DEG, max_mm=MAX_MM) -> PoseCheck:
    """Check step ``index``'s brick against tracked poses ``{brick id: T_cam_brick 4x4, BrickPose or None}``."""
    step = plan["steps"][index - 1]
    bid, parent = step.get("brick"), step.get("parent")
    if bid is None:
        return PoseCheck(index, None, "skipped")
    T_cb = _pose(poses, bid)
    if T_cb is None:
        return PoseCheck(index, bid, "unseen", [f"{bid} is not seen: turn the prop so that a tag of {bid} faces "
                                                f"the camera, or clear what hides it"])
    if parent is None:
        return PoseCheck(index, bid, "ok")
    T_cp = _pose(poses, parent)
    if T_cp is None:
        return PoseCheck(index, bid, "unseen", [f"{parent}, which {bid} mounts on, is not seen: turn the prop so "
                                                f"that a tag of {parent} faces the camera"])
    T_plan = np.asarray(step["mount"]["T_parent_brick"], float)
    T_meas = invert(T_cp) @ T_cb
    D = invert(T_plan) @ T_meas
    joint = step.get("joint")
    if joint is not None:
        axis, pivot = np.asarray(joint["axis"], float), np.asarray(joint["pivot"], float)
        twist, rot = swing_twist(D[:3, :3], axis)
        k = int(np.argmax(np.abs(axis)))
    else:
        pivot, twist, rot, k = np.zeros(3), None, angle_deg(D[:3, :3]), 0
    delta = apply(T_plan, pivot) - apply(T_meas, pivot)          # parent frame, metres: where it should go
    mm = float(np.linalg.norm(delta) * 1000)
    res = PoseCheck(index, bid, "ok", [], float(rot), mm, None if twist is None else float(twist))
    feat = _feature(step, k)
    if rot > max_deg:
        want, now = T_plan[:3, k], T_meas[:3, k]
        verb = "face" if feat.endswith("s") else "faces"
        how = f"turn it so that its {feat} {verb} the way {parent}'s {_face(want)} face does"
        if joint is None:
            how += f" and its top the way {parent}'s {_face(T_plan[:3, 2])} face does"
        if _face(now) != _face(want):
            how += f" (its {feat} {verb} the way {parent}'s {_face(now)} face does now)"
        what = "tilted off its axis" if joint is not None else "turned from the plan"
        res.problems.append(f"{bid} is {what} by {rot:.0f}° on {parent}: {how}")
    if mm > max_mm:
        res.problems.append(f"{bid} sits {mm:.0f} mm from its place on {parent}: move it {_moves(delta, parent)}")
    if res.problems:
        res.status = "off"
    return res


def check_poses(plan: dict, poses: dict, upto: int | None = None, max_deg=MAX_DEG, max_mm=MAX_MM) -> list:
    """:func:`check_pose` for steps 1..``upto`` (default all)."""
    n = len(plan["steps"]) if upto is None else upto
    return [check_pose(plan, i, poses, max_deg, max_mm) for i in range(1, n + 1)]
