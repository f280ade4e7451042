"""Synthetic props for tests, benchmarks and demos: a prop model plus a rendered scene with ground truth.

:func:`build_prop` turns a rig-map configuration into a prop built as a scaled
copy of the character (a passive base beam, then one motor brick per rotary
binding, chained like the configuration's source armature, each motor's axis
along the bone axis it drives); :func:`prop_scene` places that prop in front
of a camera at a distance and tilt, turns its joints by given angles and
returns a ``waldo-scene`` document with tags on the camera-facing faces.
This is test equipment: the scene goes through the real renderer and the
real tag tracker.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.spatial.transform import Rotation

from waldo.render.bricks import TAG_BORDER, brick_type

from .clearance import blocked_faces
from .geometry import apply, bone_rest_matrix, invert, make_T, rotation_about
from .model import FORMAT, VERSION, element_kind, prop_from_dict

PLATE_STUDS = 7
TAG_SIZE = 0.0448                     # sticker 56 mm on a 7x7-stud (56 mm) plate
MIN_TAG = 0.016
BASE_SIZE = (0.064, 0.064, 0.04)       # the passive base the prop stands on (a box brick)


@dataclass
class SyntheticProp:
    """``model_doc`` (waldo-prop), per brick its type and rest pose in the prop frame (armature space × scale)."""
    model_doc: dict
    types: dict                       # brick id -> brick type
    T_prop_brick: dict                # brick id -> 4x4 rest pose, prop frame (metres)
    scale: float                      # prop metres per armature unit
    front: tuple = (0.0, -1.0, 0.0)   # prop-frame direction meant to face the camera

    @property
    def model(self):
        return prop_from_dict(self.model_doc)


def _frame_with_x(x, towards=(0.0, -1.0, 0.0), alt=(0.0, 0.0, 1.0)):
    """Brick axes with brick x along ``x`` and the brick's ``left`` face (−y) turned to ``towards``."""
    x = np.asarray(x, float) / np.linalg.norm(x)
    ref = -np.asarray(towards, float)
    if abs(ref @ x) > 0.8:
        ref = np.asarray(alt, float)
    y = ref - (ref @ x) * x
    y /= np.linalg.norm(y)
    return np.column_stack([x, y, np.cross(x, y)])


def _motor_frame(axis, front, up=(0.0, 0.0, 1.0)):
    """(R_prop_brick, joint axis in the brick frame) for a motor turning about ``axis`` (prop frame).

    The motor is turned so that its ``back`` face (−x, opposite the output, a
    face perpendicular to the axis) looks towards the camera side or up, and
    its ``left`` face towards the camera; the joint axis is then +x or −x.
    """
    a = np.asarray(axis, float) / np.linalg.norm(axis)
    f = np.asarray(front, float) / np.linalg.norm(front)
    x = a if a @ (f + np.asarray(up, float)) < 0 else -a
    side = np.cross(f, up)
    R = _frame_with_x(x, towards=f, alt=side / np.linalg.norm(side))
    return R, np.array([1.0, 0, 0]) if x @ a > 0 else np.array([-1.0, 0, 0])


