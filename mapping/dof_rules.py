"""The DOF rules: which rotation and location axes of a bone are controllable.

Applied in this order to a bone's raw Blender facts (paper §4.1.2; by constraint
*type*, where the original matched default constraint names):

1. rotation and location x, y, z minus ``lock_rotation`` / ``lock_location``;
2. a connected bone has no location, unless it owns a targetless IK constraint;
3. ``LIMIT_ROTATION`` / ``LIMIT_LOCATION`` with min == max on a limited axis
   remove that axis;
4. ``COPY_ROTATION`` / ``COPY_LOCATION`` remove the copied axes,
   ``COPY_TRANSFORMS`` removes all, ``TRACK_TO`` / ``DAMPED_TRACK`` /
   ``LOCKED_TRACK`` / ``STRETCH_TO`` remove rotation;
5. IK: chain members lose rotation; the owner of an IK with no target is the
   end-effector and keeps its location; with a target the owner loses location
   and a target bone keeps its own DOFs.

Muted constraints and constraints of influence 0 are ignored.
"""
from __future__ import annotations

import math

from .errors import MappingError

AXES = ("x", "y", "z")
_TRACK_TYPES = {"TRACK_TO", "DAMPED_TRACK", "LOCKED_TRACK", "STRETCH_TO"}


def _bools3(value, what):
    if value is None:
        return (False, False, False)
    if not isinstance(value, (list, tuple)) or len(value) != 3 or not all(isinstance(v, bool) for v in value):
        raise MappingError(f"{what} must be a list of 3 booleans, got {value!r}")
    return tuple(value)


def flag(d, key, default, where):
    """``d[key]`` as a bool; anything but JSON true/false (``"false"``, ``"no"``, 0) is refused."""
    v = d.get(key, default)
    if v is None and default is None:
        return None
    if not isinstance(v, bool):
        raise MappingError(f"{where}: {key!r} must be true or false, got {v!r}")
    return v


def _num(c, key, default, where):
    v = c.get(key, default)
    if v is None and default is None:
        return None
    if not isinstance(v, (int, float)) or isinstance(v, bool) or not math.isfinite(v):
        raise MappingError(f"{where}: constraint {c.get('type')} field {key!r} must be a number, got {v!r}")
    return float(v)


def active(c, where="armature"):
    w = f"{where}: constraint {c.get('type')}"
    return not flag(c, "mute", False, w) and _num(c, "influence", 1.0, where) > 0.0


def ik_chain(owner, c, parent_of):
    """Bones of an IK chain: the owner (if use_tail) and ancestors, chain_count long."""
    count = _num(c, "chain_count", 0, f"bone {owner!r}")
    if count < 0 or count != int(count):
        raise MappingError(f"bone {owner!r}: IK chain_count must be a whole number >= 0, got {c.get('chain_count')!r}")
    count = int(count)
    chain, cur = [], owner
    if not flag(c, "use_tail", True, f"bone {owner!r}: constraint IK"):
        cur = parent_of.get(owner)
    while cur is not None and (count == 0 or len(chain) < count):
        chain.append(cur)
        cur = parent_of.get(cur)
    return chain


def derive_dofs(raw, ik_members, ik_owner_targetless, ik_targets):
    """Apply the DOF rules of the module docstring to one bone's raw record."""
    name = raw["name"]
    notes = []
    lock_r = _bools3(raw.get("lock_rotation"), f"bone {name!r}: lock_rotation")
    lock_l = _bools3(raw.get("lock_location"), f"bone {name!r}: lock_location")
    rot = [a for a, lk in zip(AXES, lock_r) if not lk]
    loc = [a for a, lk in zip(AXES, lock_l) if not lk]
    if len(rot) < 3:
        notes.append("rotation locked on " + ",".join(a for a, lk in zip(AXES, lock_r) if lk))
    if len(loc) < 3:
        notes.append("location locked on " + ",".join(a for a, lk in zip(AXES, lock_l) if lk))
    if flag(raw, "use_connect", False, f"bone {name!r}") and raw.get("parent") is not None \
            and name not in ik_owner_targetless:
        if loc:
            notes.append("connected to its parent: no location")
        loc = []
    for c in raw.get("constraints", []) or []:
        if not isinstance(c, dict) or "type" not in c:
            raise MappingError(f"bone {name!r}: every constraint needs a 'type'")
        if not active(c, f"bone {name!r}"):
            continue
        t = c["type"]
        w = f"bone {name!r}"
        wc = f"bone {name!r}: constraint {t}"
        if t == "LIMIT_ROTATION":
            for a in AXES:
                if flag(c, f"use_limit_{a}", False, wc) and abs(_num(c, f"max_{a}", 0.0, w) - _num(c, f"min_{a}", 0.0, w)) < 1e-9:
                    if a in rot:
                        rot.remove(a)
                        notes.append(f"Limit Rotation fixes {a}")
        elif t == "LIMIT_LOCATION":
            for a in AXES:
                if (flag(c, f"use_min_{a}", False, wc) and flag(c, f"use_max_{a}", False, wc)
                        and abs(_num(c, f"max_{a}", 0.0, w) - _num(c, f"min_{a}", 0.0, w)) < 1e-9):
                    if a in loc:
                        loc.remove(a)
                        notes.append(f"Limit Location fixes {a}")
        elif t in ("COPY_ROTATION", "COPY_LOCATION"):
            target = rot if t == "COPY_ROTATION" else loc
            for a in AXES:
                if flag(c, f"use_{a}", True, wc) and a in target:
                    target.remove(a)
                    notes.append(f"{t.replace('_', ' ').title()} drives {a}")
        elif t == "COPY_TRANSFORMS":
            if rot or loc:
                notes.append("Copy Transforms drives the bone")
            rot, loc = [], []
        elif t in _TRACK_TYPES:
            if rot:
                notes.append(f"{t.replace('_', ' ').title()} drives rotation")
            rot = []
    role = None
    if name in ik_targets:
        role = "target"
    if name in ik_members:
        role = "chain"
        if rot:
            notes.append("in an IK chain: no rotation")
        rot = []
        if name in ik_owner_targetless:
            role = "effector"           # keeps the location the connect rule spared
        elif ik_members[name] == "owner":
            if loc:
                notes.append("IK owner with a target: the target bone carries position")
            loc = []
    elif flag(raw, "is_in_ik_chain", False, f"bone {name!r}"):
        role = "chain"
        rot = []
    return tuple(rot), tuple(loc), role, tuple(notes)
