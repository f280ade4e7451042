"""A configuration's prop in real LEGO parts: a kinematic tree of joint blocks (issue "Buildable props").

The paper composes the prop from one *elementary block* per element type and
axis (Lamberti et al. 2018, §4.1.5; the original's LXFML blocks,
``original-system.md`` §7).  Here every motor joint is one block built on the
same pattern, whatever the motor and axis:

* the motor's **housing is pinned to its parent link**: to a beam of that link
  whose holes are parallel to the hub (*parallel mount*: the beam lies flat
  against the housing's output side, the axle passing through one of its
  holes) or perpendicular to it (*perpendicular mount*: the beam lies across
  the housing's back or side), with two friction pins;
* an **axle in the hub** carries a 2-hole liftarm with an axle hole (60483) and,
  pinned to it and threaded on the axle, the **child link's beam**: the output
  drives the child link, and nothing of the parent shares its layers.

The child link's beam is where the next blocks mount (its holes are parallel to
the hub that turns it); its length follows the bone's length at ``scale``
(prop metres per armature unit) with room for the housings on it.  The base is
the EV3 brick with a 15-beam pinned along each side.

Frames: the *prop frame* is x right, y back, z up, in LDU; a canonical bone's
rest frame is (x, y, z)_bone = (x, z, −y)_prop — the bone up, its z towards the
front, as :func:`assist.assembly.derive.canonical_armature` lays bones out.  A
rotation binding about bone axis ``a`` with sign ``s`` puts the hub along
s·a, and the motor's reading turns the child right-handedly about the hub
(docs/assembly.md).  Each piece's placement maps its LDraw part frame into
the prop frame; :func:`to_ldraw` gives the LDraw world matrix.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import copy

import numpy as np
from scipy.spatial.transform import Rotation

from ..errors import AssemblyError
from ..ports import element_type
from . import parts as P

BONE_TO_PROP = np.array([[1.0, 0, 0], [0, 0, -1], [0, 1, 0]])    # columns: bone x, y, z in the prop frame
PROP_TO_LDRAW = np.array([[1.0, 0, 0], [0, 0, -1], [0, 1, 0]])   # LDraw x = x, y = −z (up), z = y
AXES = {"x": 0, "y": 1, "z": 2}
UP = np.array([0.0, 0, 1])
MOTOR_TYPES = ("large", "medium")
MIN_GAP = 5                    # holes between two hubs on one link
SPACER = 60.0                  # LDU of bare axle between the parent's layers and the output's, so that the
                               # next housing on the child's beam clears the parent's (a large motor is 80 deep)


@dataclass
class Piece:
    """One LEGO part: LDraw ``part`` number, colour code, ``T`` (4x4: part frame → prop frame, LDU)."""
    part: str
    colour: int
    T: np.ndarray
    link: str
    block: str
    role: str


@dataclass
class Join:
    """A pin or axle (``piece`` index) and the pieces whose holes it sits in, by design."""
    piece: int
    holds: tuple
    kind: str                  # "pin" (friction pin) or "axle"


@dataclass
class Link:
    """A rigid body of the prop.  ``element`` turns it about ``axis`` (prop frame) through ``pivot`` (LDU)."""
    id: str
    parent: str | None
    element: str | None = None
    bone: str | None = None
    binding_axis: str | None = None
    slot: int | None = None
    sign: int = 1
    axis: np.ndarray | None = None
    pivot: np.ndarray | None = None
    bones: list = field(default_factory=list)     # the bones this link stands for (the last link of a bone)


@dataclass
class Block:
    """One build unit: the pieces added for one element (a sub-model of prop.mpd)."""
    id: str
    element: str | None
    title: str
    link: str                  # the link the block's housing is rigid with
    child: str | None          # the link it drives
    pieces: list = field(default_factory=list)
    info: dict = field(default_factory=dict)    # what the instructions say (words.py)


@dataclass
class Carrier:
    """A beam of a link that blocks can mount on: hole axis ``h``, direction ``d``, hole 0 at ``o`` (LDU)."""
    link: str
    piece: int | None
    h: np.ndarray
    d: np.ndarray
    o: np.ndarray
    lo: int = 0                # the hole indices the beam must cover
    hi: int = 0
    used: set = field(default_factory=set)   # hole indices taken by pins/axles
    reserved: set = field(default_factory=set)   # hole indices under a housing (base beams)
    high_first: bool = False   # base masts: blocks go as high as they fit
    next_free: int = 2
    prev_free: int = -1        # on a link's beam: the first free hole before its own axle

    def hole(self, i: float) -> np.ndarray:
        return self.o + P.STUD * i * self.d


@dataclass
class LegoProp:
    pieces: list
    joins: list
    links: dict
    blocks: list
    notes: list
    carriers: dict = field(default_factory=dict)
    tags: dict = field(default_factory=dict)     # link -> {"id", "T_prop_tag" (4x4, LDU), "block"}

    def link_pieces(self, link: str) -> list:
        return [i for i, p in enumerate(self.pieces) if p.link == link]


def _frame(cols_from, cols_to) -> np.ndarray:
    """The rotation mapping two part-frame unit vectors onto two prop-frame unit vectors (both orthonormal)."""
    a1, a2 = (np.asarray(v, float) for v in cols_from)
    b1, b2 = (np.asarray(v, float) for v in cols_to)
    A = np.column_stack([a1, a2, np.cross(a1, a2)])
    B = np.column_stack([b1, b2, np.cross(b1, b2)])
    R = B @ A.T
    return np.round(R, 12)


def _T(R, t) -> np.ndarray:
    T = np.eye(4)
    T[:3, :3] = R
    T[:3, 3] = t
    return T


def to_ldraw(T_prop_part: np.ndarray) -> np.ndarray:
    """The LDraw world matrix of a placement given in the prop frame."""
    out = np.eye(4)
    out[:3, :3] = PROP_TO_LDRAW @ T_prop_part[:3, :3]
    out[:3, 3] = PROP_TO_LDRAW @ T_prop_part[:3, 3]
    return out


def _unit(v) -> np.ndarray:
    v = np.asarray(v, float)
    return v / np.linalg.norm(v)


def _perp(u, prefer) -> np.ndarray:
    """A unit vector perpendicular to ``u``, as close to ``prefer`` as possible."""
    u = _unit(u)
    for p in (prefer, UP, np.array([1.0, 0, 0]), np.array([0.0, -1, 0])):
        q = np.asarray(p, float) - (np.asarray(p, float) @ u) * u
        if np.linalg.norm(q) > 1e-6:
            return _unit(q)
    raise AssertionError("unreachable")


class _Builder:
    def __init__(self, config, parents, scale, lengths):
        self.config = config
        self.parents = parents
        self.scale = scale
        self.lengths = lengths
        self.pieces: list[Piece] = []
        self.joins: list[Join] = []
        self.links: dict[str, Link] = {}
        self.blocks: list[Block] = []
        self.notes: list[str] = []
        self.carriers: dict[str, list[Carrier]] = {}

    # -- pieces --------------------------------------------------------------------------------
    def add(self, block, part, T, link, role, colour=None) -> int:
        self.pieces.append(Piece(part, P.COLOUR_OF.get(part, P.LBGRAY) if colour is None else colour,
                                 T, link, block.id, role))
        block.pieces.append(len(self.pieces) - 1)
        return len(self.pieces) - 1

    def beam(self, block, link, h, d, o, role="beam") -> Carrier:
        """A beam of ``link`` with hole 0 at ``o``; its length is fixed by :meth:`finish`."""
        i = self.add(block, P.BEAMS[3], np.eye(4), link, role)
        c = Carrier(link, i, _unit(h), _unit(d), np.asarray(o, float))
        self.carriers.setdefault(link, []).append(c)
        return c

    def pin(self, block, centre, axis, holds, link) -> int:
        R = _frame([(1, 0, 0), (0, 1, 0)], [axis, _perp(axis, (0, 0, 1))])
        i = self.add(block, "2780", _T(R, centre), link, "pin")
        self.joins.append(Join(i, tuple(holds), "pin"))
        return i

    # -- the base -------------------------------------------------------------------------------
    def base(self):
        self.links["base"] = Link("base", None)
        blk = Block("block_base", None, "the EV3 brick and the base beams", "base", None)
        self.blocks.append(blk)
        brick = self.add(blk, "95646", _T(PROP_TO_LDRAW.T, (0, 0, 0)), "base", "brick")
        for side in (1.0, -1.0):
            h = np.array([-side, 0.0, 0])              # points into the brick: housings go outside
            # a mast up each side at the front (layer x = 90..110, holes along x, running up from z = -40):
            # pins in the brick's side holes at prop (y, z) = (-80, -40) and (-80, 0).  Root blocks go high
            # on it, so that their links can swing a quarter turn over the brick.
            c = self.beam(blk, "base", h, (0, 0, 1.0), (side * 100.0, -80.0, -40.0), role="base mast")
            c.lo, c.hi, c.high_first = 0, 14, True
            for k, z in ((0, -40.0), (2, 0.0)):
                self.pin(blk, (side * 90.0, -80.0, z), (1.0, 0, 0), (brick, c.piece), "base")
                c.used.add(k)
            # a beam along each side at the back (holes along x): pins at prop y = 40 and 80, z = 0
            c = self.beam(blk, "base", h, (0, 1.0, 0), (side * 100.0, 20.0, 0), role="base beam")
            c.lo, c.hi = 0, 6
            for k, y in ((1, 40.0), (3, 80.0)):
                self.pin(blk, (side * 90.0, y, 0.0), (1.0, 0, 0), (brick, c.piece), "base")
                c.used.add(k)
        # a beam under the front of the brick: centre z = -100 (layer -110..-90), along x, holes along z;
        # pins in the brick's bottom holes at x = +-20, +-60, prop y = -120
        c = self.beam(blk, "base", (0, 0, 1.0), (1.0, 0, 0), (0, -120.0, -100.0), role="base beam")
        c.lo, c.hi = -7, 7
        c.reserved |= set(range(-7, 8))       # below the brick: nothing can turn there
        for x in (-60.0, -20.0, 20.0, 60.0):
            self.pin(blk, (x, -120.0, -90.0), (0, 0, 1.0), (brick, c.piece), "base")
            c.used.add(int(x / P.STUD))
        return blk

    # -- blocks -----------------------------------------------------------------------------------
    def motor_block(self, element, bone, slot, axis_letter, sign, parent_link, child_id, next_u, next_type,
                    prefer, extra=0, turn=0, side=1):
        t = element_type(element)
        g = P.MOTORS[t]
        u = sign * BONE_TO_PROP[:, AXES[axis_letter]]
        blk = Block(f"block_{element}", element, f"{element}: turns {bone} about its {axis_letter} axis",
                    parent_link, child_id)
        self.blocks.append(blk)
        carrier, mode, j, run = self._choose_mount(parent_link, t, u, extra, side)
        if mode == "parallel":
            R = _frame([g.hub, g.parallel_run], [u, run * carrier.d])
            face = carrier.hole(j) - 10.0 * u
            T = _T(R, face - R @ g.face)
            housing = self.add(blk, g.part, T, parent_link, "motor")
            for k in g.parallel_pins:
                self.pin(blk, carrier.hole(j + run * k) - 10.0 * u, u, (housing, carrier.piece), parent_link)
                carrier.used.add(j + run * k)
            carrier.used.add(j)
            ends = (j + run * min(g.parallel_span), j + run * max(g.parallel_span))
            lo, hi = min(ends), max(ends)
            first_layer = 20.0 + SPACER
        else:
            # the housing lies on perp_side * perp_axis of its beam: outward from the brick on the base,
            # on the far side from the hub's own stack on a link
            want = -carrier.h if carrier.link == "base" else carrier.h
            R = _frame([g.hub, g.perp_axis], [u, g.perp_side * want])
            T = _T(R, carrier.hole(j) - R @ g.perp_centre)
            housing = self.add(blk, g.part, T, parent_link, "motor")
            step = int(round((R @ g.perp_run) @ carrier.d))
            towards = g.perp_side * (R @ g.perp_axis)
            for k in g.perp_pins:
                self.pin(blk, carrier.hole(j + k * step) + 10.0 * towards, R @ g.perp_axis,
                         (housing, carrier.piece), parent_link)
                carrier.used.add(j + k * step)
            lo, hi = j - 1, j + 1
            first_layer = SPACER
            face = T[:3, :3] @ g.face + T[:3, 3]
        carrier.lo, carrier.hi = min(carrier.lo, lo), max(carrier.hi, hi)
        carrier.next_free = max(carrier.next_free, hi + 1)
        # the output: liftarm with an axle hole + the child's beam, on an axle in the hub
        self.links[child_id] = Link(child_id, parent_link, element, bone, axis_letter, slot, sign, u, face.copy())
        d = self._child_direction(u, next_u, next_type, prefer)
        if turn:            # another direction across the hub: a quarter or half turn about it
            d = Rotation.from_rotvec(np.radians(90.0 * turn) * u).as_matrix() @ d
            if next_u is not None and abs(abs(next_u @ u) - 1) > 1e-9 and abs(d @ self._child_direction(
                    u, next_u, next_type, prefer)) < 0.5:
                raise AssemblyError("that turn does not suit the next block's mount")
        c_l = face + (first_layer + 10.0) * u
        R60 = _frame([(0, 1, 0), (0, 0, 1)], [u, d])
        arm = self.add(blk, "60483", _T(R60, c_l), child_id, "liftarm")
        child = self.beam(blk, child_id, u, d, face + (first_layer + 30.0) * u)
        child.lo, child.hi = 0, 1
        child.used |= {0, 1}
        child.next_free = 2
        self.pin(blk, face + (first_layer + 20.0) * u + P.STUD * d, u, (arm, child.piece), child_id)
        length = g.hub_depth + first_layer + 40.0
        ap, alen = P.axle_part(length)
        start = face - g.hub_depth * u
        Rx = _frame([(1, 0, 0), (0, 1, 0)], [u, _perp(u, d)])
        ax = self.add(blk, ap, _T(Rx, start + 0.5 * alen * u), child_id, "axle")
        holds = [housing, arm, child.piece] + ([carrier.piece] if mode == "parallel" else [])
        self.joins.append(Join(ax, tuple(holds), "axle"))
        blk.info = {"motor": t, "mode": mode, "bone": bone, "axis": axis_letter, "hub": u.tolist(),
                    "carrier": carrier.piece, "hole": int(j), "child_beam": child.piece, "direction": d.tolist(),
                    "axle": ap, "housing": housing}
        return child

    def _choose_mount(self, link, t, u, extra=0, side=1):
        """``(carrier, mode, hub index, run)``: where the block's housing goes on ``link``."""
        g = P.MOTORS[t]
        cs = self.carriers.get(link, [])
        for c in sorted(cs, key=lambda c: not c.high_first):
            if abs(abs(c.h @ u) - 1) < 1e-9:
                if c.link == "base" and (c.h @ u) < 0:
                    continue             # the housing would go into the brick
                for run in ((-1, 1) if c.high_first else (1,)):
                    span = [run * k for k in g.parallel_span]
                    j = self._free_index(c, span, [run * k for k in g.parallel_pins], extra, side)
                    if j is not None:
                        return c, "parallel", j, run
        for c in sorted(cs, key=lambda c: not c.high_first):
            if abs(c.h @ u) > 1e-9:
                continue
            run_ok = abs(abs(c.d @ u) - 1) < 1e-9 if t == "large" else abs(c.d @ u) < 1e-9
            if run_ok:
                j = self._free_index(c, (-1, 1), (-1, 1), extra, side)
                if j is not None:
                    return c, "perpendicular", j, 1
        raise AssemblyError(f"no beam of link {link!r} can carry a {t} motor turning about prop axis "
                            f"{np.round(u, 3).tolist()} (this block layout is not built yet)")

    def _free_index(self, c, span, pins, extra=0, side=1):
        """The hub's hole index on carrier ``c`` (``extra`` holes further than the first that fits; on a
        link's beam ``side`` −1 puts it on the far side of the beam's own axle), or None."""
        need = lambda j: {j + k for k in (0, *pins)} | set(range(j + min(span), j + max(span) + 1))
        if c.link == "base":
            if side < 0:
                return None
            order = range(c.hi, c.lo - 1, -1) if c.high_first else range(c.lo, c.hi + 1)
            fits = [j for j in order if min(need(j)) >= c.lo and max(need(j)) <= c.hi
                    and not need(j) & c.used and not need(j) & c.reserved]
            if len(fits) <= extra // 2:
                return None
            j = fits[extra // 2]
            c.reserved |= set(range(min(need(j)) - 2, max(need(j)) + 3))
            return j
        if side > 0:
            want = max(c.next_free + 3, MIN_GAP) + extra
            bone_len = self.lengths.get(c.link)
            if bone_len:
                want = max(want, int(round(bone_len * self.scale / (P.LDU_M * P.STUD))))
        else:
            want = min(c.prev_free - 3, -MIN_GAP) - extra
        idx = need(want)
        lo, hi = min(c.lo, min(idx)), max(c.hi, max(idx))
        if hi - lo > 14 or idx & c.used:
            if extra or side < 0:
                return None
            want = 14 + c.lo - max(span)
            if need(want) & c.used:
                return None
        if side < 0:
            c.prev_free = min(c.prev_free, min(need(want)) - 1)
        return want

    def _child_direction(self, u, next_u, next_type, prefer):
        """The child's beam direction: one the next block's mount can use (parts.MotorGeometry)."""
        if next_u is None or abs(abs(next_u @ u) - 1) < 1e-9:
            return _perp(u, prefer)          # a parallel mount takes any direction across the hub
        if next_type == "medium":            # its side beam runs across both hubs
            return _unit(np.cross(u, next_u))
        return _perp(u, next_u)              # a large motor's back beam runs along its hub

    # -- sensors that ride on a link ---------------------------------------------------------------
    def finish(self):
        """Give every beam the length its holes need (also called after each block, for the checks)."""
        for cs in self.carriers.values():
            for c in cs:
                size_beam(self.pieces[c.piece], c)


def size_beam(piece: Piece, c: Carrier) -> None:
    """Make ``piece`` the shortest beam that has carrier ``c``'s holes ``c.lo .. c.hi``."""
    n = c.hi - c.lo + 1
    part = P.beam_part(n + (n % 2 == 0))
    n = P.beam_holes(part)
    centre = c.o + P.STUD * ((c.lo + (n - 1) / 2.0) * c.d)
    piece.part = part
    piece.T = _T(_frame([(0, 1, 0), (0, 0, 1)], [c.h, c.d]), centre)
    piece.colour = P.LBGRAY if c.link == "base" else P.DBGRAY


def _bone_tree(config, parents):
    nodes = [n for n in config.get("prop") or [] if n.get("target")]
    bones = [n["target"] for n in nodes] or list(config["bones"])
    tpl_parent = {}
    by_id = {n["id"]: n for n in nodes}
    for n in nodes:
        p = by_id.get(n.get("parent"))
        tpl_parent[n["target"]] = p["target"] if p else None
    if parents:
        par = {}
        for b in bones:
            p = parents.get(b)
            while p is not None and p not in bones:
                p = parents.get(p)
            par[b] = p
        return bones, par
    return bones, tpl_parent


TRIES = [(extra, turn, side) for extra in (0, 2, 4, 6, 8) for side in (1, -1) for turn in (0, 2, 1, 3)]


def _place(bl: _Builder, checker, args):
    """Build one block; with a ``checker``, the first of :data:`TRIES` whose parts clear the others."""
    if checker is None:
        bl.motor_block(*args)
        return
    first_error = None
    for extra, turn, side in TRIES:
        snap = copy.deepcopy((bl.pieces, bl.joins, bl.links, bl.blocks, bl.notes, bl.carriers))
        try:
            bl.motor_block(*args, extra=extra, turn=turn, side=side)
        except AssemblyError as e:
            first_error = first_error or e
            bl.pieces, bl.joins, bl.links, bl.blocks, bl.notes, bl.carriers = snap
            continue
        bl.finish()
        if checker(LegoProp(bl.pieces, bl.joins, bl.links, bl.blocks, bl.notes), bl.blocks[-1]):
            return
        bl.pieces, bl.joins, bl.links, bl.blocks, bl.notes, bl.carriers = snap
    try:
        bl.motor_block(*args)
    except AssemblyError:
        raise first_error from None
    bl.notes.append(f"{bl.blocks[-1].title}: no place on its link keeps clear of the other parts over a "
                    f"quarter turn each way")


def design_prop(config: dict, parents: dict | None = None, scale: float = 0.15, lengths: dict | None = None,
                checker=None, tags: bool = True, sensors: bool = True) -> LegoProp:
    """The LEGO prop of one rig-map configuration.

    Parameters
    ----------
    config : dict
        A rig-map configuration (docs/formats.md §3).
    parents : dict, optional
        bone → parent bone of the character; the prop's kinematic tree follows it (the nearest ancestor
        in the configuration); without it the configuration's ``parents`` or its prop template.
    scale : float
        Prop metres per armature unit, for link lengths.
    lengths : dict, optional
        bone → rest length (armature units).
    checker : callable, optional
        ``checker(prop, block) -> bool``: does the newest block keep clear of the other parts
        (:func:`.clearance.block_checker`)?  Each block then takes the first placement that does.
    tags, sensors : bool
        Pin a tag panel on every link (:mod:`.tags`), and the configuration's sensors (:mod:`.sensors`).
    """
    parents = parents or config.get("parents")
    bones, par = _bone_tree(config, parents)
    joints = {b: [] for b in bones}
    for bd in config["bindings"]:
        if bd["channel"] == "rot" and element_type(bd["element"]) in MOTOR_TYPES:
            joints.setdefault(bd["bone"], []).append(bd)
    for b in joints:
        joints[b].sort(key=lambda x: x.get("slot") or 0)
    bl = _Builder(config, parents, scale, {})
    bl.base()
    last_link = {}
    kids = {}
    for b in bones:
        kids.setdefault(par.get(b), []).append(b)

    def first(b):
        js = joints.get(b) or []
        if not js:
            return None, None
        return js[0].get("sign", 1) * BONE_TO_PROP[:, AXES[js[0]["axis"]]], element_type(js[0]["element"])

    def build(b, link):
        js = joints.get(b) or []
        for i, bd in enumerate(js):
            child_id = f"{b}" if i == len(js) - 1 else f"{b}.{i + 1}"
            if i + 1 < len(js):
                nxt = js[i + 1].get("sign", 1) * BONE_TO_PROP[:, AXES[js[i + 1]["axis"]]]
                nxt_t = element_type(js[i + 1]["element"])
            else:
                ks = kids.get(b, [])
                nxt, nxt_t = first(ks[0]) if ks else (None, None)
            if lengths and i == len(js) - 1:
                bl.lengths[child_id] = lengths.get(b)
            _place(bl, checker, (bd["element"], b, bd.get("slot"), bd["axis"], int(bd.get("sign", 1)), link,
                                 child_id, nxt, nxt_t, UP))
            link = child_id
        if not js:
            bl.notes.append(f"{b} has no motor joint: it moves with {link}")
        bl.links[link].bones.append(b)
        last_link[b] = link
        for k in kids.get(b, []):
            build(k, link)
    for r in kids.get(None, []):
        build(r, "base")
    bl.finish()
    prop = LegoProp(bl.pieces, bl.joins, bl.links, bl.blocks, bl.notes, bl.carriers)
    if sensors:
        from .sensors import add_sensors
        add_sensors(prop, config, bl.carriers, checker)
    if tags:
        from .tags import add_tags
        prop.tags = add_tags(prop, bl.carriers, checker)
    return prop
