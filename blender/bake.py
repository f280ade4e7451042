"""Baking a recorded take into keyframes (headless or in the UI).

Sample times map to scene frames as ``start_frame + round(t · fps)``; every
frame that receives samples is keyed once, with the pose of its last sample;
the scene's frame range becomes the keyed frames' (issue 12: a 1–97 bake no
longer plays on to frame 250).  Only the channels the rig map drives are keyed
(:func:`driven_channels`): the bound axes of the bound bones, never a locked
channel, never a bone of the configuration that no binding moves.
"""
from __future__ import annotations

import bpy

from .keyframes import rotation_path
from .recording import FastKeyer
from .posing import GOAL_PROP, Poser, euler_channels, targetless_ik

_AXIS = {"x": 0, "y": 1, "z": 2}


def _rotation_indices(pb, order, slots):
    """Indices of ``pb``'s rotation property that a rotation bound in ``order`` (its ``slots``) changes.

    An Euler bone whose mode matches the order takes each slot's angle in one
    channel (:func:`blender.posing.euler_channels`): those channels.  Otherwise
    a rotation about one axis ``a`` changes a quaternion's ``w`` and ``a``
    components only; anything else may change every component.
    """
    direct = euler_channels(pb.rotation_mode, order)
    if direct is not None:
        return {direct[k] for k in slots}
    if pb.rotation_mode == "QUATERNION" and len({order[k] for k in slots}) == 1:
        return {0, 1 + _AXIS[order[next(iter(slots))]]}
    return set(range(len(getattr(pb, rotation_path(pb)))))


def _rotation_locked(pb, i):
    """Whether index ``i`` of ``pb``'s rotation property is a locked channel.

    Euler channels lock with their axis; the four components of a quaternion
    or axis-angle lock one by one only with ``lock_rotations_4d`` (without
    it, Blender's locks restrict rotation axes, not components).
    """
    if pb.rotation_mode not in ("QUATERNION", "AXIS_ANGLE"):
        return bool(pb.lock_rotation[i])
    if not pb.lock_rotations_4d:
        return False
    return bool(pb.lock_rotation_w) if i == 0 else bool(pb.lock_rotation[i - 1])


def driven_channels(poser, what="both"):
    """The channels ``poser``'s active configuration drives, as FastKeyer ``channels``.

    Returns
    -------
    list of (owner, data path, indices)
        Per bound bone: the rotation indices its rot bindings change, the
        ``location`` axes of its loc bindings (or, for a targetless-IK effector,
        its goal Empty's location, once :class:`~blender.posing.Poser` made it),
        locked channels left out; ``what`` keeps rotation and/or location.
    """
    pbs = poser.obj.pose.bones
    rot, loc = {}, {}
    for b in poser.config.bindings:
        (rot if b.channel == "rot" else loc).setdefault(b.bone, []).append(b)
    out = []
    if what in ("rotation", "both"):
        for name, binds in rot.items():
            pb = pbs[name]
            idx = _rotation_indices(pb, poser.config.rotation_orders[name], {b.slot for b in binds})
            out.append((pb, rotation_path(pb), sorted(i for i in idx if not _rotation_locked(pb, i))))
    if what in ("location", "both"):
        for name, binds in loc.items():
            pb = pbs[name]
            if targetless_ik(pb) is not None:
                goal = bpy.data.objects.get(pb.get(GOAL_PROP) or "")
                if goal is not None:
                    out.append((goal, "location", [i for i in range(3) if not goal.lock_location[i]]))
                continue
            out.append((pb, "location", sorted({_AXIS[b.axis] for b in binds} - {i for i in range(3)
                                                                                 if pb.lock_location[i]})))
    return [c for c in out if c[2]]


def bake_samples(obj, rigmap, samples, configuration=None, fps=None, start_frame=1, register_first=False,
                 what="both", scene=None, key_at=None):
    """Apply ``samples`` (``[(t seconds, {element: value}), ...]``) and key them.

    Parameters
    ----------
    configuration : str, optional
        Rig-map configuration whose bones are driven and keyed (default: the first).
    fps : float, optional
        Frames per second (default: the scene's).
    register_first : bool
        Use the first sample's readings as registration offsets (rest pose).
    key_at : iterable of int, optional
        Indices into ``samples``: key only the poses of these samples (pose to
        pose, e.g. where a touch sensor was pressed), each at its own frame.

    Returns
    -------
    list of int
        The frames keyed, in order.
    """
    scene = scene or bpy.context.scene
    fps = fps or scene.render.fps / (scene.render.fps_base or 1.0)
    poser = Poser(obj, rigmap, configuration)
    if register_first and samples:
        poser.register(samples[0][1])
    keyed = []
    keyer = None
    frame0 = scene.frame_current
    frames = [start_frame + int(round(t * fps)) for t, _ in samples]
    wanted = None if key_at is None else set(key_at)
    for i, ((_t, values), f) in enumerate(zip(samples, frames)):
        poser.apply(values)
        if keyer is None:            # after the first pose: IK goals exist by now
            channels = driven_channels(poser, what)
            keyer = FastKeyer(obj, what=what, channels=channels)
            goals = any(not isinstance(owner, bpy.types.PoseBone) for owner, _p, _i in channels)
        if wanted is not None:
            if i not in wanted or (keyed and keyed[-1] == f):
                continue
        elif i + 1 < len(frames) and frames[i + 1] == f:
            continue
        keyer.key(f)
        keyed.append(f)
        if goals:                # the poser's depsgraph update for IK goals re-applies pending keys at the
            scene.frame_current = f         # scene's frame over the next pose: apply them now, where they
            bpy.context.view_layer.update()  # are this pose
    if keyer is not None:
        keyer.finish()
    scene.frame_current = frame0
    if keyed:                    # the scene plays the take: its frame range is the take's
        scene.frame_start = keyed[0]
        scene.frame_end = keyed[-1]
    return keyed
