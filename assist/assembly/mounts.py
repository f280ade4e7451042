"""Mounting the elements a prop builder leaves out, and saying where a brick mounts in words.

:func:`complete` adds a brick for every EV3 element the configuration uses but
no brick carries: a distance sensor bound to a bone's location looks along the
negative location axis (at a wall or the floor: moving the bone along +axis
grows the reading) and rides on the brick *upstream* of that bone's own motors
(the bone's location is in its parent's frame, docs/formats.md §3.3); a motor
bound to a location turns about that axis (a wheel or a rack); a touch
sensor (a command, §3.2 ``commands``) sits on the base with its button out.
Each is set against its carrier and slid outwards until it is clear of every
other brick (:class:`~.space.Placer`).
"""
from __future__ import annotations

import numpy as np

from waldo.assist.registration.geometry import invert

from .derive import _GYRO, Brick, _frame_x, bone_frames, shape_for
from .space import Placer, support
from .ports import EV3_TYPES, element_type

STUD = 0.008
FACES = {"front": (1, 0, 0), "back": (-1, 0, 0), "right": (0, 1, 0), "left": (0, -1, 0),
         "top": (0, 0, 1), "bottom": (0, 0, -1)}
FEATURE = {"large": "output hub", "medium": "output", "ultrasonic": "eyes", "infrared": "window",
           "touch": "button", "gyro": "front", "box": "front", "beam": "end"}
_ROTARY = ("large", "medium", "gyro")
_SIDES = [np.array(v, float) for v in ((1, 0, 0), (-1, 0, 0), (0, 1, 0), (0, 0, -1), (0, -1, 0))]


def _carrier(bricks, bone):
    return next((b for b in bricks if any(p["bone"] == bone and p["at"] == "head" for p in b.points)), None)


def _anchor(bricks, binding, rot_of):
    """The brick a sensor for ``binding`` rides on (see the module docstring)."""
    by_id = {b.id: b for b in bricks}
    b = _carrier(bricks, binding["bone"])
    if b is None:
        return bricks[0]
    if binding["channel"] == "loc":
        while b.parent is not None and rot_of.get(b.element) == binding["bone"]:
            b = by_id[b.parent]
    return b


def complete(bricks: list, config: dict) -> list:
    """The bricks plus one for every used EV3 element no brick carries (``added=True``)."""
    out = list(bricks)
    carried = {b.element for b in out if b.element}
    rot_of = {bd["element"]: bd["bone"] for bd in config["bindings"] if bd["channel"] == "rot"}
    frames = bone_frames(out)
    placer = Placer()
    for b in out:
        placer.add(b)
    for bd in config["bindings"]:
        el, t = bd["element"], element_type(bd["element"])
        if t not in EV3_TYPES or el in carried:
            continue
        anchor = _anchor(out, bd, rot_of)
        R_bone = frames.get(bd["bone"], (None, np.eye(3)))[1]
        a = R_bone[:, "xyz".index(bd["axis"])] * bd.get("sign", 1)
        T = np.eye(4)
        joint = None
        if t in _ROTARY:          # a motor (or gyro) bound to a location: it turns about that axis
            gyro = t == "gyro"
            T[:3, :3] = _frame_x(a) @ (_GYRO if gyro else np.eye(3))
            joint = {"axis": [0.0, 0.0, 1.0] if gyro else [1.0, 0.0, 0.0], "pivot": [0.0, 0.0, 0.0]}
            options = [s for s in _SIDES if abs(s @ a) < 0.5] or _SIDES
        else:                     # a distance sensor looks back along the axis
            T[:3, :3] = _frame_x(-a)
            options = [-a]
        b = Brick(el, el, shape_for(el, el), anchor.id, T, joint, added=True)
        out.append(placer.place(b, anchor, options))
        carried.add(el)
    root = out[0]
    for el in config.get("commands", {}) or {}:
        if element_type(el) in EV3_TYPES and el not in carried:
            best = None
            for d in _SIDES:          # the button looks out of the side it sits on
                T = np.eye(4)
                T[:3, :3] = _frame_x(d)
                b = Brick(el, el, shape_for(el, el), root.id, T, added=True)
                dist, T = placer.slide(b, root, d)
                if best is None or dist < best[0] - 1e-9:
                    best = (dist, T, b)
            best[2].T_prop = best[1]
            placer.add(best[2])
            out.append(best[2])
            carried.add(el)
    return out


def _face_of(v) -> str:
    """Name of the brick face whose outward normal is nearest the brick-frame direction ``v``."""
    return max(FACES, key=lambda f: float(np.asarray(FACES[f], float) @ v))


def describe_mount(brick: Brick, parent: Brick) -> dict:
    """Where ``brick`` sits on ``parent`` at rest: face, offset (studs), which way it faces, in words."""
    T = invert(parent.T_prop) @ brick.T_prop
    t = T[:3, 3]
    scores = {f: float(np.asarray(n, float) @ t) / max(support(parent, parent.T_prop[:3, :3] @ n, parent.T_prop), 1e-6)
              for f, n in FACES.items()}
    face = max(scores, key=scores.get)
    x_face, z_face = _face_of(T[:3, 0]), _face_of(T[:3, 2])
    studs = [round(float(v) / STUD * 2) / 2 for v in t]
    feat = FEATURE.get(brick.type, "front")
    pname = parent.id if parent.element in (None, parent.id) else f"{parent.id} (the brick with {parent.element})"
    text = (f"on the {face} side of {pname}, its centre {_studs_text(studs)} from {parent.id}'s centre; "
            f"its {feat} facing the way {parent.id}'s {x_face} face does, its top the way {parent.id}'s "
            f"{z_face} face does")
    return {"parent": parent.id, "face": face, "offset_studs": studs, "offset_m": [round(float(v), 6) for v in t],
            "x_towards": x_face, "z_towards": z_face, "T_parent_brick": np.round(T, 6).tolist(), "text": text}


def _studs_text(studs) -> str:
    names = (("front", "back"), ("right", "left"), ("up", "down"))
    parts = [f"{abs(v):g} stud{'s' if abs(v) != 1 else ''} {names[i][0] if v > 0 else names[i][1]}"
             for i, v in enumerate(studs) if abs(v) >= 0.5]
    return ", ".join(parts) if parts else "right at the centre"

