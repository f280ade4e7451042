"""Automatic mapping: from an armature and elements to configurations.

Lamberti et al. 2018, §4.1.5.  A decomposition's cost is the sum of its
partition costs (:mod:`mapping.assignment`) plus the partition-count term
(eq. 7), which every bone pays: ``w_PAC * N * k / K`` for ``k`` partitions, ``N``
DOF-bearing bones and ``K`` the most partitions of any candidate decomposition.
Since that term depends on ``k`` alone, the search needs, per component, only
the cheapest partial decomposition for each partition count
(:func:`mapping.partitioning.best_by_count`), which are then combined by a
min-plus convolution over components — the same optimum as costing the full
Cartesian product, without listing it.

When the armature's DOFs fit the elements at once, there is one configuration
(paper §3: partitions are explored only "when the number of available interface
elements is lower than the number of DOFs to be controlled").

P|O: orientation DOFs are partitioned against the motors and gyros and mapped
first; then each configuration takes the position DOFs of its own bones on the
elements it leaves unused, and the position DOFs left over are partitioned and
mapped on all elements as position configurations (paper §4.1.5).
"""
from __future__ import annotations

from dataclasses import dataclass, field

from .assignment import INF, PartitionCoster, check_coverable
from .kinect import KinectSource
from .errors import MappingError
from .gains import assign_gains
from .partitioning import best_by_count, enumerate_decompositions
from .configuration import Configuration, make_configuration, unique_phrases  # noqa: F401  (re-exported)


@dataclass
class Decomposition:
    partitions: tuple
    base: float
    cost: float

    @property
    def k(self):
        return len(self.partitions)


@dataclass
class MappingResult:
    armature: object
    elements: object
    options: object
    configurations: list
    total_cost: float
    candidates: int | None = None    # decompositions in the candidate space, when counted
    notes: list = field(default_factory=list)


# ------------------------------------------------------------------ helpers

def _capacity(elements, options, kinds):
    if options.mode == "nui":
        return KinectSource.load().capacity
    if kinds == ("rot",):
        return len(elements.rotational)
    return len(elements.channels)


def _combine(per_comp):
    """Min-plus convolution of per-component {k: (cost, parts)} tables."""
    acc = {0: (0.0, ())}
    for table in per_comp:
        nxt = {}
        for k1, (c1, p1) in acc.items():
            for k2, (c2, p2) in table.items():
                k, c = k1 + k2, c1 + c2
                if k not in nxt or c < nxt[k][0] - 1e-12:
                    nxt[k] = (c, p1 + p2)
        acc = nxt
    return acc


def _pac(options, n_bones, k, k_max):
    return options.weights["partitions"] * n_bones * (k / k_max if k_max else 0.0)


def _bearing(arm, coster):
    return [b.name for b in arm.bones if coster.count(b) > 0]


def _fits_at_once(arm, coster, capacity, options):
    names = _bearing(arm, coster)
    total = sum(coster.count(arm[n]) for n in names)
    if options.mode == "nui" and len(names) > len(KinectSource.load().names):
        return False
    return 0 < total <= capacity


def _decompose(arm, coster, capacity, options, notes=None):
    """Best decomposition of the bones that ``coster`` counts: (parts, base, pac, K)."""
    names = _bearing(arm, coster)
    if not names:
        return (), 0.0, 0.0, 0
    if _fits_at_once(arm, coster, capacity, options):
        c = coster.cost(frozenset(names))
        if c < INF:
            return (tuple(names),), c, 0.0, 1
    per_comp = best_by_count(arm, coster.count, capacity, options.symmetry, coster.cost, notes=notes)
    n_comps = sum(1 for c in arm.components() if any(coster.count(arm[b]) for b in c))
    if len(per_comp) != n_comps or any(not t for t in per_comp):
        raise MappingError(_uncoverable_message(arm, coster, options))
    k_max = sum(max(t) for t in per_comp)
    table = _combine(per_comp)
    n = len(names)
    best = None
    for k in sorted(table):
        c, parts = table[k]
        total = c + _pac(options, n, k, k_max)
        if best is None or total < best[0] - 1e-9:
            best = (total, k, c, parts)
    total, k, c, parts = best
    return tuple(tuple(sorted(p, key=arm.index)) for p in parts), c, total - c, k_max


