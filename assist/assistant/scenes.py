"""Rendered scenes of a plan's prop being built, aligned and posed: test and demo equipment.

The prop is the assembly plan's own (``plan["prop"]``, the boxes model that the tag layout and
:func:`assist.assembly.verify.check_pose` know), rendered by the project's scene renderer with
Kinect-like noise and tracked by the real tag tracker.  Bricks of steps not built yet are moved
behind the camera (so the scene's per-type brick ids stay the plan's).  Tags stay on the faces the
reference view chose, whatever the joint angles, so one tag layout serves every scene.
"""
from __future__ import annotations

import copy
import json

import numpy as np

from waldo.assist.registration.synthetic import SyntheticProp, TagPlan, prop_scene, viewing_pose
from waldo.capture.rgbd.frames import Intrinsics, RGBDFrame
from waldo.capture.tags import layout_from_dict
from waldo.render.layout import layout_dict
from waldo.render.renderer import SceneRenderer
from waldo.render.scene import scene_from_dict

from .glthread import on_gl

TAGS = TagPlan(large_faces=2, medium_faces=1, studs=5, back_first=())
AWAY = [0.0, 0.0, -5.0]            # where a brick not built yet is put (behind the camera)


def _split(i):
    s = i.rstrip("0123456789")
    return s, int(i[len(s):])


def plan_prop(plan: dict) -> SyntheticProp:
    """The plan's prop as a :class:`SyntheticProp` (bricks sorted per type: scene ids = plan ids)."""
    doc = json.loads(json.dumps(plan["prop"]))
    doc["bricks"] = sorted(doc["bricks"], key=lambda b: _split(b["id"]))
    steps = [s for s in plan["steps"] if s["brick"]]
    return SyntheticProp(doc, {s["brick"]: (s["type"], s["shape"].get("size")) for s in steps},
                         {s["brick"]: np.array(s["T_prop_brick"]) for s in steps}, 1.0)


class BuildScenes:
    """Scenes of one plan's prop seen from one camera pose (``distance`` m, ``tilt`` °, ``seed``)."""

    def __init__(self, plan, distance=0.6, tilt=35.0, seed=7, noise=True):
        self.plan, self.seed, self.noise = plan, seed, noise
        self.prop = plan_prop(plan)
        self.T_cam_prop = viewing_pose(self.prop, distance, tilt, np.random.default_rng(seed))
        self.reference, _ = prop_scene(self.prop, self.T_cam_prop, {}, seed=seed, noise=noise, plan=TAGS)
        self.ids = [b["id"] for b in self.prop.model_doc["bricks"]]

    def layout(self) -> dict:
        """{brick id: BrickLayout} for the tracker (every brick of the finished prop)."""
        return layout_from_dict(layout_dict(scene_from_dict(self.reference)))

    def doc(self, built=None, angles=None) -> dict:
        """The ``waldo-scene`` with only the bricks in ``built`` (default all) and joints at ``angles`` (°)."""
        d, _ = prop_scene(self.prop, self.T_cam_prop, dict(angles or {}), seed=self.seed, noise=self.noise,
                          plan=TAGS)
        for bid, b, ref in zip(self.ids, d["bricks"], self.reference["bricks"]):
            b["tags"] = copy.deepcopy(ref["tags"])
            b["mounts"] = copy.deepcopy(ref.get("mounts", []))
            if built is not None and bid not in built:
                b["position"] = list(AWAY)
        return d

    def built_upto(self, k: int) -> set:
        """Brick ids of steps 1..k."""
        return {s["brick"] for s in self.plan["steps"][:k] if s["brick"]}


def _render(sc):
    with SceneRenderer(sc) as r:
        return r.frame(0)


class SceneCamera:
    """A camera looking at a rendered scene: every :meth:`read` returns its current picture, freshly stamped.

    :meth:`show` changes the scene (rendered once, then reused: the frames cost nothing to make, so a
    benchmark measures the assistant, not the renderer); :meth:`unplug` / :meth:`replug` simulate a camera
    pulled out and put back.
    """

    def __init__(self, doc=None, fps=30.0):
        self.fps = fps
        self.index = 0
        self.plugged = True
        self._ended = False
        self.truth = None
        self._frame = None
        if doc is not None:
            self.show(doc)

    def show(self, doc):
        sc = scene_from_dict(doc)
        f = on_gl(_render, sc)
        i = sc.intrinsics
        self.intrinsics = Intrinsics(i["fx"], i["fy"], i["cx"], i["cy"], int(i["width"]), int(i["height"]))
        self._frame = (f.color, f.depth)
        self.truth = f.truth
        self.K = sc.K()

    def unplug(self):
        self.plugged = False

    def replug(self):
        self.plugged = True

    def end(self):
        """The recording ends: the next :meth:`read` raises StopIteration (then it plays again)."""
        self._ended = True

    def read(self):
        import time
        from waldo.capture.rgbd.errors import RGBDError
        if not self.plugged:
            raise RGBDError("the camera is unplugged")
        if self._ended:
            self._ended = False
            raise StopIteration
        time.sleep(max(0.0, 1.0 / self.fps - 0.001)) if self.fps else None
        self.index += 1
        c, d = self._frame
        return RGBDFrame(c, d, time.perf_counter(), self.index, self.intrinsics)

    def close(self):
        pass


