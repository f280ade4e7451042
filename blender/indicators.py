"""Pose distance of a Blender character against a target armature (Lamberti et al. 2018, §5.3).

The evaluated pose of an armature object (constraints, IK and drivers applied)
is read as the arrays of :mod:`mapping.indicators`: per bone the head position
(metres) and the orientation as a 3×3 rotation matrix, in one of three spaces:

* ``"world"`` (default): head = ``matrix_world @ pose_bone.head``, rotation = the
  rotation part of ``matrix_world @ pose_bone.matrix`` (object placement counts,
  as in the paper's lamp task where the character is also moved);
* ``"armature"``: the same without the object's transform;
* ``"basis"``: the pose bone's own location and rotation relative to rest
  (``matrix_basis``), what the original ``tester`` logger compared (with the
  ``"euler"`` angle of :func:`mapping.indicators.euler_angles_deg`).

Scale is removed from the rotations (nearest rotation matrix).  The character and
the target must have the bones compared under the same names.
:class:`PoseDistanceLogger` samples D while someone poses (a ``bpy.app.timers``
callback every 0.25 s, like the original logger).
"""
from __future__ import annotations

import fnmatch
import time

import bpy
import numpy as np

from waldo.mapping import indicators as ind
from waldo.mapping.errors import MappingError
from waldo.mapping.outfile import write_text_atomic

from . import keyframes

SPACES = ("world", "armature", "basis")
LOG_INTERVAL_S = 0.25            # the original logger's period


def _nearest_rotations(m):
    """Nearest proper rotation matrices (polar decomposition) of ``(n, 3, 3)`` arrays."""
    u, _s, vt = np.linalg.svd(m)
    d = np.sign(np.linalg.det(u @ vt))
    u[:, :, 2] *= d[:, None]
    return u @ vt


def select_bones(character, target, patterns=None):
    """Names of the character's bones to compare (``armature.bones`` order).

    ``patterns``: None = every bone; otherwise shell-style globs (``"Arm*,Head"``
    or a list), matched case-sensitively.  Every chosen bone must exist in ``target``.
    """
    names = [b.name for b in character.data.bones]
    if patterns:
        pats = [p.strip() for p in (patterns.split(",") if isinstance(patterns, str) else patterns) if p.strip()]
        names = [n for n in names if any(fnmatch.fnmatchcase(n, p) for p in pats)]
        if not names:
            raise MappingError(f"no bone of {character.name!r} matches {', '.join(pats)}")
    missing = [n for n in names if n not in target.pose.bones]
    if missing:
        more = f" and {len(missing) - 5} more" if len(missing) > 5 else ""
        raise MappingError(f"the target {target.name!r} has no bone(s) {', '.join(missing[:5])}{more}; "
                           f"compare armatures with the same bone names (or choose bones with --bones)")
    return names


def _check_space(space):
    if space not in SPACES:
        raise MappingError(f"space must be one of {', '.join(SPACES)}, not {space!r}")


def read_pose(obj, frame=None, bones=None, space="world"):
    """The evaluated pose of armature object ``obj`` as a :class:`mapping.indicators.Pose`.

    Parameters
    ----------
    frame : int, optional
        Scene frame to evaluate (``scene.frame_set``); default: as it is now.
    bones : list of str, optional
        Bone names (default: every bone, ``armature.bones`` order).
    space : {"world", "armature", "basis"}
        See the module notes.  Positions in metres.
    """
    _check_space(space)
    if frame is not None:
        bpy.context.scene.frame_set(int(frame))
    ev = obj.evaluated_get(bpy.context.evaluated_depsgraph_get())
    names = list(bones) if bones is not None else [b.name for b in obj.data.bones]
    attr = "matrix_basis" if space == "basis" else "matrix"
    mats = np.array([np.array(getattr(ev.pose.bones[n], attr)) for n in names], dtype=float).reshape(-1, 4, 4)
    if space == "world":
        mats = np.array(ev.matrix_world, dtype=float) @ mats
    return ind.Pose(mats[:, :3, 3].copy(), _nearest_rotations(mats[:, :3, :3]), tuple(names))


def rest_pose(obj, bones=None, space="world"):
    """The armature's rest pose (every bone at its rest matrix; the object where it is now)."""
    _check_space(space)
    names = list(bones) if bones is not None else [b.name for b in obj.data.bones]
    if space == "basis":
        return ind.Pose(np.zeros((len(names), 3)), np.tile(np.eye(3), (len(names), 1, 1)), tuple(names))
    mats = np.array([np.array(obj.data.bones[n].matrix_local) for n in names], dtype=float).reshape(-1, 4, 4)
    if space == "world":
        ev = obj.evaluated_get(bpy.context.evaluated_depsgraph_get())
        mats = np.array(ev.matrix_world, dtype=float) @ mats
    return ind.Pose(mats[:, :3, 3].copy(), _nearest_rotations(mats[:, :3, :3]), tuple(names))


def scene_fps(scene=None):
    """Frames per second of the scene (``fps / fps_base``)."""
    r = (scene or bpy.context.scene).render
    return r.fps / r.fps_base


