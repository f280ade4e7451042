"""The prop a configuration is built as: its bricks, their rest poses, joints and bone points.

Either read from a prop model (``waldo-prop``, docs/registration.md) or derived
with :func:`assist.registration.synthetic.build_prop`: a passive base box, then
one motor per rotation binding, chained like the configuration's source
armature (the ``prop`` template of the rig map, paper §4.1.4), each motor's axis
along the bone axis it drives.  Without the character's armature the template
is laid out as a *canonical* armature: every bone upright, a split's children
fanned out left and right, bones long enough that their motors do not collide
— the paper's "elementary blocks" joined at standard mounting points (§4.1.5).

Elements the builder leaves out (distance sensors, motors bound to a location,
touch sensors) are then mounted rigidly beside the brick they move with
(:func:`.mounts.complete`).  Brick frames as in ``render/bricks.py``: x towards a
motor's output / a sensor's eyes or button, z up; metres.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from types import SimpleNamespace

import numpy as np

from waldo.assist.registration.geometry import bone_rest_matrix, invert, make_T
from waldo.assist.registration.synthetic import BASE_SIZE, build_prop
from waldo.render.bricks import brick_type

from .errors import AssemblyError
from .ports import EV3_TYPES, element_type
from .space import Placer

SPACING = 0.12            # m between motors along a canonical bone
ROOT_GAP = 0.16           # m between the roots of a canonical armature
FAN_DEG = 60.0            # angle between the children of a split (a .L/.R pair: each this far from upright)
UP = np.array([0.0, 0.0, 1.0])
FRONT = np.array([0.0, -1.0, 0.0])     # the prop's side meant to face the reader (and the camera)
_GYRO = np.array([[0.0, 0, 1], [1, 0, 0], [0, 1, 0]])   # brick z along the old x: the gyro measures about z


@dataclass
class Brick:
    """One brick of the prop: rest pose ``T_prop`` (prop frame, metres), joint in its own frame."""
    id: str
    element: str | None
    shape: dict                        # {"type": ..., "size": [m] for a box, "length": studs for a beam}
    parent: str | None
    T_prop: np.ndarray
    joint: dict | None = None          # {"axis": [3], "pivot": [3]} (brick frame)
    points: list = field(default_factory=list)
    added: bool = False                # mounted by :func:`complete`, not by the builder / prop model

    @property
    def type(self) -> str:
        return self.shape["type"]

    def brick_type(self):
        return brick_type(self.type, length=self.shape.get("length"), size=self.shape.get("size"))


def shape_for(brick_id: str, element: str | None) -> dict:
    """The brick's catalogue shape: the device it carries, else a box / beam from its id."""
    if element is not None and element_type(element) in EV3_TYPES:
        return {"type": element_type(element)}
    if brick_id.startswith("beam"):
        return {"type": "beam", "length": 7}
    return {"type": "box", "size": list(BASE_SIZE)}


def canonical_armature(config: dict) -> dict:
    """{bone: head, tail, roll} laying out the configuration's prop template upright (metres)."""
    nodes = [n for n in config.get("prop") or [] if n.get("target")]
    if not nodes:
        nodes = [{"id": i, "parent": None, "target": b} for i, b in enumerate(config["bones"])]
    by_id = {n["id"]: n for n in nodes}
    motors = {}
    for b in config["bindings"]:
        if b["channel"] == "rot" and element_type(b["element"]) in ("large", "medium", "gyro"):
            motors[b["bone"]] = motors.get(b["bone"], 0) + 1
    kids = {}
    for n in nodes:
        kids.setdefault(n.get("parent") if n.get("parent") in by_id else None, []).append(n)
    out = {}

    def place(n, head, direction):
        length = SPACING * (motors.get(n["target"], 0) + 1)
        tail = head + length * direction
        out[n["target"]] = SimpleNamespace(head=tuple(head), tail=tuple(tail), roll=_roll_facing(head, tail))
        ch = kids.get(n["id"], [])
        for j, c in enumerate(ch):
            k = len(ch)
            s = {"L": 1.0, "R": -1.0}.get(c.get("side"), 0.0)
            a = np.radians(FAN_DEG) * (s if s and k == 2 else (j - (k - 1) / 2))
            place(c, tail, np.array([np.sin(a), 0.0, np.cos(a)]))
    roots = kids.get(None, [])
    for i, r in enumerate(roots):
        place(r, np.array([(i - (len(roots) - 1) / 2) * ROOT_GAP, 0.0, 0.0]), UP)
    return out


def _roll_facing(head, tail) -> float:
    """The roll (radians) that turns a bone's z axis to the prop's front (−y) when the bone lies in the x-z plane."""
    R0 = bone_rest_matrix(head, tail, 0.0)
    v = R0[:, 1]
    z0 = R0[:, 2]
    return float(np.arctan2(np.cross(z0, FRONT) @ v, z0 @ FRONT))


def _template_only(config: dict) -> dict:
    """The configuration with template nodes that drive no bone left out (their children re-hung)."""
    nodes = config.get("prop") or []
    by_id = {n["id"]: n for n in nodes}

    def up(pid):
        while pid is not None and not by_id.get(pid, {}).get("target"):
            pid = by_id.get(pid, {}).get("parent")
        return pid
    kept = [dict(n, parent=up(n.get("parent"))) for n in nodes if n.get("target")]
    return dict(config, prop=kept)