class LegoScenes:
    """Scenes of the LEGO prop (:mod:`assist.assembly.lego`) being built, for the LEGO ghost: the same
    interface as :class:`BuildScenes` (``layout``, ``doc``, ``built_upto``), at rest only.

    Each built link is stood in for by a thin box carrying its tag exactly where the LEGO layout puts it
    (``layout.json``: the link's tag panel), so the real tracker follows the links under the LEGO brick
    ids (``base``, then the element that turns each link) and the renderer's truth gives their poses:
    :meth:`T_cam_link` of a brick's truth.  The camera stands at ``eye`` looking at ``target`` (prop
    frame, m; by default front left and above, where the base's and the first motor's panels face).
    """

    PANEL_M = (0.06, 0.06, 0.004)            # the stand-in box (x, y, thickness), m: the tag on its top

    def __init__(self, prop, plan, lib=None, eye=(-0.4, -0.3, 0.3), target=(0.05, -0.05, 0.06), seed=7, noise=True):
        from waldo.assist.assembly.lego.tags import brick_frames, brick_id, layout_document
        from waldo.render import bricks as B
        from waldo.render.geometry import look_at_camera
        self.prop, self.plan, self.seed, self.noise = prop, plan, seed, noise
        self.layout_doc = layout_document(prop, prop.tags, lib)
        self.frames = {brick_id(prop, lk): T for lk, T in brick_frames(prop).items()}
        self.T_cam_prop = np.linalg.inv(look_at_camera(eye, target))
        face = B.brick_type("box", size=self.PANEL_M).faces["top"]
        self.T_box_tag = B.tag_transform(face)
        self.tags = {b["id"]: b["tags"][0] for b in self.layout_doc["bricks"] if b["tags"]}
        self.child = {blk.element: brick_id(prop, blk.child) for blk in prop.blocks if blk.element and blk.child}

    def layout(self) -> dict:
        return layout_from_dict(self.layout_doc)

    def built_upto(self, k: int) -> set:
        """Brick ids of the links built in steps 1..k of the plan (the base, then each element's link)."""
        return {"base"} | {self.child[s["element"]] for s in self.plan["steps"][:k] if s.get("element") in self.child}

    def T_cam_link(self, bid, T_cam_box) -> np.ndarray:
        """A link's pose (its brick frame, m) from the pose of the box that stands in for it."""
        T_brick_tag = np.asarray(self.tags[bid]["T_brick_tag"], float)
        return np.asarray(T_cam_box, float) @ self.T_box_tag @ np.linalg.inv(T_brick_tag)

    def doc(self, built=None, angles=None) -> dict:
        """The ``waldo-scene`` (camera frame = world) with a box per built link (default: all)."""
        from scipy.spatial.transform import Rotation
        bricks = []
        for bid, tag in self.tags.items():
            if built is not None and bid not in built:
                continue
            T = self.T_cam_prop @ self.frames[bid] @ np.asarray(tag["T_brick_tag"], float) @ np.linalg.inv(self.T_box_tag)
            q = Rotation.from_matrix(T[:3, :3]).as_quat()
            bricks.append({"type": "box", "size": list(self.PANEL_M), "position": T[:3, 3].tolist(),
                           "quaternion_wxyz": [q[3], q[0], q[1], q[2]],
                           "tags": [{"id": int(tag["id"]), "face": "top", "size": float(tag["size"])}]})
        return {"format": "waldo-scene", "version": 1, "name": "lego", "seed": self.seed, "frames": 1,
                "camera": {"intrinsics": "kinect", "position": [0, 0, 0], "rotation_deg": [0, 0, 0]},
                "noise": {"depth": self.noise, "color": self.noise},
                "planes": [{"position": [0, 0, 1.2], "rotation_deg": [0, 0, 0], "size": [4.0, 3.0]}],
                "bricks": bricks}