def keyed_frames(obj):
    """Sorted whole frames at which ``obj``'s action has keys (empty without animation)."""
    return sorted({int(round(kp.co[0])) for fc in keyframes.fcurves(obj) for kp in fc.keyframe_points})


def compare(character, target, rest, frame=None, bones=None, angle="geodesic", space="world"):
    """Eq. (8) for ``character`` against ``target`` at ``frame`` (default: now), rest pose ``rest``.

    Returns a :class:`mapping.indicators.PoseDistance` (D and its terms, percent).
    """
    names = list(rest.names) if bones is None and rest.names else (bones or select_bones(character, target))
    if frame is not None:
        bpy.context.scene.frame_set(int(frame))
    cur = read_pose(character, None, names, space)
    tgt = read_pose(target, None, names, space)
    return ind.pose_distance(cur, tgt, rest, angle)


def evaluate(character, target, frames=None, rest_frame=None, bones=None, angle="geodesic", space="world"):
    """D at each of ``frames`` (default: the character's keyed frames), as ``[(frame, PoseDistance)]``.

    The rest (initial) pose is the character at ``rest_frame``, or, when None, the
    armature's rest pose with the object placed as at the first frame.  The target
    is read at each frame, so an animated target gives per-frame normalisers, as the
    original logger had.  ``bones``: glob patterns (see :func:`select_bones`).
    The scene's current frame is restored afterwards.
    """
    names = select_bones(character, target, bones)
    if frames is None:
        frames = keyed_frames(character)
        if not frames:
            raise MappingError(f"{character.name!r} has no keyframes; give the frames to compare")
    scene = bpy.context.scene
    was = scene.frame_current
    try:
        if rest_frame is not None:
            rest = read_pose(character, rest_frame, names, space)
        else:
            scene.frame_set(int(frames[0]))
            rest = rest_pose(character, names, space)
        return [(int(f), compare(character, target, rest, f, names, angle, space)) for f in frames]
    finally:
        scene.frame_set(was)


class PoseDistanceLogger:
    """Samples D while the character is posed, like the original ``tester`` logger.

    :meth:`start` takes the character's pose at that moment as the rest (initial)
    pose — D is 100 % there — and :meth:`tick` (a ``bpy.app.timers`` callback:
    :meth:`register` calls it every ``interval_s`` seconds) appends ``(t, D)``:
    seconds since :meth:`start` and percent, comparing with the target as it is
    at the current frame.  The first time D ≤ ``threshold_percent`` sets
    :attr:`notice_t` and calls ``on_notice(t, D)`` (e.g. a beep).
    """

    def __init__(self, character, target, bones=None, angle="geodesic", space="world",
                 threshold_percent=ind.PAPER_NOTICE_PERCENT, on_notice=None, interval_s=LOG_INTERVAL_S,
                 clock=time.monotonic):
        _check_space(space)
        if angle not in ind.ANGLES:
            raise MappingError(f"angle must be one of {', '.join(ind.ANGLES)}, not {angle!r}")
        self.character, self.target = character, target
        self.bones = select_bones(character, target, bones)
        self.angle, self.space = angle, space
        self.threshold_percent, self.on_notice = float(threshold_percent), on_notice
        self.interval_s, self.clock = float(interval_s), clock
        self.rows, self.notice_t, self.error = [], None, None
        self.rest, self.t0 = None, None
        self._timer = self.tick          # one bound-method object, for bpy.app.timers identity

    def start(self):
        """Restart: the current pose becomes the rest pose, t = 0 now, rows cleared."""
        self.rest = read_pose(self.character, None, self.bones, self.space)
        self.t0 = self.clock()
        self.rows, self.notice_t, self.error = [], None, None

    def tick(self):
        """Append one ``(t, D)`` row; returns the seconds to the next call (None stops a timer)."""
        if self.t0 is None:
            self.start()
        try:
            pd = compare(self.character, self.target, self.rest, None, self.bones, self.angle, self.space)
        except (MappingError, ReferenceError, KeyError) as e:   # target = rest, object or bone deleted
            self.error = str(e)
            return None
        t = self.clock() - self.t0
        self.rows.append((t, pd.D))
        if self.notice_t is None and pd.D <= self.threshold_percent:
            self.notice_t = t
            if self.on_notice is not None:
                self.on_notice(t, pd.D)
        return self.interval_s

    def register(self):
        """Start and sample every ``interval_s`` seconds through ``bpy.app.timers``."""
        self.start()
        if not bpy.app.timers.is_registered(self._timer):
            bpy.app.timers.register(self._timer, first_interval=self.interval_s)

    def unregister(self):
        if bpy.app.timers.is_registered(self._timer):
            bpy.app.timers.unregister(self._timer)

    def csv_text(self):
        """The rows as ``t_s,D_percent`` CSV (:func:`mapping.indicators.format_log`)."""
        return ind.format_log(self.rows)

    def write(self, path):
        """Write the log (an existing file is kept as ``.bak``); returns the backup path or None."""
        return write_text_atomic(path, self.csv_text())
