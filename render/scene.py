"""The scene file (``waldo-scene`` v1, JSON; documented in docs/scenes.md).

:func:`load_scene` / :func:`scene_from_dict` validate a document and return a
:class:`Scene`; :meth:`Scene.brick_pose` and :meth:`Scene.camera_pose` give the
world poses at a frame.  Every problem raises :class:`SceneError` with one
sentence meant for the user.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from . import bricks as B
from .geometry import euler_xyz_deg, look_at_camera, make_T, rotvec_to_matrix
from .tagtex import MAX_ID
from waldo.mapping.jsonfile import check_header, load_json_file

FORMAT = "waldo-scene"
VERSION = 1
KINECT_V1 = {"fx": 525.0, "fy": 525.0, "cx": 319.5, "cy": 239.5, "width": 640, "height": 480}


class SceneError(ValueError):
    """A problem in a scene file; the message is meant for the user."""


@dataclass
class TagSpec:
    id: int
    face: str
    size: float                 # black-square edge, metres
    T_brick_tag: np.ndarray


@dataclass
class BrickSpec:
    id: str
    type: B.BrickType
    T_world_brick0: np.ndarray
    tags: list
    velocity: np.ndarray = field(default_factory=lambda: np.zeros(3))
    angular_velocity: np.ndarray = field(default_factory=lambda: np.zeros(3))   # rad/s, world frame


@dataclass
class Scene:
    name: str
    intrinsics: dict
    T_world_cam: np.ndarray
    bricks: list
    frames: int = 1
    fps: float = 30.0
    seed: int = 0
    depth_noise: bool = True
    color_noise: bool = True
    planes: list = field(default_factory=list)
    armature: dict | None = None
    light: tuple = (0.3, 0.5, 1.0)
    ambient: float = 0.35
    base_dir: Path = Path(".")

    def K(self) -> np.ndarray:
        i = self.intrinsics
        return np.array([[i["fx"], 0, i["cx"]], [0, i["fy"], i["cy"]], [0, 0, 1.0]])

    def time(self, k: int) -> float:
        """Timestamp of frame ``k`` (seconds)."""
        return k / self.fps

    def brick_pose(self, brick: BrickSpec, k: int) -> np.ndarray:
        """T_world_brick at frame ``k``: constant linear and angular velocity from frame 0."""
        t = self.time(k)
        T = brick.T_world_brick0.copy()
        T[:3, :3] = rotvec_to_matrix(brick.angular_velocity * t) @ T[:3, :3]
        T[:3, 3] = T[:3, 3] + brick.velocity * t
        return T

    def camera_pose(self, k: int) -> np.ndarray:
        """T_world_cam at frame ``k`` (the camera is static)."""
        return self.T_world_cam


def _num(v, what, lo=-math.inf, hi=math.inf):
    if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v) or not lo <= v <= hi:
        raise SceneError(f"{what} must be a number in [{lo}, {hi}], got {v!r}")
    return float(v)


def _vec(v, what, n=3):
    if not isinstance(v, (list, tuple)) or len(v) != n:
        raise SceneError(f"{what} must be a list of {n} numbers, got {v!r}")
    return np.array([_num(x, what) for x in v])


def _pose(d, what):
    """T from {"position": [m], "rotation_deg": [x, y, z]} or {"quaternion_wxyz": [...]} ."""
    if not isinstance(d, dict):
        raise SceneError(f"{what} must be an object")
    t = _vec(d.get("position", [0, 0, 0]), f"{what}.position")
    if "quaternion_wxyz" in d:
        w, x, y, z = _vec(d["quaternion_wxyz"], f"{what}.quaternion_wxyz", 4)
        n = math.sqrt(w * w + x * x + y * y + z * z)
        if n < 1e-9:
            raise SceneError(f"{what}.quaternion_wxyz must not be zero")
        w, x, y, z = w / n, x / n, y / n, z / n
        R = np.array([[1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
                      [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
                      [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)]])
    else:
        R = euler_xyz_deg(_vec(d.get("rotation_deg", [0, 0, 0]), f"{what}.rotation_deg"))
    return make_T(R, t)


def _intrinsics(v):
    if v is None or v == "kinect":
        return dict(KINECT_V1)
    if not isinstance(v, dict):
        raise SceneError("camera.intrinsics must be \"kinect\" or an object with fx, fy, cx, cy, width, height")
    out = {}
    for k in ("fx", "fy", "cx", "cy"):
        out[k] = _num(v.get(k), f"camera.intrinsics.{k}", 1e-3 if k in ("fx", "fy") else -1e6, 1e6)
    for k in ("width", "height"):
        x = v.get(k)
        if not isinstance(x, int) or isinstance(x, bool) or not 16 <= x <= 4096:
            raise SceneError(f"camera.intrinsics.{k} must be an integer from 16 to 4096, got {x!r}")
        out[k] = x
    return out


def _camera(c):
    if not isinstance(c, dict):
        raise SceneError("the scene needs a 'camera' object")
    intr = _intrinsics(c.get("intrinsics"))
    try:
        if "look_at" in c:
            T = look_at_camera(_vec(c.get("position"), "camera.position"), _vec(c["look_at"], "camera.look_at"),
                               _vec(c.get("up", [0, 0, 1]), "camera.up"))
        else:
            T = _pose(c, "camera")
    except ValueError as e:
        raise SceneError(f"camera: {e}") from None
    return intr, T


def _brick(d, i, counters, used_tags):
    what = f"bricks[{i}]"
    if not isinstance(d, dict) or not isinstance(d.get("type"), str):
        raise SceneError(f"{what} must be an object with a 'type'")
    try:
        bt = B.brick_type(d["type"], length=d.get("length"), size=d.get("size"))
        for j, m in enumerate(d.get("mounts", []) or []):
            if not isinstance(m, dict):
                raise ValueError(f"mounts[{j}] must be an object")
            bt = B.add_mount(bt, m.get("face"), _vec(m.get("studs"), f"mounts[{j}].studs", 2))
    except ValueError as e:
        raise SceneError(f"{what}: {e}") from None
    counters[bt.name] = counters.get(bt.name, 0) + 1
    bid = f"{bt.name}{counters[bt.name]}"
    tags = []
    for j, t in enumerate(d.get("tags", []) or []):
        tw = f"{what}.tags[{j}]"
        if not isinstance(t, dict):
            raise SceneError(f"{tw} must be an object")
        tid = t.get("id")
        if not isinstance(tid, int) or isinstance(tid, bool) or not 0 <= tid <= MAX_ID:
            raise SceneError(f"{tw}.id must be a tag36h11 id from 0 to {MAX_ID}, got {tid!r}")
        if tid in used_tags:
            raise SceneError(f"{tw}: tag id {tid} is used twice in the scene")
        used_tags.add(tid)
        face = t.get("face")
        if face not in bt.faces:
            raise SceneError(f"{tw}: a {bt.name} has no face {face!r} (faces: {', '.join(bt.faces)})")
        size = _num(t.get("size"), f"{tw}.size (black-square edge, metres)", 1e-3, 1.0)
        off = _vec(t.get("offset", [0, 0]), f"{tw}.offset", 2)
        rot = _num(t.get("rotation_deg", 0.0), f"{tw}.rotation_deg")
        f = bt.faces[face]
        if not B.sticker_fits(f, size, off, rot):
            raise SceneError(f"{tw}: a {size * 1000:.1f} mm tag (sticker {size * B.TAG_BORDER * 1000:.1f} mm) "
                             f"does not fit on face {face!r} of {bid} ({f.size[0] * 1000:.1f} x {f.size[1] * 1000:.1f} mm)")
        tags.append(TagSpec(tid, face, size, B.tag_transform(f, off, rot)))
    motion = d.get("motion") or {}
    if not isinstance(motion, dict):
        raise SceneError(f"{what}.motion must be an object")
    vel = _vec(motion.get("velocity", [0, 0, 0]), f"{what}.motion.velocity")
    av = np.radians(_vec(motion.get("angular_velocity_deg", [0, 0, 0]), f"{what}.motion.angular_velocity_deg"))
    return BrickSpec(bid, bt, _pose(d, what), tags, vel, av)


def scene_from_dict(doc, base_dir=".") -> Scene:
    """Validate a parsed ``waldo-scene`` document (see docs/scenes.md)."""
    check_header(doc, FORMAT, VERSION, "scene", SceneError, optional=True)
    intr, T_wc = _camera(doc.get("camera"))
    raw_bricks = doc.get("bricks")
    if not isinstance(raw_bricks, list) or not raw_bricks:
        raise SceneError("the scene needs a non-empty 'bricks' list")
    counters, used = {}, set()
    bricks = [_brick(d, i, counters, used) for i, d in enumerate(raw_bricks)]
    frames = doc.get("frames", 1)
    if not isinstance(frames, int) or isinstance(frames, bool) or not 1 <= frames <= 100000:
        raise SceneError(f"'frames' must be an integer from 1 to 100000, got {frames!r}")
    noise = doc.get("noise", {})
    if isinstance(noise, bool):
        noise = {"depth": noise, "color": noise}
    if not isinstance(noise, dict):
        raise SceneError("'noise' must be true, false or an object {\"depth\": bool, \"color\": bool}")
    seed = doc.get("seed", 0)
    if not isinstance(seed, int) or isinstance(seed, bool) or seed < 0:
        raise SceneError(f"'seed' must be a non-negative integer, got {seed!r}")
    planes = []
    for i, p in enumerate(doc.get("planes", []) or []):
        if not isinstance(p, dict):
            raise SceneError(f"planes[{i}] must be an object")
        planes.append({"T": _pose(p, f"planes[{i}]"),
                       "size": _vec(p.get("size", [2.0, 2.0]), f"planes[{i}].size", 2),
                       "color": _vec(p.get("color", [0.55, 0.5, 0.45]), f"planes[{i}].color")})
    arm = doc.get("armature")
    if arm is not None:
        if not isinstance(arm, dict) or not isinstance(arm.get("file"), str):
            raise SceneError("'armature' must be an object with a 'file' (a waldo-armature JSON)")
        arm = {"file": arm["file"], "T": _pose(arm, "armature"),
               "scale": _num(arm.get("scale", 1.0), "armature.scale", 1e-4, 1e4),
               "bone_width": _num(arm.get("bone_width", 0.1), "armature.bone_width", 0.0, 1.0)}
    light = doc.get("light", {}) or {}
    return Scene(name=str(doc.get("name", "scene")), intrinsics=intr, T_world_cam=T_wc, bricks=bricks,
                 frames=frames, fps=_num(doc.get("fps", 30.0), "'fps'", 0.1, 1000.0), seed=seed,
                 depth_noise=bool(noise.get("depth", True)), color_noise=bool(noise.get("color", True)),
                 planes=planes, armature=arm,
                 light=tuple(_vec(light.get("direction", [0.3, 0.5, 1.0]), "light.direction")),
                 ambient=_num(light.get("ambient", 0.35), "light.ambient", 0.0, 1.0), base_dir=Path(base_dir))


def load_scene(path) -> Scene:
    """Read and validate a scene file; errors are :class:`SceneError`."""
    return load_json_file(path, lambda doc: scene_from_dict(doc, base_dir=Path(path).parent), SceneError)
