"""Continuous recording and constant-cost keying of many frames.

:class:`FastKeyer` keys the same channels frame after frame (recording, baking
takes); :class:`Recorder` turns a stream of pose updates into one key per
scene frame.
"""
from __future__ import annotations

import math
import time

import bpy

from .keyframes import WHAT, channelbag, pose_bones, rotation_path
from .posing import GOAL_PROP


class FastKeyer:
    """Keys the same channels frame after frame at constant cost (recording, baking).

    ``keyframe_insert`` recalculates every handle of an F-curve on each insert,
    so its cost grows with the number of keys (25 ms for 38 bones after 500
    frames, bench/blender.py).  :meth:`key` inserts into cached F-curves with
    the ``FAST`` option instead: the keys exist at once (so Blender's
    re-evaluation at the new frame shows the recorded pose) and the handles
    are recalculated once, in :meth:`finish`.

    Parameters
    ----------
    bones : list of str, optional
        Bones whose whole rotation and/or location (``what``) are keyed (None: every bone).
    channels : list of (owner, data path, indices), optional
        Key exactly these array indices of these properties instead (baking keys only
        what the rig map drives: :func:`blender.bake.driven_channels`).
    """

    def __init__(self, obj, bones=None, what="both", channels=None):
        if what not in WHAT:
            raise ValueError(f"what must be one of {WHAT}, got {what!r}")
        self.obj = obj
        self._plan = []                  # [owner, path, curves or None, indices or None (every one)]
        if channels is not None:         # exactly these: [(owner, data path, indices), ...]
            self._plan = [[owner, path, None, tuple(idx)] for owner, path, idx in channels if idx]
            bones = ()
        for pb in pose_bones(obj, bones):
            if what in ("rotation", "both"):
                self._plan.append([pb, rotation_path(pb), None, None])
            if what in ("location", "both"):
                self._plan.append([pb, "location", None, None])
                goal = bpy.data.objects.get(pb.get(GOAL_PROP) or "")
                if goal is not None:
                    self._plan.append([goal, "location", None, None])
        self._touched = {}

    def key(self, frame):
        """Key every planned channel at ``frame`` with its current value."""
        for item in self._plan:
            owner, path, curves, idx = item
            value = getattr(owner, path)
            if idx is not None:
                value = [value[i] for i in idx]
            try:
                for fc, v in zip(curves or self._curves(item, frame), value):
                    fc.keyframe_points.insert(frame, v, options={"FAST"})
            except ReferenceError:               # curves deleted meanwhile: make them again
                for fc, v in zip(self._curves(item, frame), value):
                    fc.keyframe_points.insert(frame, v, options={"FAST"})

    def _curves(self, item, frame):
        owner, path, _, idx = item
        indices = range(len(getattr(owner, path))) if idx is None else idx
        bone = isinstance(owner, bpy.types.PoseBone)
        for i in indices:
            if bone:
                owner.keyframe_insert(path, index=i, frame=frame, group=owner.name)
            else:
                owner.keyframe_insert(path, index=i, frame=frame)
        target, full = (self.obj, owner.path_from_id(path)) if bone else (owner, path)
        bag = channelbag(target)
        item[2] = [bag.fcurves.find(full, index=i) for i in indices]
        for fc in item[2]:
            self._touched[id(fc)] = fc
        return item[2]

    def finish(self):
        """Recalculate the handles of every curve keyed (call once keying is done)."""
        for fc in self._touched.values():
            try:
                fc.update()
            except ReferenceError:
                pass
        self._touched = {}


class Recorder:
    """Continuous recording: one key per scene frame while on.

    Call :meth:`update` after each pose update: it maps the time since
    :meth:`start` to a scene frame (``start frame + floor(elapsed · fps)``) and,
    the first time that frame is reached, makes it current and keys the pose.

    Parameters
    ----------
    clock : callable
        Seconds (monotonic); replaceable for tests.
    """

    def __init__(self, obj, bones=None, what="both", scene=None, clock=time.monotonic):
        self.obj, self.bones, self.what = obj, bones, what
        self.scene = scene or bpy.context.scene
        self.clock = clock
        self.on = False
        self.keyed = 0
        self._t0 = self._f0 = self._last = None

    @property
    def fps(self):
        r = self.scene.render
        return r.fps / (r.fps_base or 1.0)

    def start(self):
        self.on, self.keyed = True, 0
        self._t0, self._f0, self._last = self.clock(), self.scene.frame_current, None
        self._keyer = FastKeyer(self.obj, self.bones, self.what)

    def stop(self):
        if self.on:
            self._keyer.finish()
        self.on = False

    def update(self):
        """Key the current pose if a new scene frame has been reached; returns that frame or None."""
        if not self.on:
            return None
        f = self._f0 + int(math.floor((self.clock() - self._t0) * self.fps + 1e-9))
        if f == self._last:
            return None
        self._last = f
        self.scene.frame_current = f        # no re-evaluation: the live pose stays as set
        self._keyer.key(f)
        self.keyed += 1
        return f