def derived_bricks(config: dict, armature=None, scale: float = 1.0) -> list:
    """Bricks of a prop built by :func:`~assist.registration.synthetic.build_prop`; ids = element ids.

    ``armature`` (a :class:`mapping.armature.Armature`) shapes the prop as the character scaled
    by ``scale``; without it the canonical armature is used at scale 1.
    """
    cfg = _template_only(config)
    arm = armature if armature is not None else canonical_armature(cfg)
    if armature is None:
        scale = 1.0
    try:
        sp = build_prop(arm, cfg, scale=scale, base_drop=0.07, front=tuple(FRONT))
    except KeyError as e:
        raise AssemblyError(f"the armature has no bone {e.args[0]!r} of configuration {config['name']!r}") from None
    rename = {}
    for d in sp.model_doc["bricks"]:
        rename[d["id"]] = d["element"] or d["id"]
    out = []
    for d in sp.model_doc["bricks"]:
        el = d["element"]
        T = sp.T_prop_brick[d["id"]].copy()
        joint = d.get("joint")
        if el is not None and element_type(el) == "gyro":
            T[:3, :3] = T[:3, :3] @ _GYRO
            joint = {"axis": (_GYRO.T @ np.asarray(joint["axis"])).tolist(), "pivot": [0.0, 0.0, 0.0]}
        elif T[:3, 2] @ UP < -0.3:       # upside down: turn it half a turn about its own axis (x)
            T[:3, :3] = T[:3, :3] @ np.diag([1.0, -1.0, -1.0])
        out.append(Brick(rename[d["id"]], el, shape_for(d["id"], el), rename.get(d["parent"]), T, joint,
                         list(d.get("points", []))))
    out[0].T_prop = make_T(None, out[0].T_prop[:3, 3])          # the base box upright
    if armature is None:
        _compact(out)
    _fix_points(out, {d["id"]: sp.T_prop_brick[d["id"]] for d in sp.model_doc["bricks"]}, rename)
    return out


def _compact(bricks) -> None:
    """Slide every brick towards its parent, along the line between them, until it (nearly) touches."""
    by_id = {b.id: b for b in bricks}
    start = {b.id: b.T_prop[:3, 3].copy() for b in bricks}
    placer = Placer()
    for b in bricks:                  # build_prop lists parents before their children
        if b.parent is None:
            placer.add(b)
            continue
        d = start[b.id] - start[b.parent]
        placer.place(b, by_id[b.parent], [d if np.linalg.norm(d) > 1e-9 else UP])


def _fix_points(bricks, T_old, rename):
    """Re-express bone points in the frames of re-oriented bricks (the gyro turned about its axis)."""
    back = {v: k for k, v in rename.items()}
    for b in bricks:
        if b.points:
            M = invert(b.T_prop) @ T_old[back[b.id]]
            b.points = [dict(p, position=(M[:3, :3] @ np.asarray(p["position"]) + M[:3, 3]).tolist())
                        for p in b.points]


def model_bricks(model) -> list:
    """Bricks of a :class:`~assist.registration.model.PropModel`; roots set side by side along x."""
    out, T = [], {}
    roots = list(model.roots)

    def walk(bid):
        b = model.bricks[bid]
        if b.parent is None:
            T[bid] = make_T(None, [roots.index(bid) * ROOT_GAP * 2, 0.0, 0.0])
        else:
            T[bid] = T[b.parent] @ b.T_parent_brick
        joint = None if b.joint is None else {"axis": b.joint.axis.tolist(), "pivot": b.joint.pivot.tolist()}
        pts = [{"bone": p.bone, "at": p.role, "position": p.position.tolist()} for p in b.points]
        out.append(Brick(b.id, b.element, shape_for(b.id, b.element), b.parent, T[bid], joint, pts))
        for c in model.bricks.values():
            if c.parent == bid:
                walk(c.id)
    for r in roots:
        walk(r)
    return out


def bone_frames(bricks) -> dict:
    """{bone: (head, R)} at rest in the prop frame from the bricks' head / tail / z points."""
    pts = {}
    for b in bricks:
        for p in b.points:
            pts.setdefault(p["bone"], {})[p["at"]] = b.T_prop[:3, :3] @ np.asarray(p["position"]) + b.T_prop[:3, 3]
    out = {}
    for bone, d in pts.items():
        if "head" not in d or "tail" not in d or np.linalg.norm(d["tail"] - d["head"]) < 1e-9:
            continue
        R = bone_rest_matrix(d["head"], d["tail"], 0.0)
        if "z" in d:
            y = R[:, 1]
            z = d["z"] - d["head"] - ((d["z"] - d["head"]) @ y) * y
            if np.linalg.norm(z) > 1e-9:
                z /= np.linalg.norm(z)
                R = np.column_stack([np.cross(y, z), y, z])
        out[bone] = (d["head"], R)
    return out


def _frame_x(x):
    """Rotation with its x column along ``x`` and its z as close to up as it can be."""
    x = np.asarray(x, float) / np.linalg.norm(x)
    ref = UP if abs(x @ UP) < 0.8 else -FRONT
    z = ref - (ref @ x) * x
    z /= np.linalg.norm(z)
    return np.column_stack([x, np.cross(z, x), z])
