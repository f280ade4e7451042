"""The rig map read backwards: a bone pose -> the element readings that give it (numpy, scipy).

The forward binding (docs/formats.md, :mod:`blender.posing`) is, per element,
``θ = sign·scale·(value − offset)`` degrees added to slot ``slot`` of the bone's
rotation order ``o``, and the bone's rotation is ``R = R_o0(θ0)·R_o1(θ1)·R_o2(θ2)``
(intrinsic, column vectors); a loc binding sets ``location[axis]`` (metres) the same
way.  Going back:

* the rotation is split into the order's slot angles (:func:`slot_angles`).  Every
  rotation has two Euler triples, and each angle may be shifted by 360°; of all of
  them the one nearest the elements' current angles is taken, so a motor never turns
  a full turn (or the long way round) for nothing.  An order of one or two slots is
  completed with the missing axes, and the triple whose extra angles are nearest 0
  is taken (the keyed pose is then reproduced exactly when it lies in the order's
  reach, else its nearest point in the first slots);
* each slot angle, less what the slot's non-movable elements give now, is shared
  equally by the slot's movable elements (motors), and ``value = offset +
  θ / (sign·scale)``.

Bones driven by sensors, the hip or the body cannot be moved by the prop: they are
returned as *by hand* (the animator sets them).  :func:`limit_range` turns a bone's
Limit Rotation bounds (slot degrees) into the range of one element's readings.
"""
from __future__ import annotations

import warnings
from dataclasses import dataclass, field

import numpy as np
from scipy.spatial.transform import Rotation

from .movable import is_motor

_AXES = "xyz"


def _wrap(a):
    """Degrees to (−180, 180]."""
    return 180.0 - (180.0 - np.asarray(a, dtype=float)) % 360.0


def _nearest(a, ref):
    """``a`` shifted by whole turns to lie nearest ``ref`` (degrees)."""
    return ref + _wrap(np.asarray(a, dtype=float) - ref)


def slot_angles(order, rot_wxyz, near=None):
    """The slot angles (degrees) of rotation order ``order`` that compose to the rotation ``rot_wxyz``.

    Parameters
    ----------
    order : str
        The bone's rotation order in the rig map (``"x"``, ``"zx"``, ``"zyx"``, ``"xyx"``, ...).
    rot_wxyz : sequence of 4 float
        The bone's local rotation relative to rest, a unit quaternion (w, x, y, z).
    near : sequence of float, optional
        The slots' current angles (degrees): of the equivalent solutions the nearest
        one is returned (default all 0).

    Returns
    -------
    numpy.ndarray
        One angle per slot of ``order``, degrees.
    """
    n = len(order)
    if n == 0:
        return np.zeros(0)
    if n > 3 or len(set(order)) < min(n, 2) or (n == 3 and order[1] in (order[0], order[2])):
        raise ValueError(f"rotation order {order!r} cannot be inverted (use 1-3 slots, no axis twice in a row)")
    w, x, y, z = (float(v) for v in rot_wxyz)
    rot = Rotation.from_quat([x, y, z, w])
    seq = order + "".join(a for a in _AXES if a not in order)[:3 - n] if n < 3 else order
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")          # gimbal lock: scipy still returns a valid triple
        e1 = rot.as_euler(seq.upper(), degrees=True)
    proper = seq[0] == seq[2]
    e2 = np.array([e1[0] + 180.0, -e1[1] if proper else 180.0 - e1[1], e1[2] + 180.0])
    ref = np.zeros(n) if near is None else np.asarray(near, dtype=float)
    best, best_key = None, None
    for e in (e1, e2):
        kept = _nearest(e[:n], ref)
        extra = float(np.sum(np.abs(_wrap(e[n:])))) if n < 3 else 0.0
        key = (round(extra, 6), float(np.sum(np.abs(kept - ref))))
        if best_key is None or key < best_key:
            best, best_key = kept, key
    return best


