"""The target armature: bones, their controllable DOFs and the bone graph.

The JSON format (``waldo-armature`` version 1) is documented in
``docs/formats.md``.  A file records what Blender knows about each bone (parent,
head/tail/roll in armature space in metres and radians, rotation mode, locks,
constraints); the controllable DOFs are *derived* from those facts by the rules
of paper §4.1.2 in :mod:`mapping.dof_rules` (by constraint **type**, where the
original matched Blender's default constraint names).

A bone left with no DOF stays in the graph as a 0-DOF *bridge*: it keeps the
weakly connected component together but is skipped by the partitioning walk.
A file may also give ``"dofs": {"rot": [...], "loc": [...]}`` explicitly, which
overrides the derivation for that bone.
"""
from __future__ import annotations

import fnmatch
import math
from dataclasses import dataclass, field, replace
from pathlib import Path

from .dof_rules import AXES, active, derive_dofs, flag, ik_chain
from .errors import MappingError
from .jsonfile import check_header, load_json_file
from .symmetry import side as _side

FORMAT = "waldo-armature"
VERSION = 1
ROTATION_MODES = ("QUATERNION", "XYZ", "XZY", "YXZ", "YZX", "ZXY", "ZYX", "AXIS_ANGLE")


@dataclass(frozen=True)
class Bone:
    """One bone of the target armature with its derived DOFs.

    ``rot`` and ``loc`` are tuples of axis letters; ``level`` is the number of
    ancestors; ``notes`` says why DOFs were removed (shown by ``waldo map``).
    """
    name: str
    parent: str | None
    head: tuple = (0.0, 0.0, 0.0)
    tail: tuple = (0.0, 0.1, 0.0)
    roll: float = 0.0
    rotation_mode: str = "QUATERNION"
    use_connect: bool = False
    rot: tuple = AXES
    loc: tuple = AXES
    level: int = 0
    ik_role: str | None = None          # None, "chain", "effector" or "target"
    notes: tuple = ()
    raw: dict = field(default_factory=dict, compare=False, repr=False)

    @property
    def side(self):
        return _side(self.name)

    @property
    def dofs(self):
        return len(self.rot) + len(self.loc)


@dataclass(frozen=True)
class Armature:
    """An ordered list of bones (parents need not come first) and its graph."""
    name: str
    bones: tuple

    def __post_init__(self):
        object.__setattr__(self, "_index", {b.name: i for i, b in enumerate(self.bones)})
        kids = {b.name: [] for b in self.bones}
        for b in self.bones:
            if b.parent is not None:
                kids[b.parent].append(b.name)
        object.__setattr__(self, "_children", {k: tuple(v) for k, v in kids.items()})
        object.__setattr__(self, "_components", None)

    def __getitem__(self, name):
        return self.bones[self._index[name]]

    def __contains__(self, name):
        return name in self._index

    def index(self, name):
        return self._index[name]

    def children(self, name):
        return self._children[name]

    @property
    def names(self):
        return tuple(b.name for b in self.bones)

    @property
    def dof_count(self):
        return sum(b.dofs for b in self.bones)

    @property
    def max_level(self):
        """Max level over the armature plus one (the PIC normaliser, paper eq. 6)."""
        return max((b.level for b in self.bones), default=0) + 1

    def components(self):
        """Weakly connected components as tuples of bone names, in armature order.

        0-DOF bones belong to components (they bridge them).  Components are
        ordered by their first bone.
        """
        if self._components is None:
            root_of = {}
            for b in self.bones:                   # linear: each chain to a known root is walked once
                path, cur = [], b.name
                while cur not in root_of and self[cur].parent is not None:
                    path.append(cur)
                    cur = self[cur].parent
                root = root_of.get(cur, cur)
                for x in path + [cur]:
                    root_of[x] = root
            comp = {}
            for b in self.bones:
                comp.setdefault(root_of[b.name], []).append(b.name)
            comps = sorted((tuple(v) for v in comp.values()), key=lambda c: self.index(c[0]))
            object.__setattr__(self, "_components", comps)
        return list(self._components)