def build_prop(armature, config: dict, scale: float = 0.15, base_drop: float = 0.06,
               front=(0.0, -1.0, 0.0), drops=None,
               base_offset=(0.0, 0.0, 0.0)) -> SyntheticProp:
    """A prop for ``config`` whose rest pose is ``armature``'s rest pose scaled by ``scale``.

    ``front`` is the side of the prop (prop frame = armature axes) that will face the camera.
    ``drops`` ({bone: metres}) lowers the motors of a bone (and, for the first bone, the base) by
    that much along −z, to make room between motors of a small prop; the bone points they carry
    stay where the scaled character has them.  ``base_offset`` (prop frame, metres) moves the base
    box from under the first bone's head, e.g. up beside the motor it carries, so that their tags
    neither stack up in the view (one plate hiding the other) nor put the base out of a close view.

    Brick ids follow the scene's per-type numbering in creation order; the
    element a brick carries is named separately (they need not match).
    """
    rot = {}
    for bd in config["bindings"]:
        if bd["channel"] == "rot" and element_kind(bd["element"]) == "rotary":
            rot.setdefault(bd["bone"], []).append(bd)
    for v in rot.values():
        v.sort(key=lambda bd: bd["slot"])
    counters, types, T_prop, bricks = {}, {}, {}, []

    def new_id(t):
        counters[t] = counters.get(t, 0) + 1
        return f"{t}{counters[t]}"

    nodes = config.get("prop") or [{"id": i, "parent": None, "target": b} for i, b in enumerate(config["bones"])]
    by_id = {n["id"]: n for n in nodes}
    roots = [n for n in nodes if n.get("parent") is None]
    first = armature[roots[0]["target"]]
    base = new_id("box")
    types[base] = ("box", BASE_SIZE)
    side = np.cross(front, [0, 0, 1.0])
    drops = dict(drops or {})
    T_prop[base] = make_T(_frame_with_x(side, towards=front),
                          scale * np.asarray(first.head) - [0, 0, base_drop + drops.get(roots[0]["target"], 0.0)]
                          + np.asarray(base_offset, float))
    bricks.append({"id": base, "element": None, "parent": None})
    last_of = {}
    order = sorted(nodes, key=lambda n: n.get("level", 0))
    for n in order:
        bone = n["target"]
        parent = base if n.get("parent") is None else last_of[by_id[n["parent"]]["id"]]
        b = armature[bone]
        h, t = scale * np.asarray(b.head), scale * np.asarray(b.tail)
        M = bone_rest_matrix(b.head, b.tail, b.roll)
        chain = rot.get(bone, [])
        for k, bd in enumerate(chain):
            el = bd["element"]
            typ = "medium" if el.startswith("medium") else "large"
            bid = new_id(typ)
            types[bid] = (typ, None)
            pos = h + (t - h) * (k + 1) / (len(chain) + 1) - [0, 0, drops.get(bone, 0.0)]
            R, jaxis = _motor_frame(M[:, "xyz".index(bd["axis"])] * bd.get("sign", 1), front)
            T_prop[bid] = make_T(R, pos)
            bricks.append({"id": bid, "element": el, "parent": parent,
                           "joint": {"axis": jaxis.tolist(), "pivot": [0.0, 0.0, 0.0]},
                           "T_parent_brick": (invert(T_prop[parent]) @ T_prop[bid]).tolist()})
            parent = bid
        last_of[n["id"]] = parent
        carrier = next(x for x in bricks if x["id"] == parent)
        L = np.linalg.norm(t - h)
        pts = {"head": h, "tail": t, "z": h + L * M[:, 2]}
        carrier.setdefault("points", []).extend(
            {"bone": bone, "at": role, "position": apply(invert(T_prop[parent]), p).tolist()}
            for role, p in pts.items())
    doc = {"format": FORMAT, "version": VERSION, "name": f"synthetic prop for {config['name']}",
           "configuration": config["name"], "bricks": bricks}
    return SyntheticProp(doc, types, T_prop, scale, tuple(float(v) for v in front))


def posed_bricks(prop: SyntheticProp, angles: dict) -> dict:
    """T_prop_brick of every brick with its joint turned by ``angles`` (brick id -> degrees)."""
    model = prop.model
    out = {}
    for bid in model.bricks:
        T = prop.T_prop_brick[model.chain(bid)[0]]
        for cid in model.chain(bid)[1:]:
            b = model.bricks[cid]
            T = T @ b.T_parent_brick
            if b.joint is not None:
                T = T @ rotation_about(b.joint.axis, b.joint.pivot, angles.get(cid, 0.0))
        out[bid] = T
    return out


def viewing_pose(prop: SyntheticProp, distance_m: float, tilt_deg: float, rng) -> np.ndarray:
    """T_cam_prop: the prop's ``front`` towards an OpenCV camera at ``distance_m``, tilted by ``tilt_deg``.

    The tilt axis lies within 60° of the image's horizontal and the tilt turns
    the view upwards: the camera sits *below* the prop's centre and looks up at
    it (a prop held up in front of a Kinect on a desk) and partly from a side.
    """
    f = -np.asarray(prop.front, float) / np.linalg.norm(prop.front)   # viewing direction, prop frame
    side = np.cross(f, [0, 0, 1.0])
    side /= np.linalg.norm(side)
    R0 = np.vstack([side, np.cross(f, side), f])                      # rows: cam x, y (down), z in the prop frame
    a = rng.uniform(-np.pi / 3, np.pi / 3)       # tilted about a nearly horizontal axis: seen from above
    tilt = Rotation.from_rotvec(-np.radians(tilt_deg) * np.array([np.cos(a), np.sin(a), 0.0])).as_matrix()
    yaw = Rotation.from_rotvec(np.radians(rng.uniform(-10, 10)) * np.array([0, 1.0, 0])).as_matrix()
    R = tilt @ yaw @ R0
    c = np.mean([T[:3, 3] for T in prop.T_prop_brick.values()], axis=0)
    target = np.array([rng.uniform(-0.03, 0.03), rng.uniform(-0.03, 0.03), distance_m])
    return make_T(R, target - R @ c)


_FACE_NORMALS = {"front": (1, 0, 0), "back": (-1, 0, 0), "right": (0, 1, 0), "left": (0, -1, 0),
                 "top": (0, 0, 1), "bottom": (0, 0, -1)}


def _faces_towards_camera(T_cam_brick, typ, n=2, min_cos=0.25, back_first=("large", "medium"), bare=()):
    """Up to ``n`` faces most turned to the camera (OpenCV frame, camera at the origin).

    The ``back`` (perpendicular to the axis) of a motor type in ``back_first``
    comes first when it is visible at all; a motor's ``front`` carries its
    output, which would hide a tag.  Faces in ``bare`` are never tagged.
    """
    to_cam = -T_cam_brick[:3, 3] / np.linalg.norm(T_cam_brick[:3, 3])
    score = {f: float((T_cam_brick[:3, :3] @ np.asarray(v, float)) @ to_cam) for f, v in _FACE_NORMALS.items()
             if not (f == "front" and typ in ("large", "medium")) and f not in bare}
    ranked = sorted((f for f in score if score[f] > min_cos), key=score.get, reverse=True)
    if typ in back_first and "back" in ranked:
        ranked.remove("back")
        ranked.insert(0, "back")
    return ranked[:n]