def _uncoverable_message(arm, coster, options):
    if options.mode == "nui":
        k = KinectSource.load()
        for b in arm.bones:
            rot, loc = coster.dofs_of(b)
            if (rot or loc) and all(k.cra(j, rot, loc, options.weights) is None for j in k.names):
                return (f"no Kinect joint can drive bone {b.name!r} (rotation {''.join(rot) or '-'}): "
                        f"use --mode tui+nui or leave it out with --bones")
    if options.pins or options.forbids:
        return "no decomposition of the armature can be driven by these elements (check pins and forbidden pairings)"
    return "no decomposition of the armature can be driven by these elements: add elements or leave bones out with --bones"


def _add_pac(configs, arm, parts_pac, n_bones):
    if not n_bones:
        return
    per_bone = parts_pac / n_bones
    for c in configs:
        for b in c.bones:
            c.bone_terms[b]["partitions"] = per_bone
        c.terms["partitions"] = per_bone * len(c.bones)
        c.cost += per_bone * len(c.bones)


# ------------------------------------------------------------------ solve

def solve(arm, elements, options):
    """Map an armature onto elements; returns a :class:`MappingResult`.

    Raises :class:`MappingError` when no configuration can drive some bone, or
    when the rig is beyond this machine's memory (with the ``--bones`` advice).
    """
    try:
        return _solve(arm, elements, options)
    except (MemoryError, RecursionError):
        raise MappingError(f"armature {arm.name!r} ({len(arm.bones)} bones, {arm.dof_count} DOFs) is beyond what "
                           f"this machine can map at once: map a part of it with --bones") from None


def _solve(arm, elements, options):
    if not any(b.dofs for b in arm.bones):
        raise MappingError(f"armature {arm.name!r} has no bone with a controllable DOF")
    notes = list(getattr(elements, "notes", ()))
    if not options.po:
        kinds = ("rot", "loc")
        check_coverable(arm, elements, options, kinds)
        coster = PartitionCoster(arm, elements, options, kinds)
        cap = _capacity(elements, options, kinds)
        parts, base, pac, _ = _decompose(arm, coster, cap, options, notes)
        configs = [make_configuration(arm, coster.solve(p), "rot+loc") for p in parts]
        _add_pac(configs, arm, pac, sum(len(p) for p in parts))
    else:
        configs = _solve_po(arm, elements, options, notes)
    unique_phrases(configs)
    assign_gains(arm, elements, configs, options.gains)
    total = sum(c.cost for c in configs)
    return MappingResult(arm, elements, options, configs, total, notes=list(dict.fromkeys(notes)))


