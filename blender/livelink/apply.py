"""Applying live-link messages to a Blender armature (main thread only).

:class:`BlenderApplier` is the ``apply`` callable of
:class:`blender.livelink.server.LiveLinkServer`: pose frames set pose bones
(rotation written in each bone's rotation mode), value frames go through the
rig map's :class:`blender.posing.Poser`, commands call :mod:`blender.keyframes`.
:func:`start` makes a server and drives its ``tick`` from ``bpy.app.timers``.
"""
from __future__ import annotations

import bpy
from mathutils import Quaternion

from .. import keyframes as kf
from ..recording import Recorder
from ..posing import GOAL_PROP, set_rotation_quaternion
from .server import LiveLinkServer, check_token

_ROT_PROP = {"QUATERNION": "rotation_quaternion", "AXIS_ANGLE": "rotation_axis_angle"}
_SANE = 1e30        # Blender clamps an overflow to ±3.4e38 (float32 max): beyond this it is no pose


def _ok(vals):
    """Every value finite and within ±1e30 (their magnitudes' sum is: NaN and ±inf fail too)."""
    return sum(map(abs, vals)) < _SANE


def _channels(pb):
    """The pose bone's location and rotation (in its mode), as one tuple of floats."""
    return tuple(pb.location) + tuple(getattr(pb, _ROT_PROP.get(pb.rotation_mode, "rotation_euler")))


def _restore(pb, vals):
    pb.location = vals[:3]
    setattr(pb, _ROT_PROP.get(pb.rotation_mode, "rotation_euler"), vals[3:])