@dataclass(frozen=True)
class TagPlan:
    """How the synthetic prop's motors carry tags: per motor type the number of tagged faces and the plate.

    Each tagged face of a motor gets a square plate of ``studs`` x ``studs``
    (1 stud = 8 mm) carrying one tag whose sticker covers the plate (black
    square = plate / 1.25).  The default is the original prop's: 7x7 plates
    (44.8 mm tags), two faces on a large motor, one on a medium motor, a
    motor's back face first whenever it is visible at all.

    ``back_first`` names the motor types that keep that back-first rule (the
    medium motor's back is its smallest face: without it, its tag goes on its
    most camera-facing face); ``clear_reach`` > 0 leaves bare every face that
    looks straight at another brick of the prop at rest within that many
    metres (:func:`assist.registration.clearance.blocked_faces`), as the
    building instructions would: such a tag is hidden from most views.
    """
    large_faces: int = 2
    medium_faces: int = 1
    studs: int = PLATE_STUDS
    box_studs: int | None = None      # plates on the base's tagged faces too (None: bare faces)
    back_first: tuple = ("large", "medium")   # motor types whose back face is tagged first when visible
    clear_reach: float = 0.0          # leave bare every face that looks at another brick within this (m); 0: off

    @property
    def tag_size(self) -> float:
        """Black-square edge (metres) of a motor's tag."""
        return round(self.studs * 0.008 / TAG_BORDER, 4)


def prop_scene(prop: SyntheticProp, T_cam_prop, angles: dict, seed=0, frames=1, noise=True, occlude=None,
               name="registration", plan: TagPlan = TagPlan()) -> tuple:
    """(``waldo-scene`` dict, {brick id: T_cam_brick}) with the camera frame as the world frame.

    ``occlude`` names a brick hidden behind a box placed between it and the camera; ``plan``
    says how many faces of each motor carry a tag and how big (:class:`TagPlan`).
    """
    poses = {bid: T_cam_prop @ T for bid, T in posed_bricks(prop, angles).items()}
    bare = blocked_faces(prop.T_prop_brick, prop.types, plan.clear_reach) if plan.clear_reach > 0 else {}
    scene_bricks, next_tag = [], 0
    for bid in prop.model.bricks:
        typ, length = prop.types[bid]
        T = poses[bid]
        faces = _faces_towards_camera(T, typ, n=plan.medium_faces if typ == "medium" else plan.large_faces,
                                      back_first=plan.back_first, bare=bare.get(bid, ()))
        d = {"type": typ, "position": T[:3, 3].tolist(),
             "quaternion_wxyz": list(np.roll(Rotation.from_matrix(T[:3, :3]).as_quat(), 1)), "tags": []}
        if typ == "box":
            d["size"] = list(length)
            bt = brick_type("box", size=length)
        else:
            bt = brick_type(typ)
        for f in faces:
            if typ in ("large", "medium"):         # motors: a tag plate on each tagged face
                d.setdefault("mounts", []).append({"face": f, "studs": [plan.studs, plan.studs]})
                size = plan.tag_size
            elif plan.box_studs:                    # the base with plates as well
                d.setdefault("mounts", []).append({"face": f, "studs": [plan.box_studs, plan.box_studs]})
                size = round(plan.box_studs * 0.008 / TAG_BORDER, 4)
            else:                                  # the base: the biggest tag the bare face takes
                size = min(0.0448, np.floor((min(bt.faces[f].size) - 0.004) / TAG_BORDER / 0.0008) * 0.0008)
                if size < MIN_TAG:
                    continue
            d["tags"].append({"id": next_tag, "face": f, "size": round(float(size), 4)})
            next_tag += 1
        scene_bricks.append(d)
    if occlude is not None:
        p = poses[occlude][:3, 3]
        scene_bricks.append({"type": "box", "size": [0.13, 0.13, 0.01], "position": (p * 0.8).tolist(),
                             "quaternion_wxyz": [1, 0, 0, 0]})
    far = max(T[2, 3] for T in poses.values()) + 0.4
    doc = {"format": "waldo-scene", "version": 1, "name": name, "seed": int(seed), "frames": int(frames),
           "camera": {"intrinsics": "kinect", "position": [0, 0, 0], "rotation_deg": [0, 0, 0]},
           "noise": {"depth": bool(noise), "color": bool(noise)},
           "planes": [{"position": [0, 0, far], "rotation_deg": [0, 0, 0], "size": [4.0, 3.0]}],
           "bricks": scene_bricks}
    return doc, poses