def _solve_po(arm, elements, options, notes):
    nui = options.mode == "nui"
    all_coster = PartitionCoster(arm, elements, options, ("rot", "loc"))
    cap_all = _capacity(elements, options, ("rot", "loc"))
    rot_coster = PartitionCoster(arm, elements, options, ("rot",))
    cap_rot = _capacity(elements, options, ("rot",))
    total_rot = sum(len(b.rot) for b in arm.bones)
    if total_rot and not nui and cap_rot == 0:
        raise MappingError("P|O maps rotations onto motors and gyros, and none was given")
    # One configuration when everything fits (reference §2's P|O test).
    if (_fits_at_once(arm, rot_coster, cap_rot, options) or total_rot == 0) and \
            _fits_at_once(arm, all_coster, cap_all, options):
        names = frozenset(b.name for b in arm.bones if b.dofs)
        sol = all_coster.solve(names)
        if sol is not None:
            return [make_configuration(arm, sol, "rot+loc")]
    check_coverable(arm, elements, options, ("rot",))
    check_coverable(arm, elements, options, ("loc",))
    configs = []
    heavy = max((len(b.rot) for b in arm.bones), default=0)
    if not nui and heavy > cap_rot:
        notes.append(f"a bone has {heavy} rotations but only {cap_rot} motors/gyros are given: "
                     f"its other rotations use other elements")
        cap_rot = heavy
    if total_rot:
        parts, base, pac, _ = _decompose(arm, rot_coster, cap_rot, options, notes)
        configs = [make_configuration(arm, rot_coster.solve(p), "rot") for p in parts]
        _add_pac(configs, arm, pac, sum(len(p) for p in parts))
    placed = set()
    if not nui:
        for c in configs:
            loc_bones = [b for b in c.bones if arm[b].loc]
            if not loc_bones:
                continue
            used = {bd.channel for bd in c.bindings}
            free = [ch for ch in elements.channels if ch.id not in used]
            take = []
            for b in loc_bones:          # as many whole bones as the free channels hold
                if sum(len(arm[x].loc) for x in take) + len(arm[b].loc) <= len(free):
                    take.append(b)
            if not take:
                continue
            loc_coster = PartitionCoster(arm, elements, options, ("loc",), channels=free)
            sol = loc_coster.solve(frozenset(take))
            if sol is None:
                continue
            c.bindings += sol.bindings
            for b in take:
                for k, v in sol.bone_terms[b].items():
                    if k in ("range", "annoyance", "coverage"):
                        c.bone_terms[b][k] = c.bone_terms[b].get(k, 0.0) + v
            for k in ("range", "annoyance", "coverage"):
                c.terms[k] = c.terms.get(k, 0.0) + sol.terms.get(k, 0.0)
            c.cost += sol.terms.get("range", 0.0) + sol.terms.get("annoyance", 0.0)
            c.controls = "rot+loc"
            placed |= set(take)
    rest = [b for b in arm.bones if b.loc and b.name not in placed]
    if rest:
        from dataclasses import replace
        from .armature import Armature
        sub = Armature(arm.name, tuple(b if b.name not in placed else replace(b, loc=()) for b in arm.bones))
        loc_coster = PartitionCoster(sub, elements, options, ("loc",))
        parts, base, pac, _ = _decompose(sub, loc_coster, cap_all, options, notes)
        lconf = [make_configuration(sub, loc_coster.solve(p), "loc") for p in parts]
        _add_pac(lconf, sub, pac, sum(len(p) for p in parts))
        configs += lconf
    return configs


def list_decompositions(arm, elements, options, limit=5000):
    """Every candidate decomposition of the partitioning with its cost, best first.

    In P|O the orientation decompositions are listed.  Raises
    :class:`MappingError` when more than ``limit`` decompositions exist.
    """
    kinds = ("rot",) if options.po else ("rot", "loc")
    check_coverable(arm, elements, options, kinds)
    coster = PartitionCoster(arm, elements, options, kinds)
    cap = _capacity(elements, options, kinds)
    names = _bearing(arm, coster)
    if _fits_at_once(arm, coster, cap, options):
        c = coster.cost(frozenset(names))
        if c < INF:
            return [Decomposition((tuple(names),), c, c)]
    try:
        decs = enumerate_decompositions(arm, coster.count, cap, options.symmetry, limit=limit)
    except OverflowError as e:
        raise MappingError(f"too many candidate decompositions to list ({e}); "
                           f"narrow the rig with --bones or drop --decompositions") from None
    k_max = max((len(d) for d in decs), default=0)
    n = len(names)
    out = []
    for d in decs:
        base = sum(coster.cost(frozenset(p)) for p in d)
        out.append(Decomposition(d, base, base + _pac(options, n, len(d), k_max)))
    out.sort(key=lambda d: (d.cost, d.k))
    return out