# ----------------------------------------------------------------- loading

_NUMBER_TYPES = (int, float)


def _vec3(value, what):
    if type(value) in (list, tuple) and len(value) == 3:
        x, y, z = value
        if type(x) in _NUMBER_TYPES and type(y) in _NUMBER_TYPES and type(z) in _NUMBER_TYPES:
            out = (float(x), float(y), float(z))
            if math.isfinite(out[0]) and math.isfinite(out[1]) and math.isfinite(out[2]):
                return out
    raise MappingError(f"{what} must be a list of 3 finite numbers, got {value!r}")


def _axes(value, what):
    if not isinstance(value, (list, tuple)) or any(a not in AXES for a in value) or len(set(value)) != len(value):
        raise MappingError(f"{what} must be a list of distinct axes from x, y, z, got {value!r}")
    return tuple(a for a in AXES if a in value)


def _levels(parent_of):
    """Bone -> number of ancestors, in one pass over the parent links (linear time).

    Raises :class:`MappingError` naming a parent cycle.
    """
    levels, state = {}, {}              # state: 1 on the current path, 2 done
    for start in parent_of:
        if start in levels:
            continue
        path, cur = [], start
        while cur is not None and cur not in levels:
            if state.get(cur) == 1:
                cyc = path[path.index(cur):] + [cur]
                shown = cyc if len(cyc) <= 9 else cyc[:4] + [f"... ({len(cyc) - 6} more)"] + cyc[-2:]
                raise MappingError("parent cycle: " + " -> ".join(shown))
            state[cur] = 1
            path.append(cur)
            cur = parent_of[cur]
        base = -1 if cur is None else levels[cur]
        for i, b in enumerate(reversed(path)):
            levels[b] = base + 1 + i
            state[b] = 2
    return levels


def armature_from_dict(data, name=None):
    """Build an :class:`Armature` from a parsed ``waldo-armature`` document.

    Raises :class:`MappingError` for any structural problem (missing fields,
    unknown or duplicate names, parent cycles, bad values).
    """
    check_header(data, FORMAT, VERSION, "armature", optional=True)
    raws = data.get("bones")
    if not isinstance(raws, list) or not raws:
        raise MappingError("an armature needs a non-empty 'bones' list")
    seen = set()
    for i, r in enumerate(raws):
        if not isinstance(r, dict) or not isinstance(r.get("name"), str) or not r["name"]:
            raise MappingError(f"bone #{i} needs a non-empty string 'name'")
        if r["name"] in seen:
            raise MappingError(f"bone name {r['name']!r} appears twice")
        seen.add(r["name"])
    parent_of = {}
    for r in raws:
        p = r.get("parent")
        if p is not None and not isinstance(p, str):
            raise MappingError(f"bone {r['name']!r}: parent must be a bone name or null")
        if p == "":
            p = None
        if p is not None and p not in seen:
            raise MappingError(f"bone {r['name']!r}: parent {p!r} is not a bone of this armature")
        parent_of[r["name"]] = p
    levels = _levels(parent_of)

    ik_members, ik_owner_targetless, ik_targets = {}, set(), set()
    for r in raws:
        cons = r.get("constraints", [])
        if cons is not None and not isinstance(cons, list):
            raise MappingError(f"bone {r['name']!r}: 'constraints' must be a list")
        for c in cons or []:
            if not isinstance(c, dict):
                raise MappingError(f"bone {r['name']!r}: every constraint must be an object with a 'type'")
            if c.get("type") == "IK" and active(c, f"bone {r['name']!r}"):
                chain = ik_chain(r["name"], c, parent_of)
                for m in chain:
                    ik_members.setdefault(m, "member")
                if chain and chain[0] == r["name"]:
                    ik_members[r["name"]] = "owner"
                sub = c.get("subtarget") or ""
                if sub:
                    if sub in seen:
                        ik_targets.add(sub)
                elif not c.get("target"):       # no target object at all: the owner is the effector
                    ik_owner_targetless.add(r["name"])

    bones = []
    for r in raws:
        nm = r["name"]
        mode = r.get("rotation_mode", "QUATERNION")
        if mode not in ROTATION_MODES:
            raise MappingError(f"bone {nm!r}: rotation_mode {mode!r} is not one of {', '.join(ROTATION_MODES)}")
        if "dofs" in r:
            d = r["dofs"]
            if not isinstance(d, dict):
                raise MappingError(f"bone {nm!r}: 'dofs' must be an object with 'rot' and 'loc'")
            rot = _axes(d.get("rot", []), f"bone {nm!r}: dofs.rot")
            loc = _axes(d.get("loc", []), f"bone {nm!r}: dofs.loc")
            role, notes = None, ("DOFs given explicitly",)
        else:
            rot, loc, role, notes = derive_dofs(r, ik_members, ik_owner_targetless, ik_targets)
        level = levels[nm]
        roll = r.get("roll", 0.0)
        if not isinstance(roll, (int, float)) or isinstance(roll, bool) or not math.isfinite(roll):
            raise MappingError(f"bone {nm!r}: roll must be a number (radians)")
        bones.append(Bone(
            name=nm, parent=parent_of[nm],
            head=_vec3(r.get("head", [0, 0, 0]), f"bone {nm!r}: head"),
            tail=_vec3(r.get("tail", [0, 0.1, 0]), f"bone {nm!r}: tail"),
            roll=float(roll), rotation_mode=mode, use_connect=flag(r, "use_connect", False, f"bone {nm!r}"),
            rot=rot, loc=loc, level=level, ik_role=role, notes=notes, raw=r))
    return Armature(name=name or data.get("name") or data.get("object") or "Armature", bones=tuple(bones))