@dataclass
class Inverse:
    """Element targets for one bone pose of one configuration.

    Attributes
    ----------
    targets : dict
        Movable element id -> reading that poses its bone as asked (element units:
        degrees of tacho count for a motor).
    by_hand : list of (str, str)
        ``(bone, element)`` bound to an element the prop cannot move (a sensor, the
        hip, the body) or with scale 0: the animator sets these by hand.
    missing : list of str
        Bones of the configuration the pose did not give (left where they are).
    """
    targets: dict = field(default_factory=dict)
    by_hand: list = field(default_factory=list)
    missing: list = field(default_factory=list)


def _binding_terms(b):
    return int(b.get("sign", 1)) * float(b.get("scale", 1.0))


def element_targets(configuration, bones, offsets=None, current=None, movable=None):
    """Invert a configuration's bindings for one pose.

    Parameters
    ----------
    configuration : dict
        One configuration of a ``waldo-rigmap`` document (``rotation_orders``, ``bindings``).
    bones : dict
        Bone -> ``{"rot": [w, x, y, z], "loc": [x, y, z]}`` (either may be absent): the pose,
        in the bone's local space relative to rest (metres for ``loc``).
    offsets : dict, optional
        Element id -> registration offset (the reading at the rest pose; default 0).
    current : dict, optional
        Element id -> current reading (to pick the nearest of the equivalent solutions and
        to account for what non-movable elements give now; default: their offsets).
    movable : callable(str) -> bool, optional
        Which elements the prop can move (default :func:`is_motor`).

    Returns
    -------
    Inverse
    """
    offsets = offsets or {}
    current = current or {}
    movable = movable or is_motor
    out = Inverse()

    def rel(b):
        e = b["element"]
        off = offsets.get(e, 0.0)
        return _binding_terms(b) * (current.get(e, off) - off)

    def solve(binds, need):
        """Share the quantity ``need`` (degrees or metres) among the movable ``binds``."""
        moving = [b for b in binds if movable(b["element"]) and _binding_terms(b) != 0.0]
        fixed = sum(rel(b) for b in binds if b not in moving)
        for b in binds:
            if b not in moving:
                out.by_hand.append((b["bone"], b["element"]))
        for b in moving:
            e = b["element"]
            out.targets[e] = offsets.get(e, 0.0) + (need - fixed) / len(moving) / _binding_terms(b)

    rot_binds, loc_binds = {}, {}
    for b in configuration["bindings"]:
        if b["channel"] == "rot":
            rot_binds.setdefault(b["bone"], []).append(b)
        else:
            loc_binds.setdefault(b["bone"], []).append(b)
    for bone in sorted(set(rot_binds) | set(loc_binds)):
        pose = bones.get(bone)
        if pose is None:
            out.missing.append(bone)
            continue
        if bone in rot_binds and pose.get("rot") is not None:
            order = configuration["rotation_orders"][bone]
            slots = [[b for b in rot_binds[bone] if b["slot"] == i] for i in range(len(order))]
            now = [sum(rel(b) for b in s) for s in slots]
            angles = slot_angles(order, pose["rot"], near=now)
            for s, ang in zip(slots, angles):
                if s:
                    solve(s, float(ang))
        if bone in loc_binds and pose.get("loc") is None:      # (an IK effector's goal): left to the hand
            out.by_hand.extend((bone, b["element"]) for b in loc_binds[bone])
        elif bone in loc_binds:
            for axis in _AXES:
                s = [b for b in loc_binds[bone] if b["axis"] == axis]
                if s:
                    solve(s, float(pose["loc"][_AXES.index(axis)]))
    return out


def limit_range(binding, offset, lo_deg, hi_deg):
    """The readings of ``binding``'s element that keep its slot angle within ``[lo_deg, hi_deg]``.

    Parameters
    ----------
    binding : dict
        A rot binding (``sign``, ``scale``).
    offset : float
        The element's registration offset.
    lo_deg, hi_deg : float or None
        The slot's limits in degrees (None: no limit on that side).

    Returns
    -------
    (float or None, float or None)
        Lowest and highest reading allowed (element units); None where unlimited
        (also both None for scale 0).
    """
    k = _binding_terms(binding)
    if k == 0.0:
        return None, None
    ends = [None if a is None else offset + float(a) / k for a in (lo_deg, hi_deg)]
    if k < 0:
        ends.reverse()
    return ends[0], ends[1]

