"""The pose library of rendered people (render/body.py) and motions between its poses.

Each entry is a :class:`~render.body.BodyPose` at its peak, relative to the
rest pose (standing straight, arms hanging 8° out, facing the camera): arm
raises (forward, sideways, overhead), reaches, elbow bends, torso bends and
twists up to 45°, head turns, steps, squats, one arm in front of the body, and
the body turned ±45° to the camera.  :func:`motion` eases from one pose to
another (cosine ease of every angle, the floor point, yaw and squat).
"""
from __future__ import annotations

import math

from .body import BodyPose

_ARMS = {"upper_arm.L": (0, -8, 0), "upper_arm.R": (0, 8, 0)}


def _p(squat=0.0, yaw=0.0, **rot):
    r = dict(_ARMS)
    r.update({k.replace("__", "."): v for k, v in rot.items()})
    return BodyPose(0.0, 0.0, yaw, squat, r)


LIBRARY = {
    "rest": _p(),
    "raise_side_R": _p(upper_arm__R=(0, 90, 0)),
    "raise_side_L": _p(upper_arm__L=(0, -90, 0)),
    "raise_front_R": _p(upper_arm__R=(-90, 8, 0)),
    "raise_overhead_L": _p(upper_arm__L=(0, -160, 0)),
    "both_up": _p(upper_arm__L=(0, -150, 0), upper_arm__R=(0, 150, 0)),
    "reach_forward_R": _p(upper_arm__R=(-75, 5, 0), forearm__R=(-15, 0, 0), chest=(10, 0, 0)),
    "reach_side_low_L": _p(upper_arm__L=(-20, -50, 0), forearm__L=(-10, 0, 0)),
    "elbow_bend_R": _p(upper_arm__R=(-25, 10, 0), forearm__R=(-110, 0, 0)),
    "elbows_both": _p(upper_arm__L=(-10, -15, 0), upper_arm__R=(-10, 15, 0), forearm__L=(-90, 0, 0),
                      forearm__R=(-90, 0, 0)),
    "arm_across_chest_R": _p(upper_arm__R=(-60, -25, 0), forearm__R=(-75, 0, 50)),
    "bend_forward": _p(pelvis=(20, 0, 0), chest=(25, 0, 0)),
    "bend_side_L": _p(pelvis=(0, -12, 0), chest=(0, -18, 0)),
    "twist_L": _p(pelvis=(0, 0, 20), chest=(0, 0, 25)),
    "head_turn_R": _p(neck=(0, 0, -60)),
    "head_nod": _p(neck=(30, 0, 0)),
    "step_forward_L": _p(squat=0.02, thigh__L=(-25, 0, 0), shin__L=(20, 0, 0), foot__L=(5, 0, 0),
                         thigh__R=(10, 0, 0), shin__R=(5, 0, 0)),
    "step_side_R": _p(squat=0.01, thigh__R=(0, 15, 0), thigh__L=(0, -5, 0)),
    "squat": _p(squat=0.30),
    "squat_arms_forward": _p(squat=0.25, upper_arm__L=(-80, -5, 0), upper_arm__R=(-80, 5, 0)),
    "turned_L45": _p(yaw=45.0, upper_arm__R=(0, 40, 0)),
    "turned_R45": _p(yaw=-45.0, upper_arm__L=(-30, -20, 0)),
}


def _ease(s):
    return 0.5 - 0.5 * math.cos(math.pi * s)


def blend(a: BodyPose, b: BodyPose, s: float) -> BodyPose:
    """The pose ``s`` (0-1) of the way from ``a`` to ``b`` (every Euler angle, the floor point, yaw, squat)."""
    rot = {}
    for k in set(a.rot) | set(b.rot):
        va, vb = a.rot.get(k, (0, 0, 0)), b.rot.get(k, (0, 0, 0))
        rot[k] = tuple(x + s * (y - x) for x, y in zip(va, vb))
    lerp = lambda x, y: x + s * (y - x)                                  # noqa: E731
    return BodyPose(lerp(a.x, b.x), lerp(a.y, b.y), lerp(a.yaw, b.yaw), lerp(a.squat, b.squat), rot)


def place(pose: BodyPose, x: float, y: float, yaw: float = 0.0) -> BodyPose:
    """``pose`` with its floor point at (x, y) metres and turned by ``yaw`` more degrees."""
    return pose.moved(x=x, y=y, yaw=pose.yaw + yaw)


def motion(a: BodyPose, b: BodyPose, n_move: int, n_hold: int = 0) -> list:
    """``n_move`` poses easing from ``a`` (excluded) to ``b``, then ``b`` ``n_hold`` more times."""
    return [blend(a, b, _ease(i / n_move)) for i in range(1, n_move + 1)] + [b] * n_hold


def library_take(x=0.0, y=2.5, yaw=0.0, names=None, n_move=12, n_hold=3, n_start=4):
    """(poses, labels): rest for ``n_start`` frames, then each library pose in turn, from rest and back.

    Every pose is placed at floor point (x, y) and turned by ``yaw`` degrees.
    """
    names = [n for n in LIBRARY if n != "rest"] if names is None else list(names)
    rest = place(LIBRARY["rest"], x, y, yaw)
    poses, labels = [rest] * n_start, ["rest"] * n_start
    for n in names:
        peak = place(LIBRARY[n], x, y, yaw)
        seq = motion(rest, peak, n_move, n_hold) + motion(peak, rest, n_move // 2)
        poses += seq
        labels += [n] * len(seq)
    return poses, labels
