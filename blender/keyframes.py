"""Animation commands: keyframes, copy/paste of poses, timeline moves, recording.

Blender 5.0 stores keys in slotted actions: there is no ``Action.fcurves``; the
F-curves of an object live in the channelbag of its action slot
(:func:`bpy_extras.anim_utils.action_get_channelbag_for_slot`).

Rotation keys go on the property of each pose bone's rotation mode
(``rotation_quaternion``, ``rotation_euler`` or ``rotation_axis_angle``).  IK
goals created by :mod:`blender.posing` are keyed with their effector's location.
Continuous recording and fast bulk keying live in :mod:`blender.recording`.
"""
from __future__ import annotations

import bpy
from bpy_extras import anim_utils
from mathutils import Matrix, Quaternion, Vector

from waldo.mapping.symmetry import mirror_name

from .posing import GOAL_PROP, get_rotation, set_rotation

WHAT = ("rotation", "location", "both")
_MIRROR = Matrix.Diagonal((-1.0, 1.0, 1.0))


def rotation_path(pb):
    """The data path of ``pb``'s rotation channel for its rotation mode."""
    return {"QUATERNION": "rotation_quaternion", "AXIS_ANGLE": "rotation_axis_angle"}.get(
        pb.rotation_mode, "rotation_euler")


def pose_bones(obj, bones):
    """Pose bones named in ``bones`` (unknown names skipped); None = every bone."""
    pbs = obj.pose.bones
    return list(pbs) if bones is None else [pbs[n] for n in bones if n in pbs]


def _frame(scene, frame):
    return scene.frame_current if frame is None else frame


def insert_keyframe(obj, frame=None, what="both", bones=None, scene=None):
    """Key the current pose of ``bones`` (names; None = every bone) at ``frame``.

    Parameters
    ----------
    what : {"rotation", "location", "both"}
    frame : int or float, optional
        Scene frame (default: the current frame).

    Returns
    -------
    int
        Number of channels (properties) keyed.
    """
    if what not in WHAT:
        raise ValueError(f"what must be one of {WHAT}, got {what!r}")
    scene = scene or bpy.context.scene
    f = _frame(scene, frame)
    pbs = pose_bones(obj, bones)
    _check_finite(pbs, what)
    n = 0
    for pb in pbs:
        if what in ("rotation", "both"):
            n += bool(pb.keyframe_insert(rotation_path(pb), frame=f, group=pb.name))
        if what in ("location", "both"):
            n += bool(pb.keyframe_insert("location", frame=f, group=pb.name))
            goal = bpy.data.objects.get(pb.get(GOAL_PROP) or "")
            if goal is not None:
                n += bool(goal.keyframe_insert("location", frame=f))
    return n


def _check_finite(pbs, what):
    """The keyer's last check: refuse (``ValueError``, nothing keyed) to key a non-finite value."""
    for pb in pbs:
        vals = []
        if what in ("rotation", "both"):
            vals.extend(getattr(pb, rotation_path(pb)))
        if what in ("location", "both"):
            vals.extend(pb.location)
            goal = bpy.data.objects.get(pb.get(GOAL_PROP) or "")
            if goal is not None:
                vals.extend(goal.location)
        if not all(-1e30 < v < 1e30 for v in vals):         # NaN, ±inf and float32 overflow (±3.4e38)
            raise ValueError(f"bone {pb.name!r} has a non-finite {what} value; no key was inserted")


def fcurves(obj):
    """The object's F-curves (empty list without animation)."""
    ad = obj.animation_data
    if ad is None or ad.action is None or ad.action_slot is None:
        return []
    bag = anim_utils.action_get_channelbag_for_slot(ad.action, ad.action_slot)
    return list(bag.fcurves) if bag is not None else []


def channelbag(obj):
    """The channelbag holding the object's F-curves for its action slot, or None."""
    ad = obj.animation_data
    if ad is None or ad.action is None or ad.action_slot is None:
        return None
    return anim_utils.action_get_channelbag_for_slot(ad.action, ad.action_slot)


def _bone_of(path):
    if path.startswith('pose.bones["'):
        end = path.find('"]', 12)
        return path[12:end].replace('\\"', '"').replace("\\\\", "\\")
    return None


