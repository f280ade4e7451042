"""Partition cost: the assignment of a partition's bones to a source armature.

Lamberti et al. 2018, §4.1.3-4.1.5: the cost of a partition is the cheapest
Hungarian assignment (``scipy.optimize.linear_sum_assignment``, on unrounded
costs) of its bones to the bones of a source armature, over all candidate
source armatures.  Entry c_ij sums the weighted metrics of §4.2.

TUI and TUI+NUI (the prop is built to order)
    A source armature is a template (:mod:`mapping.templates`) whose bones
    carry elements.  Node similarity, position in chain and symmetry depend on
    the template only, component range and annoyance on the elements only, and
    because any element can be mounted in any source bone, the cheapest source
    armature splits into two independent problems solved exactly:

    * ``topology``: min over templates of the Hungarian assignment of target
      bones to template bones on NS + PIC + SYM;
    * ``elements``: min over the rotation alternatives of every bone (Euler /
      Tait-Bryan sequences) of the Hungarian assignment of the partition's DOF
      slots to the element channels on (COR + COA) / dofs(bone).

    The source bone built for a target bone carries exactly the axes of the
    alternative chosen, so its DOF coverage (eq. 2) is 0.

NUI (the source is the Kinect skeleton)
    One Hungarian assignment of target bones to the 20 joints on every metric;
    a joint that cannot drive a bone's rotation axes (or has fewer DOFs) is not
    a candidate for it.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field
from itertools import product

import numpy as np
from .lsap import linear_sum_assignment

from . import metrics
from .errors import MappingError
from .kinect import KinectSource
from .similarity import adjacency, similarity
from .templates import templates

INF = float("inf")
_BIG = 1e9
# Partitions of more bones than this are offered one prop shape, a copy of the
# partition (shape, levels, sides), instead of every rooted forest (286 for 8
# bones, 719 for 9, 4766 for 11: Catalan-like growth).
TEMPLATE_MAX_BONES = 8
# With --paper-euler, a partition whose bones' rotation alternatives combine to
# more than this uses every bone's own order (7 per 3-rotation bone multiply).
MAX_ORDER_COMBINATIONS = 2401

# A representative sequence per multiset of axes: the cost of a slot depends on
# its axis only, so sequences with the same letters cost the same.
_REPS = {}
for _s in metrics.EULER_SEQUENCES:
    _REPS.setdefault("".join(sorted(_s)), _s)


def blender_order(bone):
    """The bone's own Euler order in the rig map's convention, or ``"xyz"``.

    The rig map composes ``R = R_o0·R_o1·R_o2`` (:mod:`mapping.rigmap`);
    Blender's Euler mode ``"XYZ"`` applies x first, i.e. ``R = Rz·Ry·Rx``, so
    the bone's own order is the mode reversed (``XYZ`` -> ``"zyx"``, ``YXZ`` ->
    ``"zxy"``): then the value of slot ``k`` is the bone's F-curve of axis
    ``o[k]``, 1:1.  Quaternion and axis-angle bones have no Euler order.
    """
    mode = bone.rotation_mode.lower()
    if len(mode) == 3 and set(mode) == set("xyz"):
        return mode[::-1]
    return "xyz"


def _three_axis_options(bone, paper_euler=False):
    """Rotation sequences worth costing for a 3-rotation bone.

    By default only the bone's own Tait-Bryan order (:func:`blender_order`):
    every Tait-Bryan sequence costs the same (the cost of a slot depends on its
    axis letter only) and is regular at the rest pose (singular only at a middle
    angle of ±90°), while a proper-Euler sequence such as ``xyx`` is singular at
    rest (middle angle 0: the first and third axes coincide).  With
    ``paper_euler`` one proper-Euler sequence per other axis multiset is costed
    too, as the paper's templates do (Fig. 4's x, y, x).
    """
    own = blender_order(bone)
    if not paper_euler:
        return (own,)
    return (own,) + tuple(seq for key, seq in sorted(_REPS.items()) if key != "xyz")    # own first: wins ties


def _order_for(bone, rot):
    """Slot order of a 1- or 2-rotation bone: the bone's own order restricted
    to its rotation axes (so its slots are the bone's F-curves)."""
    return "".join(a for a in blender_order(bone) if a in rot)


@dataclass
class Binding:
    channel: str
    bone: str
    kind: str            # "rot" or "loc"
    axis: str
    slot: int | None     # rotation-order slot, None for location
    cost: float = 0.0
    gain: float = 1.0    # DOF unit per element unit (mapping.gains)
    unit: str = ""       # "deg/deg", "m/m", "deg/m" or "m/deg"
    gain_from: str = ""  # what the gain was derived from


@dataclass
class PartitionSolution:
    """Everything about one partition's best assignment."""
    bones: tuple
    cost: float
    terms: dict                       # metric -> weighted sum over the bones
    bone_terms: dict                  # bone -> metric -> weighted value
    bindings: list
    rotation_orders: dict
    prop: list = field(default_factory=list)   # source bones (template) with their target


def _hungarian(cost):
    c = np.where(np.isfinite(cost), cost, _BIG)
    rows, cols = linear_sum_assignment(c)
    total = float(cost[rows, cols].sum())
    if not np.isfinite(total) or (c[rows, cols] >= _BIG).any():
        return INF, rows, cols
    return total, rows, cols


class PartitionCoster:
    """Costs and solves partitions of one armature for one element set.

    Parameters
    ----------
    arm : Armature
    elements : ElementSet or None (NUI)
    options : MappingOptions
    kinds : tuple of "rot" / "loc"
        Which DOFs of each bone the partition must bind (P&O: both).
    exclude : dict bone -> set of channel ids
        Channels a bone may not use (besides the options' forbids).
    """

    def __init__(self, arm, elements, options, kinds=("rot", "loc"), channels=None):
        self.arm = arm
        self.opt = options
        self.w = options.weights
        self.kinds = kinds
        self.nui = options.mode == "nui"
        self.max_level = arm.max_level
        self._cache_topo = {}
        self._cache_elem = {}
        self._cache_cost = {}
        self._cache_nui_row = {}
        self._cache_nui_ns = {}
        if self.nui:
            self.kinect = KinectSource.load()
        else:
            self.channels = list(channels if channels is not None else elements.channels)
            self.max_range = elements.max_range
            self._range = np.array([c.range_cost(self.max_range) for c in self.channels])
        self.pins = {}
        for cid, bone, kind, axis in options.pins:
            self.pins.setdefault(bone, []).append((cid, kind, axis))
        self.forbid = {}
        for cid, bone in options.forbids:
            self.forbid.setdefault(bone, set()).add(cid)

    # ------------------------------------------------------------- helpers
    def dofs_of(self, bone):
        rot = bone.rot if "rot" in self.kinds else ()
        loc = bone.loc if "loc" in self.kinds else ()
        return rot, loc

    def count(self, bone):
        r, l = self.dofs_of(bone)
        return len(r) + len(l)

    def _structure(self, names):
        bones = sorted((self.arm[n] for n in names), key=lambda b: self.arm.index(b.name))
        idx = {b.name: i for i, b in enumerate(bones)}
        parents = tuple(idx.get(b.parent) for b in bones)
        base = min(b.level for b in bones)
        levels = tuple(b.level - base for b in bones)
        sides = tuple(b.side for b in bones)
        return bones, parents, levels, sides

    # ------------------------------------------------------------- public
    def cost(self, names):
        """Partition cost (float, ``inf`` when no source armature can drive it)."""
        key = frozenset(names)
        if key not in self._cache_cost:
            sol = self.solve(key, detail=False)
            self._cache_cost[key] = INF if sol is None else sol.cost
        return self._cache_cost[key]

    def solve(self, names, detail=True):
        bones, parents, levels, sides = self._structure(names)
        if self.nui:
            return self._solve_nui(bones, parents, levels, sides, detail)
        topo = self._topology(parents, levels, sides)
        elem = self._elements(bones)
        if elem is None:
            return None
        t_cost = topo[0]
        e_cost = elem[0]
        total = t_cost + e_cost
        if not detail:
            return PartitionSolution(tuple(b.name for b in bones), total, {}, {}, [], {})
        return self._detail(bones, parents, levels, sides, topo, elem, total)

    # ------------------------------------------------------------- topology
    def _topology(self, parents, levels, sides):
        key = (parents, levels, sides)
        if key in self._cache_topo:
            return self._cache_topo[key]
        m = len(parents)
        w = self.w
        has_split = any(sum(1 for p in parents if p == i) >= 2 for i in range(m))
        with_sides = any(s is not None for s in sides)
        a_t = adjacency(parents, m)
        lv_t = np.array(levels)[:, None]
        best = (INF, None, None, None)
        if m <= TEMPLATE_MAX_BONES:
            shapes = templates(m, sequential_only=not has_split, with_sides=with_sides)
        else:                           # a copy of the partition itself (the forests grow like Catalan numbers)
            shapes = [(parents, levels, sides)]
        for t_par, t_lv, t_sides in shapes:
            if m == 1:
                ns = np.zeros((1, 1))
            else:
                ns = 1.0 - similarity(a_t, adjacency(t_par, m), self.opt.iterations, self.opt.ns_scale)
            pic = np.abs(lv_t - np.array(t_lv)[None, :]) / self.max_level
            sym = np.array([[metrics.symmetry_cost(a, b) for b in t_sides] for a in sides])
            c = w["node"] * ns + w["chain"] * pic + w["symmetry"] * sym
            total, rows, cols = _hungarian(c)
            if total < best[0] - 1e-12:
                best = (total, cols, (t_par, t_lv, t_sides), (ns, pic, sym))
        self._cache_topo[key] = best
        return best

    # ------------------------------------------------------------- elements
    def _slot_rows(self, bone, seq, loc):
        """Cost rows (one per DOF slot) of a bone for a rotation sequence."""
        rows, slots = [], []
        nd = len(seq) + len(loc)
        w = self.w
        forbid = self.forbid.get(bone.name, set())
        pins = self.pins.get(bone.name, [])
        for i, a in enumerate(seq):
            ann = np.array([c.annoyance_cost("rot", a) for c in self.channels])
            rows.append((w["range"] * self._range + w["annoyance"] * ann) / nd)
            slots.append(("rot", a, i))
        for a in loc:
            ann = np.array([c.annoyance_cost("loc", a if c.axis else "L") for c in self.channels])
            rows.append((w["range"] * self._range + w["annoyance"] * ann) / nd)
            slots.append(("loc", a, None))
        rows = [r.copy() for r in rows]
        for r in rows:
            for j, c in enumerate(self.channels):
                if c.id in forbid:
                    r[j] = INF
        claimed = set()
        for cid, kind, axis in pins:
            if kind not in self.kinds:
                continue             # e.g. a position pin during the P|O rotation pass
            js = [j for j, c in enumerate(self.channels) if c.id == cid]
            if not js:
                continue
            hits = [k for k, s in enumerate(slots) if s[0] == kind and s[1] == axis and k not in claimed]
            if not hits:
                return None, None    # the pinned DOF does not exist (or not often enough) in this sequence
            keep = hits[0]
            claimed.add(keep)
            for k, r in enumerate(rows):
                if k == keep:
                    mask = np.full(len(self.channels), INF)
                    mask[js[0]] = r[js[0]]
                    rows[k] = mask
                else:
                    r[js[0]] = INF
        return rows, slots

    def _elements(self, bones):
        key = tuple((b.name if (b.name in self.pins or b.name in self.forbid) else None,) + self.dofs_of(b)
                    + (b.rotation_mode,) for b in bones)
        pinned_ids = {cid for v in self.pins.values() for cid, _, _ in v}
        if pinned_ids:
            key = key + (tuple(sorted(b.name for b in bones)),)
        if key in self._cache_elem:
            return self._cache_elem[key]
        options = []
        for b in bones:
            rot, _ = self.dofs_of(b)
            if len(rot) == 3:
                options.append(_three_axis_options(b, self.opt.paper_euler))
            elif rot:
                options.append((_order_for(b, rot),))
            else:
                options.append(("",))
        best = None
        nslots = sum(self.count(b) for b in bones)
        if nslots > len(self.channels):
            self._cache_elem[key] = None
            return None
        if math.prod(len(o) for o in options) > MAX_ORDER_COMBINATIONS:
            options = [o[:1] for o in options]       # each bone's own order (the first alternative)
        for combo in product(*options):
            rows, slots, owners, ok = [], [], [], True
            for bi, (b, seq) in enumerate(zip(bones, combo)):
                _, loc = self.dofs_of(b)
                r, s = self._slot_rows(b, seq, loc)
                if r is None:
                    ok = False
                    break
                rows += r
                slots += s
                owners += [bi] * len(s)
            if not ok:
                continue
            if rows:
                cost = np.vstack(rows)
                total, ri, ci = _hungarian(cost)
            else:
                cost, total, ri, ci = np.zeros((0, len(self.channels))), 0.0, np.array([], int), np.array([], int)
            if total < INF and (best is None or total < best[0] - 1e-12):
                best = (total, combo, slots, owners, ci, cost)
        self._cache_elem[key] = best
        return best

    # ------------------------------------------------------------- details
    def _detail(self, bones, parents, levels, sides, topo, elem, total):
        w = self.w
        t_cost, cols, tmpl, (ns, pic, sym) = topo
        e_cost, combo, slots, owners, ci, cmat = elem
        names = [b.name for b in bones]
        bone_terms = {n: {"node": 0.0, "coverage": 0.0, "range": 0.0, "annoyance": 0.0,
                          "chain": 0.0, "symmetry": 0.0} for n in names}
        for i, n in enumerate(names):
            j = cols[i]
            bone_terms[n]["node"] = w["node"] * float(ns[i, j])
            bone_terms[n]["chain"] = w["chain"] * float(pic[i, j])
            bone_terms[n]["symmetry"] = w["symmetry"] * float(sym[i, j])
        bindings = []
        for k, (kind, axis, slot) in enumerate(slots):
            ch = self.channels[ci[k]]
            b = bones[owners[k]]
            nd = self.count(b)
            r = w["range"] * ch.range_cost(self.max_range) / nd
            a = w["annoyance"] * ch.annoyance_cost(kind, axis if (kind == "rot" or ch.axis) else "L") / nd
            bone_terms[b.name]["range"] += r
            bone_terms[b.name]["annoyance"] += a
            bindings.append(Binding(ch.id, b.name, kind, axis, slot, r + a))
        orders = {b.name: seq for b, seq in zip(bones, combo) if seq}
        t_par, t_lv, t_sides = tmpl
        inv = {int(cols[i]): names[i] for i in range(len(names))}
        prop = []
        for j in range(len(t_par)):
            tgt = inv.get(j)
            prop.append({"id": j, "parent": t_par[j], "level": int(t_lv[j]), "side": t_sides[j], "target": tgt,
                         "elements": [bd.channel for bd in bindings if bd.bone == tgt]})
        terms = {}
        for bt in bone_terms.values():
            for k2, v in bt.items():
                terms[k2] = terms.get(k2, 0.0) + v
        return PartitionSolution(tuple(names), total, terms, bone_terms, bindings, orders, prop)

    # ------------------------------------------------------------- NUI
    def _nui_row(self, b, level, side):
        """Per Kinect joint: (cost without node similarity, (terms, bindings) or None), cached by bone shape."""
        rot, loc = self.dofs_of(b)
        forbid = self.forbid.get(b.name, set())
        key = (rot, loc, level, side, frozenset(j for j in self.kinect.names if j in forbid))
        hit = self._cache_nui_row.get(key)
        if hit is not None:
            return hit
        k, w = self.kinect, self.w
        base = np.full(len(k.names), INF)
        parts = [None] * len(k.names)
        for j, jn in enumerate(k.names):
            cra = k.cra(jn, rot, loc, w)
            if cra is None or jn in forbid:
                continue
            doc = metrics.dof_coverage(rot, loc, k.rot_axes(jn), ("x", "y", "z"))
            pic = metrics.position_in_chain(level, k.level[jn], self.max_level)
            sym = metrics.symmetry_cost(side, k.side[jn])
            terms = {"coverage": w["coverage"] * doc, "range": cra[0], "annoyance": cra[1],
                     "chain": w["chain"] * pic, "symmetry": w["symmetry"] * sym}
            parts[j] = (terms, cra[2])
            base[j] = sum(terms.values())
        self._cache_nui_row[key] = (base, parts)
        return base, parts

    def _nui_similarity(self, parents):
        ns = self._cache_nui_ns.get(parents)
        if ns is None:
            m = len(parents)
            k = self.kinect
            ns = np.zeros((1, len(k.names))) if m == 1 else \
                1.0 - similarity(adjacency(parents, m), k.adj, self.opt.iterations, self.opt.ns_scale)
            self._cache_nui_ns[parents] = ns
        return ns

    def _solve_nui(self, bones, parents, levels, sides, detail):
        k = self.kinect
        w = self.w
        m = len(bones)
        if m > len(k.names):
            return None
        ns = self._nui_similarity(parents)
        node_w = w["node"] * self.opt.nui_node_boost
        rows = [self._nui_row(b, levels[i], sides[i]) for i, b in enumerate(bones)]
        with np.errstate(invalid="ignore", over="ignore"):
            cost = np.vstack([base + node_w * ns[i] for i, (base, _) in enumerate(rows)])
        cost = np.where(np.isnan(cost), INF, cost)
        total, ri, ci = _hungarian(cost)
        if total == INF:
            return None
        if not detail:
            return PartitionSolution(tuple(b.name for b in bones), total, {}, {}, [], {})
        bone_terms, bindings, orders, terms = {}, [], {}, {}
        for i, j in zip(ri, ci):
            b = bones[i]
            t, binds = rows[i][1][j]
            t = {"node": node_w * ns[i, j], **t}
            bone_terms[b.name] = {kk: float(v) for kk, v in t.items()}
            for kk, v in t.items():
                terms[kk] = terms.get(kk, 0.0) + float(v)
            rot, _ = self.dofs_of(b)
            if rot:
                orders[b.name] = _order_for(b, rot) if len(rot) < 3 else blender_order(b)
            order = orders.get(b.name, "")
            for kind, axis, cid, c in binds:
                bindings.append(Binding(cid, b.name, kind, axis, order.index(axis) if kind == "rot" else None, c))
        prop = [{"id": int(j), "joint": k.names[j], "target": bones[i].name} for i, j in zip(ri, ci)]
        return PartitionSolution(tuple(b.name for b in bones), total, terms, bone_terms, bindings, orders, prop)


def check_coverable(arm, elements, options, kinds):
    """Raise :class:`MappingError` for a bone no element set could drive at once."""
    if options.mode == "nui":
        return
    n = len(elements.channels)
    for b in arm.bones:
        d = (len(b.rot) if "rot" in kinds else 0) + (len(b.loc) if "loc" in kinds else 0)
        if d > n:
            raise MappingError(
                f"bone {b.name!r} has {d} DOFs to drive at once but only {n} element channels are available: "
                f"add elements, use --po to drive rotation and position separately, or leave it out with --bones")
