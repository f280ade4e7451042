"""The prop model (``waldo-prop`` v1, JSON; documented in docs/registration.md).

What registration must know about how the physical prop is built, beyond the
tag layout: per brick (ids as in the tag layout / scene, e.g. ``large2``,
``beam1``) the element it carries, its parent brick, the joint between them
(motor axis and a point on it, in the brick's frame) and the brick's rest pose
in its parent's frame, plus the points of the brick that stand for bone heads
and tails of the character.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from waldo.mapping.jsonfile import check_header, load_json_file

FORMAT = "waldo-prop"
VERSION = 1
ROTARY_TYPES = ("large", "medium", "gyro")
LINEAR_TYPES = ("ultrasonic", "infrared", "hip")
POINT_ROLES = ("head", "tail", "z")


class PropModelError(ValueError):
    """A malformed prop model; the message is meant for the user."""


def element_type(element_id: str) -> str:
    """The element type of a shared element id: ``large2`` -> ``large``, ``hip.x`` -> ``hip``."""
    if element_id.startswith("hip."):
        return "hip"
    return element_id.rstrip("0123456789")


def element_kind(element_id: str) -> str:
    """``"rotary"`` (degrees), ``"linear"`` (metres) or ``"command"`` (touch) for an element id."""
    t = element_type(element_id)
    if t in ROTARY_TYPES:
        return "rotary"
    if t in LINEAR_TYPES:
        return "linear"
    if t == "touch":
        return "command"
    raise PropModelError(f"unknown element {element_id!r} (expected ids like large1, medium1, gyro1, "
                         f"ultrasonic1, infrared1, touch1, hip.x)")


@dataclass(frozen=True)
class Joint:
    """A motor joint: unit ``axis`` and a ``pivot`` on it, both in the child brick's frame (metres).

    The reading grows when the brick turns right-handedly about ``axis``
    relative to its parent.
    """
    axis: np.ndarray
    pivot: np.ndarray


@dataclass(frozen=True)
class BonePoint:
    """A point of a brick (brick frame, metres) that stands for a bone's ``head``, ``tail`` or ``z``.

    ``z`` is the point one bone length from the head along the bone's rest z axis
    (it fixes the roll when a configuration has a single bone).
    """
    bone: str
    role: str
    position: np.ndarray


@dataclass(frozen=True)
class BrickModel:
    id: str
    element: str | None = None
    parent: str | None = None
    joint: Joint | None = None
    T_parent_brick: np.ndarray | None = None      # rest pose (joint at zero) in the parent's frame
    points: tuple = ()


@dataclass
class PropModel:
    """Bricks in file order (a parent may come after its child); ``configuration`` optional."""
    bricks: dict
    name: str = "prop"
    configuration: str | None = None
    roots: tuple = field(default_factory=tuple)

    def brick_of(self, element: str) -> BrickModel | None:
        for b in self.bricks.values():
            if b.element == element:
                return b
        return None

    def chain(self, brick_id: str) -> list:
        """Brick ids from the root of ``brick_id``'s tree down to ``brick_id`` itself."""
        out = [brick_id]
        while self.bricks[out[-1]].parent is not None:
            out.append(self.bricks[out[-1]].parent)
        return out[::-1]

    def root_of(self, brick_id: str) -> str:
        return self.chain(brick_id)[0]


def _vec(v, what, n=3):
    if (not isinstance(v, (list, tuple)) or len(v) != n
            or not all(isinstance(x, (int, float)) and not isinstance(x, bool) and math.isfinite(x) for x in v)):
        raise PropModelError(f"{what} must be a list of {n} finite numbers, got {v!r}")
    return np.array(v, float)


def _pose(v, what):
    if not isinstance(v, (list, tuple)) or len(v) != 4:
        raise PropModelError(f"{what} must be a 4x4 row-major matrix (list of 4 rows)")
    T = np.array([_vec(r, f"{what} row", 4) for r in v])
    R = T[:3, :3]
    if not np.allclose(R.T @ R, np.eye(3), atol=1e-5) or np.linalg.det(R) < 0 or not np.allclose(T[3], [0, 0, 0, 1]):
        raise PropModelError(f"{what} must be a rigid transform (orthonormal rotation, last row 0 0 0 1)")
    return T