class BlenderApplier:
    """Applies validated messages to ``obj`` (an armature object).

    Parameters
    ----------
    obj : bpy.types.Object
    poser : blender.posing.Poser, optional
        Needed for ``values`` frames, ``configuration`` and ``register``.
    """

    def __init__(self, obj, poser=None, scene=None):
        self.obj, self.poser = obj, poser
        self.scene = scene or bpy.context.scene
        self.clipboard = None
        self.recorder = None

    def _bones(self, args):
        if "bones" in args:
            return args["bones"] or None
        return list(self.poser.bones) if self.poser is not None else None

    def _need_poser(self, what):
        if self.poser is None:
            raise ValueError(f"{what} needs a rig map loaded in Blender")
        return self.poser

    def __call__(self, msg):
        t = msg["type"]
        if t == "pose":
            self._pose(msg["bones"])
            self._record()
            return None
        if t == "values":
            poser = self._need_poser("a values frame")
            before = self._snapshot(poser)
            self._finite(poser.apply(msg["values"]), before)
            self._record()
            return None
        return getattr(self, "_cmd_" + msg["name"])(msg["args"])

    def _pose(self, bones):
        """Set each bone's rotation and/or location: all checked first, then written (the hot path).

        Nothing is written when a bone is unknown or a number is non-finite or beyond ±1e30
        (``ValueError``); a finite unit quaternion and finite locations give finite channels in
        every rotation mode, so the pose needs no read-back.
        """
        pbs = self.obj.pose.bones
        todo = []
        for name, b in bones.items():
            pb = pbs.get(name)
            if pb is None:
                raise ValueError(f"armature {self.obj.name!r} has no bone {name!r}")
            rot, loc = b.get("rot"), b.get("loc")
            if not (rot is None or _ok(rot)) or not (loc is None or _ok(loc)):
                raise ValueError(f"the frame gives bone {name!r} a non-finite value; the pose was left as it was")
            todo.append((pb, rot, loc))
        for pb, rot, loc in todo:
            if rot is not None:
                q = Quaternion(rot)
                q.normalize()
                set_rotation_quaternion(pb, q)
            if loc is not None:
                pb.location = loc

    def _snapshot(self, poser):
        """The channels (and IK goal locations) of the bones ``poser`` drives, before a values frame."""
        pbs = self.obj.pose.bones
        out = {}
        for name in {b.bone for b in poser.config.bindings}:
            pb = pbs.get(name)
            if pb is not None:
                gname = pb.get(GOAL_PROP)
                goal = bpy.data.objects.get(gname) if gname else None
                out[name] = (_channels(pb), tuple(goal.location) if goal is not None else ())
        return out

    def _finite(self, names, before):
        """The last guard: no values frame leaves a non-finite (or overflowed) value in the pose.

        Bones (and IK goals) of ``names`` whose channels came out non-finite or
        beyond ±1e30 (an overflow Blender clamped to its float32 maximum) are
        put back to their channels ``before`` the frame (their rest pose if
        unknown) and the message is refused (``ValueError``).
        """
        pbs = self.obj.pose.bones
        bad = []
        for name in names:
            pb = pbs.get(name)
            if pb is None:
                continue
            gname = pb.get(GOAL_PROP)
            goal = bpy.data.objects.get(gname) if gname else None
            gvals = tuple(goal.location) if goal is not None else ()
            if _ok(_channels(pb)) and _ok(gvals):
                continue
            bad.append(name)
            old, gold = before.get(name, (None, None))
            if old is None or not _ok(old):
                pb.location, pb.rotation_quaternion, pb.rotation_euler = (0, 0, 0), (1, 0, 0, 0), (0, 0, 0)
                pb.rotation_axis_angle = (0, 0, 1, 0)
            else:
                _restore(pb, old)
            if goal is not None and not _ok(gvals):
                goal.location = gold if gold and _ok(gold) else pb.bone.tail_local
        if bad:
            raise ValueError(f"the frame gave bone {bad[0]!r} a non-finite value (check the rig map's scales "
                             "and offsets); it was left at its last finite pose")

    def _record(self):
        if self.recorder is not None and self.recorder.on:
            self.recorder.update()

    # ------------------------------------------------------------ commands
    def _cmd_ping(self, args):
        return {"frame": self.scene.frame_current}

    def _cmd_keyframe(self, args):
        return kf.insert_keyframe(self.obj, frame=args.get("frame"), what=args.get("what", "both"),
                                  bones=self._bones(args), scene=self.scene)

    def _cmd_delete_keys(self, args):
        return kf.delete_keys_at(self.obj, frame=args.get("frame"), bones=self._bones(args), scene=self.scene)

    def _cmd_delete_all(self, args):
        return kf.delete_all(self.obj)

    def _cmd_step_frame(self, args):
        return kf.step_frame(args["n"], scene=self.scene)

    def _cmd_first_frame(self, args):
        return kf.first_frame(scene=self.scene)

    def _cmd_last_frame(self, args):
        return kf.last_frame(scene=self.scene)

    def _cmd_copy_pose(self, args):
        self.clipboard = kf.copy_pose(self.obj, frame=args.get("frame"), bones=self._bones(args), scene=self.scene)
        return len(self.clipboard)

    def _cmd_paste_pose(self, args):
        if not self.clipboard:
            raise ValueError("nothing copied yet")
        return len(kf.paste_pose(self.obj, self.clipboard, frame=args.get("frame"),
                                 mirrored=args.get("mirrored", False), scene=self.scene))

    def _cmd_record(self, args):
        if args["on"]:
            self.recorder = Recorder(self.obj, bones=self._bones({}), what=args.get("what", "both"),
                                        scene=self.scene)
            self.recorder.start()
        elif self.recorder is not None:
            self.recorder.stop()
        return bool(args["on"])

    def _cmd_play(self, args):
        """Start (``on`` true, the default) or stop playback in Blender's (first) window."""
        wm = bpy.context.window_manager
        win = wm.windows[0] if wm is not None and len(wm.windows) else None
        if win is None:
            raise ValueError("play needs a Blender window, and this Blender has none")
        want = bool(args.get("on", True))
        with bpy.context.temp_override(window=win, screen=win.screen):
            if bool(bpy.context.screen.is_animation_playing) != want:
                bpy.ops.screen.animation_play()
        return want

    def _cmd_configuration(self, args):
        self._need_poser("switching configuration").set_configuration(args["name"])
        return args["name"]

    def _cmd_register(self, args):
        self._need_poser("registration").register(args["values"])
        return sorted(args["values"])


def start(obj, token, poser=None, host="127.0.0.1", port=11000, **kw):
    """Start a live link for ``obj`` and tick it from ``bpy.app.timers``; returns the server.

    Raises ``ValueError`` for a token shorter than 16 characters
    (:data:`blender.livelink.server.MIN_TOKEN_CHARS`), ``OSError`` when the port is taken.
    """
    server = LiveLinkServer(check_token(token), BlenderApplier(obj, poser), host=host, port=port, **kw)
    server.start()
    server.timer = server.tick          # keep one bound method: timers compare by identity
    bpy.app.timers.register(server.timer, first_interval=0.0, persistent=True)
    return server


def stop(server):
    """Stop a server made by :func:`start` (and its timer)."""
    timer = getattr(server, "timer", None)
    if timer is not None and bpy.app.timers.is_registered(timer):
        bpy.app.timers.unregister(timer)
    server.stop()
