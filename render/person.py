"""A person of human proportions in front of a floor and a wall, rendered as Kinect v1 RGB-D, with the true hip.

Proportions are fractions of the stature H (heights above the floor), from the
segment table of Drillis & Contini (1966) as drawn in D. A. Winter,
*Biomechanics and Motor Control of Human Movement* (4th ed., 2009), Fig. 4.1:
head top 1.000, chin 0.870, shoulder 0.818, elbow 0.630, hip (greater
trochanter) 0.530, wrist 0.485, knee 0.285, ankle 0.039; shoulder width 0.259,
hip width 0.191, foot length 0.152; thigh 0.245 and shank 0.246 long.  Depths
(front to back) are not in that table; the defaults (pelvis 0.14 H, chest
0.13 H) are close to the buttock and chest depths of adult anthropometric
surveys and are parameters, so tests can vary them.

The body is a set of rigid parts (an elliptic loft for the trunk, tapered
capsules for the limbs, an ellipsoid head, boxes for the feet) uploaded once and
moved per frame.  A :class:`PersonPose` places the hip centre over the floor
point (x, y) and lowers it by ``squat`` metres (knees bend forward, feet stay,
trunk upright).

World frame: z up, floor z = 0; the camera stands at (0, 0, height) looking
along +y (pitched down by ``pitch_deg``); the person faces the camera, so the
person's right is world -x.  **Ground truth**: the hip centre is the midpoint
of the two hip joints, at height 0.530 H − squat on the trunk's axis (the
Kinect SDK's HipCenter joint).  ``truth["hip_user"]`` is it in the floor-aligned
user frame of ``docs/body.md``: origin on the floor below the camera, y up,
z the camera's view direction made horizontal, x = y × z (the camera's left,
the person's right).
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from .geometry import box_mesh, invert, look_at_camera, make_T, rot_axis
from .gl import Rasteriser
from .noise import KinectV1Noise, exact_depth, kinect_v1_depth
from .output import write_json, write_png
from .renderer import RenderedFrame, _plane_texture, _quad
from .scene import KINECT_V1

HIP, KNEE, ANKLE, SHOULDER, ELBOW, WRIST, CHIN = 0.530, 0.285, 0.039, 0.818, 0.630, 0.485, 0.870
THIGH, SHANK = 0.245, 0.246
PERSON_OBJ, FLOOR_OBJ, WALL_OBJ, CLUTTER_OBJ = 1, 1000, 1001, 1002
SKIN, SHIRT, TROUSERS = (0.8, 0.62, 0.5), (0.25, 0.4, 0.7), (0.2, 0.2, 0.25)


@dataclass(frozen=True)
class PersonModel:
    """Body dimensions: ``stature`` in metres, the rest as fractions of the stature."""
    stature: float = 1.75
    hip_width: float = 0.191          # Drillis & Contini
    pelvis_depth: float = 0.14
    chest_depth: float = 0.13
    hip_joint_spacing: float = 0.10    # between the two hip joint centres


@dataclass(frozen=True)
class PersonPose:
    """Floor point (x, y) under the hip centre (metres, world) and the hip drop ``squat`` (metres)."""
    x: float = 0.0
    y: float = 2.5
    squat: float = 0.0


def _orient(axis):
    """Rotation taking local +z to the unit vector ``axis``."""
    a = np.asarray(axis, float) / np.linalg.norm(axis)
    ref = np.array([1.0, 0, 0]) if abs(a[0]) < 0.9 else np.array([0, 1.0, 0])
    u = np.cross(ref, a)
    u /= np.linalg.norm(u)
    return np.column_stack([u, np.cross(a, u), a])


def loft(rings, n=24, cap=True):
    """Tube through elliptic rings ``(z, cx, cy, a, b)`` (a along x, b along y, metres), capped at both ends.

    Returns (vertices, normals, triangles); normals are radial (smooth shading).
    """
    th = np.linspace(0, 2 * np.pi, n, endpoint=False)
    V, N = [], []
    for z, cx, cy, a, b in rings:
        V += [(cx + a * math.cos(t), cy + b * math.sin(t), z) for t in th]
        N += [(b * math.cos(t), a * math.sin(t), 0.0) for t in th]
    F = []
    for r in range(len(rings) - 1):
        for i in range(n):
            p, q = r * n + i, r * n + (i + 1) % n
            F += [(p, q, q + n), (p, q + n, p + n)]
    if cap:
        for r, sgn in ((0, -1.0), (len(rings) - 1, 1.0)):
            z, cx, cy = rings[r][:3]
            c = len(V)
            V.append((cx, cy, z))
            N.append((0, 0, sgn))
            F += [(c, r * n + i, r * n + (i + 1) % n) for i in range(n)]
    N = np.array(N, float)
    N /= np.linalg.norm(N, axis=1, keepdims=True) + 1e-12
    return np.array(V, float), N, np.array(F, np.int32)


def ellipsoid(radii, n=20):
    """Ellipsoid centred at the origin with semi-axes ``radii`` (metres)."""
    rings = []
    phis = np.linspace(-np.pi / 2, np.pi / 2, n // 2 + 1)[1:-1]
    for phi in np.concatenate([[-np.pi / 2 + 0.02], phis, [np.pi / 2 - 0.02]]):      # caps 0.02 % below the poles
        rings.append((radii[2] * math.sin(phi), 0.0, 0.0, radii[0] * math.cos(phi), radii[1] * math.cos(phi)))
    return loft(rings, n)


def limb(length, r0, r1, n=16):
    """Tapered capsule along local +z from 0 to ``length`` (radii r0 at 0, r1 at the end; metres)."""
    a = [k / 4 * math.pi / 2 for k in (1, 2, 3, 4)]                 # hemispherical end caps
    rings = [(-r0 * math.cos(t), 0.0, 0.0, r0 * math.sin(t), r0 * math.sin(t)) for t in a]
    rings += [(length + r1 * math.cos(t), 0.0, 0.0, r1 * math.sin(t), r1 * math.sin(t)) for t in a[::-1]]
    return loft(rings, n)


def _upper_body(m: PersonModel):
    """Trunk, neck, head and hanging arms in the person frame (origin on the floor under the hip centre)."""
    H = m.stature
    a_hip, b_hip, b_ch = m.hip_width / 2 * H, m.pelvis_depth / 2 * H, m.chest_depth / 2 * H
    trunk = [(0.465, 0.75, 0.80), (HIP, 1.0, 1.0), (0.60, 0.88, 0.93), (0.65, 0.80, 0.90),
             (0.72, 0.95, 1.0), (0.79, 1.0, 0.95), (SHOULDER + 0.005, 0.80, 0.75)]
    rings = [(f * H, 0.0, 0.0, a_hip * wa, (b_hip if f <= 0.62 else b_ch) * wb) for f, wa, wb in trunk]
    parts = [(loft(rings), SHIRT, np.eye(4))]
    parts.append((limb(0.07 * H, 0.033 * H, 0.03 * H), SKIN, make_T(t=(0, 0, SHOULDER * H - 0.02 * H))))
    head_r = (0.044 * H, 0.055 * H, (1.0 - CHIN) / 2 * H)
    parts.append((ellipsoid(head_r), SKIN, make_T(t=(0, 0.005 * H, (1.0 + CHIN) / 2 * H))))
    for side in (-1.0, 1.0):                     # side +1: world +x (the person's left)
        xs = side * (m.hip_width / 2 + 0.032) * H
        joints = [(side * 0.115 * H, 0.0, SHOULDER * H - 0.025 * H), (xs, 0.0, ELBOW * H),
                  (xs, -0.005 * H, WRIST * H), (xs, -0.005 * H, 0.39 * H)]
        radii = [(0.027, 0.023), (0.022, 0.018), (0.017, 0.014)]
        for (p, q), (r0, r1) in zip(zip(joints, joints[1:]), radii):
            p, q = np.array(p), np.array(q)
            T = make_T(_orient(q - p), p)
            parts.append((limb(float(np.linalg.norm(q - p)), r0 * H, r1 * H), SKIN if r1 < 0.016 else SHIRT, T))
    return parts


class PersonBody:
    """The rigid parts of one person and their world poses for a :class:`PersonPose`."""

    def __init__(self, model: PersonModel = PersonModel()):
        self.model = m = model
        H = m.stature
        self.upper = _upper_body(m)
        self.thigh = limb(THIGH * H, 0.045 * H, 0.034 * H)
        self.shank = limb(SHANK * H, 0.032 * H, 0.024 * H)
        self.foot = box_mesh((0.055 * H, 0.152 * H, ANKLE * H), (0, -0.045 * H, ANKLE * H / 2))

    def hip_world(self, pose: PersonPose) -> np.ndarray:
        """Ground-truth hip centre (metres, world frame)."""
        return np.array([pose.x, pose.y, HIP * self.model.stature - pose.squat])

    def part_poses(self, pose: PersonPose):
        """[(mesh, colour, T_world_part)] for ``pose``: knees bend forward (-y) by two-link IK."""
        m, H = self.model, self.model.stature
        lift = make_T(t=(pose.x, pose.y, -pose.squat))
        out = [(mesh, col, lift @ T) for mesh, col, T in self.upper]
        L1, L2 = THIGH * H, SHANK * H
        for side in (-1.0, 1.0):
            hip = np.array([pose.x + side * m.hip_joint_spacing / 2 * H, pose.y, HIP * H - pose.squat])
            ankle = np.array([hip[0], pose.y, ANKLE * H])
            L = min(float(hip[2] - ankle[2]), L1 + L2 - 1e-9)
            a = (L1 * L1 - L2 * L2 + L * L) / (2 * L)
            knee = hip + np.array([0.0, -math.sqrt(max(L1 * L1 - a * a, 0.0)), -a])
            out.append((self.thigh, TROUSERS, make_T(_orient(knee - hip), hip)))
            out.append((self.shank, TROUSERS, make_T(_orient(ankle - knee), knee)))
            out.append((self.foot, (0.1, 0.1, 0.1), make_T(t=(ankle[0], ankle[1], 0.0))))
        return out


@dataclass
class PersonScene:
    """A static camera, a floor, a wall and (optionally) a person moving through ``poses``, one per frame.

    Parameters
    ----------
    poses : list of PersonPose (or render.body.BodyPose with a BodyShape ``model``)
        One per frame; ``person=False`` renders the empty room for as many frames.
    camera_height, pitch_deg : float
        Optical centre above the floor (metres) and downward pitch (degrees).
    wall_y : float or None
        Distance of the back wall from the camera along +y (metres); None: no wall.
    clutter : list of (size, (x, y), yaw_deg)
        Static boxes standing on the floor (size (sx, sy, sz) and floor point in metres).
    furniture : list of (size, (x, y, z), yaw_deg)
        Static boxes centred at (x, y, z) (metres): :func:`chair` builds a chair of them.
    others : list of (render.body.BodyShape, list of render.body.BodyPose)
        More people (articulated), one pose per frame each; their ground truth is in
        ``truth["others"]`` (``truth["body"]`` stays the first person's).
    """
    poses: list
    model: PersonModel = PersonModel()    # or a render.body.BodyShape: an articulated body (render/body.py)
    camera_height: float = 1.0
    pitch_deg: float = 0.0
    wall_y: float | None = 3.5
    floor: bool = True
    person: bool = True
    fps: float = 30.0
    seed: int = 0
    depth_noise: bool = True
    intrinsics: dict = field(default_factory=lambda: dict(KINECT_V1))
    clutter: list = field(default_factory=list)
    furniture: list = field(default_factory=list)
    others: list = field(default_factory=list)

    @property
    def frames(self) -> int:
        return len(self.poses)

    def T_world_cam(self) -> np.ndarray:
        p = math.radians(self.pitch_deg)
        pos = np.array([0.0, 0.0, self.camera_height])
        return look_at_camera(pos, pos + np.array([0.0, math.cos(p), -math.sin(p)]), (0.0, 0.0, 1.0))

    def K(self) -> np.ndarray:
        i = self.intrinsics
        return np.array([[i["fx"], 0, i["cx"]], [0, i["fy"], i["cy"]], [0, 0, 1.0]])


def user_frame_T(T_world_cam) -> np.ndarray:
    """T_user_world of the floor-aligned user frame (see the module docstring)."""
    c = T_world_cam[:3, 3]
    fwd = T_world_cam[:3, 2].copy()
    fwd[2] = 0.0
    z = fwd / np.linalg.norm(fwd)
    y = np.array([0.0, 0.0, 1.0])
    R_wu = np.column_stack([np.cross(y, z), y, z])
    return invert(make_T(R_wu, (c[0], c[1], 0.0)))


class PersonRenderer:
    """Render a :class:`PersonScene`: ``frame(k)`` gives a :class:`~render.renderer.RenderedFrame`."""

    def __init__(self, scene: PersonScene, depth_model=KinectV1Noise()):
        self.scene, self.depth_model = scene, depth_model
        i = scene.intrinsics
        self.gl = Rasteriser(i["width"], i["height"], supersample=1)
        rng = np.random.default_rng(scene.seed)
        if scene.floor:
            self._plane((12.0, 14.0), (0.45, 0.42, 0.38), make_T(t=(0.0, 6.0, 0.0)), FLOOR_OBJ, rng)
        if scene.wall_y is not None:
            self._plane((12.0, 4.0), (0.75, 0.74, 0.7), make_T(rot_axis("x", math.pi / 2), (0.0, scene.wall_y, 2.0)),
                        WALL_OBJ, rng)
        for size, (x, y), yaw in scene.clutter:
            v, n, f = box_mesh(size, (0.0, 0.0, size[2] / 2.0))
            d = self.gl.add_mesh(v, n, f, np.tile((0.5, 0.3, 0.2), (len(v), 1)), obj_id=CLUTTER_OBJ)
            d.T_world_obj = make_T(rot_axis("z", math.radians(yaw)), (x, y, 0.0))
        for size, (x, y, z), yaw in scene.furniture:
            v, n, f = box_mesh(size)
            d = self.gl.add_mesh(v, n, f, np.tile((0.45, 0.3, 0.15), (len(v), 1)), obj_id=CLUTTER_OBJ)
            d.T_world_obj = make_T(rot_axis("z", math.radians(yaw)), (x, y, z))
        from .body import ArticulatedBody, BodyShape
        self.body = ArticulatedBody(scene.model) if isinstance(scene.model, BodyShape) else PersonBody(scene.model)
        self.others = []
        for shape, poses in scene.others:
            ob = ArticulatedBody(shape)
            ds = [self.gl.add_mesh(v, n, f, np.tile(col, (len(v), 1)), obj_id=PERSON_OBJ + 1)
                  for (v, n, f), col, _T in ob.part_poses(poses[0])]
            self.others.append((ob, poses, ds))
        self.parts = []
        if scene.person:
            for (v, n, f), col, _T in self.body.part_poses(scene.poses[0] if scene.poses else PersonPose()):
                self.parts.append(self.gl.add_mesh(v, n, f, np.tile(col, (len(v), 1)), obj_id=PERSON_OBJ))

    def _plane(self, size, color, T, obj_id, rng):
        qv, qn, qf, quv = _quad(size)
        d = self.gl.add_mesh(qv, qn, qf, np.tile(color, (4, 1)), obj_id=obj_id,
                             uv=quv * np.asarray(size) / 0.25, texture_img=_plane_texture(rng))
        d.texture.repeat_x = d.texture.repeat_y = True
        d.T_world_obj = T

    def frame(self, k: int) -> RenderedFrame:
        """Render frame ``k`` (depth noise seeded by the scene seed and ``k``)."""
        sc = self.scene
        pose = sc.poses[k]
        if self.parts:
            for d, (_m, _c, T) in zip(self.parts, self.body.part_poses(pose)):
                d.T_world_obj = T
        for ob, poses, ds in self.others:
            for d, (_m, _c, T) in zip(ds, ob.part_poses(poses[k])):
                d.T_world_obj = T
        T_wc = sc.T_world_cam()
        T_cw = invert(T_wc)
        rgb, data = self.gl.render(T_cw, sc.K())
        z, cos = data[..., 0], data[..., 3]
        rng = np.random.default_rng([sc.seed, k])
        depth = (kinect_v1_depth(z, cos, sc.intrinsics["fx"], rng, self.depth_model) if sc.depth_noise
                 else exact_depth(z))
        articulated = not isinstance(self.body, PersonBody)
        hip_w = (np.array(self.body.truth(pose, T_cw, T_cw)["joints_world"][0]) if articulated
                 else self.body.hip_world(pose))
        up_c = T_cw[:3, :3] @ np.array([0.0, 0.0, 1.0])
        truth = {"index": k, "t": k / sc.fps, "T_cam_world": T_cw.tolist(), "person": sc.person,
                 "stature": sc.model.stature, "floor_cam": [*up_c.tolist(), float(sc.camera_height)],
                 "hip_world": hip_w.tolist(), "hip_cam": (T_cw[:3, :3] @ hip_w + T_cw[:3, 3]).tolist(),
                 "hip_user": (user_frame_T(T_wc) @ np.append(hip_w, 1.0))[:3].tolist(),
                 "person_px": int(np.count_nonzero(np.rint(data[..., 1]) == PERSON_OBJ))}
        if articulated and sc.person:
            truth["body"] = self.body.truth(pose, T_cw, user_frame_T(T_wc))
        if self.others:
            truth["others"] = [ob.truth(poses[k], T_cw, user_frame_T(T_wc)) for ob, poses, _d in self.others]
        return RenderedFrame(k, k / sc.fps, rgb, depth, z, truth)

    def close(self):
        self.gl.release()

    __enter__ = lambda self: self                                 # noqa: E731
    __exit__ = lambda self, *exc: self.close()                    # noqa: E731


def chair(x, y, yaw_deg=180.0, seat_h=0.45, width=0.45, depth=0.45, back_h=0.45):
    """Boxes of a chair (``furniture`` entries) standing at floor point (x, y): four legs, a seat and a
    back; yaw 180° puts the back on the +y side (away from a camera at y = 0). Metres."""
    c, s_ = math.cos(math.radians(yaw_deg)), math.sin(math.radians(yaw_deg))
    out = []

    def put(size, lx, ly, z):
        out.append((size, (x + c * lx - s_ * ly, y + s_ * lx + c * ly, z), yaw_deg))
    for lx in (-width / 2 + 0.02, width / 2 - 0.02):
        for ly in (-depth / 2 + 0.02, depth / 2 - 0.02):
            put((0.04, 0.04, seat_h), lx, ly, seat_h / 2)
    put((width, depth, 0.05), 0.0, 0.0, seat_h)
    put((width, 0.04, back_h), 0.0, -depth / 2 + 0.02, seat_h + back_h / 2)
    return out


def ramp(n_before, n_move, n_after, start: PersonPose, **delta) -> list:
    """Poses that hold ``start``, move smoothly (cosine ease) by ``delta`` (x, y, squat; metres), then hold."""
    out = [start] * n_before
    for i in range(1, n_move + 1):
        s = 0.5 - 0.5 * math.cos(math.pi * i / n_move)
        out.append(PersonPose(start.x + s * delta.get("x", 0.0), start.y + s * delta.get("y", 0.0),
                              start.squat + s * delta.get("squat", 0.0)))
    end = out[-1] if n_move else start
    return out + [end] * n_after


def write_person_folder(scene: PersonScene, out_dir) -> dict:
    """Render every frame of ``scene`` into ``out_dir`` (``color_<k>.png``, ``depth_<k>.png``, ``truth.json``).

    ``truth.json`` holds the intrinsics and, per frame, the truth of :meth:`PersonRenderer.frame`;
    existing files are kept as ``.bak``.  Returns the truth document.
    """
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    truth = {"format": "waldo-person-truth", "version": 1, "intrinsics": dict(scene.intrinsics),
             "camera_frame": "OpenCV: x right, y down, z forward; metres", "frames": []}
    with PersonRenderer(scene) as r:
        for k in range(scene.frames):
            f = r.frame(k)
            write_png(out / f"color_{k:06d}.png", f.color)
            write_png(out / f"depth_{k:06d}.png", f.depth)
            truth["frames"].append(dict(f.truth, color=f"color_{k:06d}.png", depth=f"depth_{k:06d}.png"))
    write_json(out / "truth.json", truth)
    return truth
