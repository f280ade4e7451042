"""Blender's side of "the prop follows Blender": the keyed pose and the joint limits go to the app.

:func:`attach` hooks a :class:`Follower` to a running live-link server.  It sends
(``server.push``, docs/protocol.md "Blender → app: follow v1"):

* ``follow`` with the active configuration's bones (local rotation as a unit quaternion,
  location) when the frame changes (not during playback), when playback stops, when a
  pose is pasted and when the configuration is switched, over the live link or here;
  the app turns it back into motor targets through the rig map and moves the motors at
  ``speed_deg_s``, then releases them (or holds them, ``hold``);
* ``limits`` with each bone's Limit Rotation bounds per rotation-order slot (local-space
  constraints; degrees), whenever they, the configuration or the clients change, so
  the app brakes a motor where its bone meets a limit (``hold_at_limits``).

Bones bound to elements that cannot move (sensors, the hip, the body) are listed by
:meth:`Follower.by_hand`: the animator sets them.
"""
from __future__ import annotations

import collections
import math

import bpy

from waldo.mapping.movable import is_motor

from ..posing import get_rotation, targetless_ik
from .pushes import follow_message, limits_message

DEFAULT_SPEED_DEG_S = 300.0


class Follower:
    """Sends the pose and the limits of the active configuration to the app.

    Parameters
    ----------
    server : blender.livelink.server.LiveLinkServer
    applier : blender.livelink.apply.BlenderApplier
        Its ``poser`` (the loaded rig map) says which configuration is active.
    scene : bpy.types.Scene, optional

    Attributes
    ----------
    on : bool
        "Prop follows timeline" (the panel's switch).
    speed_deg_s : float
        The motors' speed, degrees of shaft per second.
    hold : bool
        Keep the motors braked at the pose (else they are released there).
    hold_at_limits : bool
        Brake a motor where its bone meets a Limit Rotation.
    sent : collections.Counter
        Follow messages sent, by reason (``limits`` for limits messages).
    """

    def __init__(self, server, applier, scene=None):
        self.server, self.applier = server, applier
        self.scene = scene or bpy.context.scene
        self.on, self.speed_deg_s, self.hold, self.hold_at_limits = True, DEFAULT_SPEED_DEG_S, False, True
        self.playing = False
        self.sent = collections.Counter()
        self._limits_key = None

    @property
    def poser(self):
        return getattr(self.applier, "poser", None)

    # ------------------------------------------------------------ what is sent
    def bones(self):
        """The active configuration's bones: ``{bone: {"rot": [w, x, y, z], "loc": [x, y, z]}}`` (no ``loc``
        for a targetless-IK effector, whose location bindings move its goal, not the bone)."""
        pbs = self.poser.obj.pose.bones
        out = {}
        for name in self.poser.config.bones:
            pb = pbs.get(name)
            if pb is None:
                continue
            q = get_rotation(pb).to_quaternion()
            out[name] = {"rot": [q.w, q.x, q.y, q.z]}
            if targetless_ik(pb) is None:       # an IK effector's location bindings drive its goal: not sent
                out[name]["loc"] = list(pb.location)
        return out

    def limits(self):
        """Bone -> one ``[lo, hi]`` (degrees; None where free) per slot of its rotation order.

        From the bone's enabled local-space Limit Rotation constraints (several intersect).
        Exact where the bone's rotation order is its Euler mode (the rig map's default) or
        has one slot; otherwise each axis' limit is applied to the slot of that axis.
        """
        conf, pbs = self.poser.config, self.poser.obj.pose.bones
        out = {}
        for bone, order in conf.rotation_orders.items():
            pb = pbs.get(bone)
            if pb is None or bone not in conf.bones:
                continue
            cons = [c for c in pb.constraints if c.type == "LIMIT_ROTATION" and not c.mute and c.influence > 0
                    and c.owner_space == "LOCAL"]
            slots = []
            for a in order:
                lo = hi = None
                for c in cons:
                    if getattr(c, f"use_limit_{a}"):
                        l, h = math.degrees(getattr(c, f"min_{a}")), math.degrees(getattr(c, f"max_{a}"))
                        lo, hi = (l if lo is None else max(lo, l)), (h if hi is None else min(hi, h))
                slots.append([lo, hi])
            if any(s != [None, None] for s in slots):
                out[bone] = slots
        return out

    def by_hand(self):
        """``(bone, element)`` of the active configuration bound to what the prop cannot move."""
        return by_hand(self.poser)

    def send(self, reason):
        """Send the pose (``reason``: frame, stop, paste, configuration, request); returns clients reached."""
        if not self.on or self.poser is None or self.server.clients == 0:
            return 0
        self.send_limits()
        msg = follow_message(reason, self.scene.frame_current, self.poser.config.name, self.bones(),
                             self.speed_deg_s, self.hold)
        self.sent[reason] += 1
        return self.server.push(msg)

    def send_limits(self, force=False):
        """Send the limits when they (or the configuration, or the clients) changed; returns clients reached."""
        if self.poser is None or self.server.clients == 0:
            return 0
        bones = self.limits() if self.hold_at_limits else {}
        key = (self.poser.config.name, repr(bones), self.server.stats["connections"])
        if key == self._limits_key and not force:
            return 0
        self._limits_key = key
        self.sent["limits"] += 1
        return self.server.push(limits_message(self.poser.config.name, bones))

    # ------------------------------------------------------------ hooks
    def after(self, msg):
        """Called after the server applied ``msg`` (main thread)."""
        if msg["type"] != "command":
            self.send_limits()
        elif msg["name"] == "paste_pose":
            self.send("paste")
        elif msg["name"] == "configuration":
            self.send("configuration")
        else:
            self.send_limits(force=msg["name"] == "register")

    def on_frame_change(self, scene, depsgraph=None):
        if scene == self.scene and not self.playing:
            self.send("frame")

    def on_playback_start(self, scene, depsgraph=None):
        self.playing = True

    def on_playback_stop(self, scene, depsgraph=None):
        self.playing = False
        if scene == self.scene:
            self.send("stop")

    def install(self):
        h = bpy.app.handlers
        h.frame_change_post.append(self.on_frame_change)
        h.animation_playback_pre.append(self.on_playback_start)
        h.animation_playback_post.append(self.on_playback_stop)

    def uninstall(self):
        h = bpy.app.handlers
        for lst, fn in ((h.frame_change_post, self.on_frame_change), (h.animation_playback_pre,
                        self.on_playback_start), (h.animation_playback_post, self.on_playback_stop)):
            while fn in lst:
                lst.remove(fn)


def by_hand(poser):
    """``(bone, element)`` of ``poser``'s active configuration bound to what the prop cannot move
    (sensors, the hip, the body); ``[]`` without a rig map."""
    if poser is None:
        return []
    return [(b.bone, b.element) for b in poser.config.bindings if not is_motor(b.element)]


class _Hooked:
    """The server's applier with the follower told of every message it applied."""

    def __init__(self, inner, follower):
        object.__setattr__(self, "_inner", inner)
        object.__setattr__(self, "_follower", follower)

    def __call__(self, msg):
        out = self._inner(msg)
        self._follower.after(msg)
        return out

    def __getattr__(self, name):
        return getattr(self._inner, name)

    def __setattr__(self, name, value):
        setattr(self._inner, name, value)


def attach(server, scene=None):
    """Hook a :class:`Follower` to ``server`` (made by :func:`.apply.start`); returns it."""
    f = Follower(server, server.apply, scene)
    server.apply = _Hooked(server.apply, f)
    f.install()
    return f


def detach(server):
    """Undo :func:`attach` (no more follow messages)."""
    hooked = server.apply
    if isinstance(hooked, _Hooked):
        hooked._follower.uninstall()
        server.apply = hooked._inner