def load_armature(path):
    """Read and validate an armature JSON file; errors are :class:`MappingError`."""
    return load_json_file(path, armature_from_dict)


def armature_to_dict(arm):
    """Serialise to the ``waldo-armature`` v1 document (raw facts, not derived DOFs)."""
    out = []
    for b in arm.bones:
        r = {"name": b.name, "parent": b.parent, "head": list(b.head), "tail": list(b.tail),
             "roll": b.roll, "rotation_mode": b.rotation_mode, "use_connect": b.use_connect}
        for key in ("lock_location", "lock_rotation", "constraints", "dofs", "is_in_ik_chain", "bone_collections"):
            if key in b.raw:
                r[key] = b.raw[key]
        out.append(r)
    return {"format": FORMAT, "version": VERSION, "name": arm.name, "bones": out}


# ----------------------------------------------------------------- filtering

def select_bones(arm, patterns):
    """Names of bones matching any pattern (exact name or glob; ``@file`` reads a list).

    A list file holds one name or pattern per line; ``#`` starts a comment.
    Raises :class:`MappingError` if a pattern matches nothing.
    """
    pats = []
    for p in patterns:
        if p.startswith("@"):
            try:
                lines = Path(p[1:]).read_text(encoding="utf-8").splitlines()
            except OSError as e:
                raise MappingError(f"bone list {p[1:]}: cannot read ({e.strerror or e})") from None
            pats += [ln.split("#", 1)[0].strip() for ln in lines]
        else:
            pats.append(p)
    pats = [p for p in pats if p]
    chosen = set()
    for p in pats:
        hit = {n for n in arm.names if n == p or fnmatch.fnmatchcase(n, p)}
        if not hit:
            raise MappingError(f"bone pattern {p!r} matches no bone of {arm.name!r}")
        chosen |= hit
    return chosen


def filter_bones(arm, patterns):
    """Keep the DOFs of the selected bones only; the others become 0-DOF bridges."""
    chosen = select_bones(arm, patterns)
    bones = tuple(b if b.name in chosen else replace(b, rot=(), loc=(), notes=b.notes + ("not selected",))
                  for b in arm.bones)
    return Armature(name=arm.name, bones=bones)
