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