def _brick(d, i):
    if not isinstance(d, dict) or not isinstance(d.get("id"), str) or not d["id"]:
        raise PropModelError(f"bricks[{i}] must be an object with a string 'id'")
    bid = d["id"]
    el = d.get("element")
    if el is not None:
        if not isinstance(el, str):
            raise PropModelError(f"brick {bid}: 'element' must be an element id or null")
        element_kind(el)
    parent = d.get("parent")
    if parent is not None and not isinstance(parent, str):
        raise PropModelError(f"brick {bid}: 'parent' must be a brick id or null")
    joint = None
    if d.get("joint") is not None:
        j = d["joint"]
        if not isinstance(j, dict):
            raise PropModelError(f"brick {bid}: 'joint' must be an object with 'axis' and 'pivot'")
        a = _vec(j.get("axis"), f"brick {bid}: joint.axis")
        if np.linalg.norm(a) < 1e-9:
            raise PropModelError(f"brick {bid}: joint.axis must not be zero")
        joint = Joint(a / np.linalg.norm(a), _vec(j.get("pivot", [0, 0, 0]), f"brick {bid}: joint.pivot"))
    T = None
    if parent is None:
        if joint is not None or d.get("T_parent_brick") is not None:
            raise PropModelError(f"brick {bid}: a root brick (no parent) has no joint and no T_parent_brick")
    else:
        if d.get("T_parent_brick") is None:
            raise PropModelError(f"brick {bid}: needs 'T_parent_brick', its rest pose in {parent}'s frame")
        T = _pose(d["T_parent_brick"], f"brick {bid}: T_parent_brick")
    if el is not None and element_kind(el) == "rotary" and joint is None:
        raise PropModelError(f"brick {bid}: it carries {el}, which measures an angle, so it needs a parent "
                             f"brick and a 'joint'")
    pts = []
    for k, p in enumerate(d.get("points", []) or []):
        if not isinstance(p, dict) or not isinstance(p.get("bone"), str) or p.get("at") not in POINT_ROLES:
            raise PropModelError(f"brick {bid}: points[{k}] must be {{\"bone\": name, \"at\": "
                                 f"\"head\"|\"tail\"|\"z\", \"position\": [x, y, z]}}")
        pts.append(BonePoint(p["bone"], p["at"], _vec(p.get("position"), f"brick {bid}: points[{k}].position")))
    return BrickModel(bid, el, parent, joint, T, tuple(pts))


def prop_from_dict(doc) -> PropModel:
    """Validate a parsed ``waldo-prop`` document."""
    check_header(doc, FORMAT, VERSION, "prop model", PropModelError)
    raw = doc.get("bricks")
    if not isinstance(raw, list) or not raw:
        raise PropModelError("a prop model needs a non-empty 'bricks' list")
    bricks = {}
    for i, d in enumerate(raw):
        b = _brick(d, i)
        if b.id in bricks:
            raise PropModelError(f"brick {b.id} appears twice")
        bricks[b.id] = b
    seen_el = {}
    for b in bricks.values():
        if b.parent is not None and b.parent not in bricks:
            raise PropModelError(f"brick {b.id}: parent {b.parent!r} is not a brick of the model")
        if b.element is not None:
            if b.element in seen_el:
                raise PropModelError(f"element {b.element} is carried by both {seen_el[b.element]} and {b.id}")
            seen_el[b.element] = b.id
    for b in bricks.values():
        path, cur = [b.id], b.parent
        while cur is not None:
            if cur in path:
                raise PropModelError("parent cycle: " + " -> ".join(path + [cur]))
            path.append(cur)
            cur = bricks[cur].parent
    conf = doc.get("configuration")
    if conf is not None and not isinstance(conf, str):
        raise PropModelError("'configuration' must be a configuration name of the rig map")
    roots = tuple(b.id for b in bricks.values() if b.parent is None)
    return PropModel(bricks, str(doc.get("name", "prop")), conf, roots)


def load_prop(path) -> PropModel:
    """Read a prop model file; errors are :class:`PropModelError` naming the file."""
    return load_json_file(path, prop_from_dict, PropModelError)


def prop_to_dict(model: PropModel) -> dict:
    """Serialise a :class:`PropModel` back to its ``waldo-prop`` document."""
    out = []
    for b in model.bricks.values():
        d = {"id": b.id, "element": b.element, "parent": b.parent}
        if b.joint is not None:
            d["joint"] = {"axis": b.joint.axis.tolist(), "pivot": b.joint.pivot.tolist()}
        if b.T_parent_brick is not None:
            d["T_parent_brick"] = np.asarray(b.T_parent_brick).tolist()
        if b.points:
            d["points"] = [{"bone": p.bone, "at": p.role, "position": p.position.tolist()} for p in b.points]
        out.append(d)
    doc = {"format": FORMAT, "version": VERSION, "name": model.name}
    if model.configuration is not None:
        doc["configuration"] = model.configuration
    doc["bricks"] = out
    return doc