def delete_keys_at(obj, frame=None, bones=None, scene=None):
    """Delete the keys of ``bones`` (None = all) at ``frame``; returns the number removed."""
    scene = scene or bpy.context.scene
    f = _frame(scene, frame)
    names = None if bones is None else set(bones)
    removed = 0
    targets = [obj]
    for pb in pose_bones(obj, bones):
        goal = bpy.data.objects.get(pb.get(GOAL_PROP) or "")
        if goal is not None:
            targets.append(goal)
    for target in targets:
        bag = channelbag(target)
        if bag is None:
            continue
        for fc in list(bag.fcurves):
            if target is obj and names is not None and _bone_of(fc.data_path) not in names:
                continue
            hits = [i for i, kp in enumerate(fc.keyframe_points) if abs(kp.co.x - f) < 1e-4]
            for i in reversed(hits):
                fc.keyframe_points.remove(fc.keyframe_points[i], fast=True)
            removed += len(hits)
            if hits:
                if len(fc.keyframe_points) == 0:
                    bag.fcurves.remove(fc)
                else:
                    fc.update()
    return removed


def delete_all(obj):
    """Remove all of the object's animation (and its IK goals'); returns the F-curves removed."""
    n = 0
    goals = (bpy.data.objects.get(pb.get(GOAL_PROP) or "") for pb in obj.pose.bones)
    targets = [obj] + [g for g in goals if g is not None]
    for target in targets:
        bag = channelbag(target)
        if bag is not None:
            n += len(bag.fcurves)
            for fc in list(bag.fcurves):
                bag.fcurves.remove(fc)
    return n


# ----------------------------------------------------------------- copy / paste

def copy_pose(obj, frame=None, bones=None, scene=None):
    """The pose of ``bones`` (None = all) at ``frame`` (default: as it is now).

    Returns ``{bone: {"location": [x, y, z], "rotation_quaternion": [w, x, y, z]}}``
    (metres; bone local space, relative to rest).
    """
    scene = scene or bpy.context.scene
    if frame is not None:
        scene.frame_set(int(frame), subframe=float(frame) % 1.0)
    return {pb.name: {"location": list(pb.location), "rotation_quaternion": list(get_rotation(pb).to_quaternion())}
            for pb in pose_bones(obj, bones)}


def paste_pose(obj, pose, frame=None, mirrored=False, key=True, what="both", scene=None):
    """Set a pose from :func:`copy_pose` and key it at ``frame`` (default: current).

    With ``mirrored`` each bone's values go to its mirror (``Arm.L`` → ``Arm.R``,
    :func:`mapping.symmetry.mirror_name`), reflected through the armature's YZ
    plane as Blender's *Paste X-Flipped Pose* does: location x is negated and a
    rotation ``R`` becomes ``S·R·S`` with ``S = diag(-1, 1, 1)`` (bone space;
    assumes the two sides' rest poses mirror each other).  Returns the bones set.
    """
    scene = scene or bpy.context.scene
    if frame is not None:
        scene.frame_set(int(frame), subframe=float(frame) % 1.0)
    done = []
    for name, v in pose.items():
        target = mirror_name(name) if mirrored else name
        pb = obj.pose.bones.get(target)
        if pb is None:
            continue
        rot = Quaternion(v["rotation_quaternion"]).to_matrix()
        loc = Vector(v["location"])
        if mirrored:
            rot = _MIRROR @ rot @ _MIRROR
            loc.x = -loc.x
        if what in ("rotation", "both"):
            set_rotation(pb, rot)
        if what in ("location", "both"):
            pb.location = loc
        done.append(target)
    if key and done:
        insert_keyframe(obj, frame=None, what=what, bones=done, scene=scene)
    return done


# ----------------------------------------------------------------- timeline

def step_frame(n, scene=None):
    """Move the current frame by ``n`` (negative = back, not before frame 0); returns it."""
    scene = scene or bpy.context.scene
    scene.frame_set(max(0, scene.frame_current + int(n)))
    return scene.frame_current


def first_frame(scene=None):
    """Go to the scene's start frame; returns it."""
    scene = scene or bpy.context.scene
    scene.frame_set(scene.frame_start)
    return scene.frame_current


def last_frame(scene=None):
    """Go to the scene's end frame; returns it."""
    scene = scene or bpy.context.scene
    scene.frame_set(scene.frame_end)
    return scene.frame_current
