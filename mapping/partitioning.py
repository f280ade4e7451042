"""Partitioning of the target armature into candidate decompositions.

Lamberti et al. 2018, §4.1.2: on every weakly connected component, a depth-first
walk from every bone groups consecutive related bones into partitions whose DOF
total stays within *MaxDofsInPartition* and whose size stays within
*MaxBonesInPartition*; both parameters are swept from their upper to their lower
bound, duplicates are removed, and the per-component *partial decompositions*
are combined by a Cartesian product.  At split bones (two or more children) the
walk branches (depth paths, a breadth set, the split bone alone), and the
symmetry rules keep .L/.R children together with their parent or all apart.
The exact rules are those of the original implementation as documented in
``original-system.md`` §3.1 (they reproduce the paper's 3 and 8 decompositions
of Fig. 3); they are restated in ``docs/mapping.md``.

The walk is deterministic, so the decompositions reachable from a walk state
depend only on the set of bones still to visit (after a branch the open
partition is always closed).  :class:`Walker` memoises on that set, which lets
:func:`best_by_count` find the cheapest decomposition for every partition count
without listing the (exponentially many) decompositions of a large rig, and
:func:`enumerate_decompositions` list them when the list is small.

Parameters common to the functions here
---------------------------------------
arm : mapping.armature.Armature
count : callable(Bone) -> int
    DOFs a bone puts in a partition (rot + loc for P&O, rot only for P|O).
capacity : int
    The number of elements (upper bound of MaxDofsInPartition).
symmetric : bool
    Apply the .L/.R rules (paper: "consider symmetries").
"""
from __future__ import annotations

import random
from functools import lru_cache


class Walker:
    """The walk on one weakly connected component for one start bone and one
    (MaxDofs, MaxBones) pair.

    Internally bones are positions in the walk's DFS ``order`` and sets of
    bones are integer bitmasks over those positions.
    """

    def __init__(self, ctx, start, max_dofs, max_bones, budget=None):
        self.ctx = ctx
        self.budget = budget
        self.max_dofs = max_dofs
        self.max_bones = max_bones
        (self.order, self.dofs, self.split, self.sided, self.left, self.right, self.level,
         self.nbr, self.nbr_list, self.part_cache, self.level_masks) = ctx.walk_arrays(start)
        self.full = (1 << len(self.order)) - 1
        self._memo = {}
        self._started = 0           # states entered (the memo fills only as they return)
        # each state walks the rest of the component: fewer of them on a huge one
        self.state_cap = max(2, min(STATE_CAP, STATE_BONES // max(1, len(self.order))))

    def _names(self, idxs):
        """Partition (tuple of positions) -> bitmask (the algebras' currency)."""
        m = 0
        for i in idxs:
            m |= 1 << i
        return m

    def names_of(self, mask):
        """Bitmask -> frozenset of bone names (cached per start bone)."""
        fs = self.part_cache.get(mask)
        if fs is None:
            fs = frozenset(self.order[i] for i in self._bits(mask))
            self.part_cache[mask] = fs
        return fs

    @staticmethod
    def _bits(mask):
        while mask:
            low = mask & -mask
            yield low.bit_length() - 1
            mask ^= low

    def release(self):
        """Drop the memo (the results already returned stay valid)."""
        self._memo = {}
        self._started = 0

    # -- the walk ------------------------------------------------------------
    def run(self, alg, mask=None):
        """Evaluate the walk from ``mask`` (bones still to visit) with an
        algebra ``alg`` (see :class:`Enumerate`, :class:`MinByCount`)."""
        if mask is None:
            mask = self.full
        key = (id(alg), mask)
        if key not in self._memo:
            self._started += 1
            self._memo[key] = self._walk(alg, mask)
        return self._memo[key]

    def _walk(self, alg, mask):
        part, free, closed = (), self.max_dofs, []
        dofs, nbr, bud = self.dofs, self.nbr, self.budget
        while mask:
            if bud is not None:
                bud.left -= 1
            b = (mask & -mask).bit_length() - 1
            d = dofs[b]
            if not self.split[b]:                           # sequential bone
                if not part or (nbr[part[-1]] >> b & 1 and free - d >= 0 and len(part) < self.max_bones):
                    part, free = part + (b,), free - d
                else:
                    closed.append(self._names(part))
                    part, free = (b,), self.max_dofs - d
                mask &= ~(1 << b)
                continue
            # split bone
            if part and (free - d < 0 or len(part) >= self.max_bones or not nbr[part[-1]] >> b & 1
                         or (self.ctx.symmetric and self.sided[part[-1]])):
                closed.append(self._names(part))
                part, free = (), self.max_dofs
                continue
            part, free = part + (b,), free - d
            mask &= ~(1 << b)
            branches = []
            if bud is not None and (self._started >= self.state_cap or bud.left <= 0):
                first = self._depth_paths(b, mask, part, free, first_only=True)
                if first:
                    pm = 0
                    for p in first[0]:
                        pm |= 1 << p
                    first = (part + tuple(first[0]), mask & ~pm)
                else:
                    bset = self._breadth_set(b, mask, part, free)
                    first = None if bset is None else (part + tuple(self._bits(bset)), mask & ~bset)
                if first is not None:                       # bounded: follow the first branch only,
                    bud.cut = True                          # in this loop (no recursion, any rig depth)
                    p, mask = first
                    closed.append(self._names(p))
                    part, free = (), self.max_dofs
                    continue
            else:
                for path in self._depth_paths(b, mask, part, free):
                    pm = 0
                    for p in path:
                        pm |= 1 << p
                    branches.append((part + tuple(path), mask & ~pm))
                bset = self._breadth_set(b, mask, part, free)
                if bset is not None:
                    branches.append((part + tuple(self._bits(bset)), mask & ~bset))
            if branches:
                branches.append((part, mask))               # the split bone alone
                alts = [alg.prepend(self, closed + [self._names(p)], self.run(alg, m)) for p, m in branches]
                return alg.union(alts)
            closed.append(self._names(part))
            part, free = (), self.max_dofs
        if part:
            closed.append(self._names(part))
        return alg.prepend(self, closed, alg.unit())

    def _depth_paths(self, b, mask, part, free, first_only=False):
        """Maximal simple paths from b's unvisited neighbours (§3.1 step 1);
        with ``first_only`` just the first of them (the greedy descent)."""
        out, dofs, np_ = [], self.dofs, len(part)

        bud = self.budget

        def grow(path, used, fr):
            if bud is not None:
                bud.left -= 1
            ext = False
            if np_ + len(path) + 1 < self.max_bones:
                for n in self.nbr_list[path[-1]]:
                    if mask >> n & 1 and not used >> n & 1 and fr - dofs[n] >= 0:
                        ext = True
                        grow(path + [n], used | (1 << n), fr - dofs[n])
                        if first_only:
                            return
            if not ext:
                out.append(path)

        pmask = 0
        for p in part:
            pmask |= 1 << p
        if np_ + 1 >= self.max_bones:
            return out
        for n in self.nbr_list[b]:
            if not mask >> n & 1 or pmask >> n & 1:
                continue
            if self.ctx.symmetric and self.sided[n]:
                continue
            if free - dofs[n] >= 0:
                grow([n], pmask | (1 << n), free - dofs[n])
                if first_only and out:
                    break
        return out

    def _breadth_set(self, b, mask, part, free):
        """The last accepted breadth-first set around b (§3.1 step 2), as a mask.

        Sets only grow, so once one exceeds the free DOFs or MaxBones no later
        one can be accepted and the growth stops there.
        """
        cur = self.nbr[b] & mask
        room = self.max_bones - len(part)
        best, steps, cap = None, 0, None
        while cur:
            members = list(self._bits(cur))
            if len(members) > room or sum(self.dofs[x] for x in members) > free:
                break
            if not self.ctx.symmetric or (sum(self.left[x] for x in members) == sum(self.right[x] for x in members)):
                best = cur
            steps += 1
            if cap is None:          # max level of the remaining bones, the original's bound
                cap = next(lv for lv, m in self.level_masks if m & mask) + 1
            if steps >= cap:
                break
            grown = cur
            for x in members:
                grown |= self.nbr[x] & mask
            if grown == cur:
                break
            cur = grown
        if best is None or bin(best).count("1") < 2:
            return None
        return best


class _Context:
    """Graph facts shared by all walks on one armature."""

    def __init__(self, arm, count, symmetric):
        self.arm = arm
        self.symmetric = symmetric
        names = arm.names
        self.dofs = {b.name: count(b) for b in arm.bones}
        self.level = {b.name: b.level for b in arm.bones}
        self.side = {b.name: b.side for b in arm.bones}
        self.sided = {n: s is not None for n, s in self.side.items()}
        self.nchildren = {n: len(arm.children(n)) for n in names}
        # Out-edges in insertion order: per bone in list order, per child,
        # both directions (original-system.md §1 "Graph").
        out = {n: [] for n in names}
        for b in arm.bones:
            for c in arm.children(b.name):
                if c not in out[b.name]:
                    out[b.name].append(c)
                if b.name not in out[c]:
                    out[c].append(b.name)
        self.out = out
        self.adj = {n: frozenset(v) for n, v in out.items()}

    @lru_cache(maxsize=None)
    def walk_arrays(self, start):
        """Per start bone: the DFS order and per-position facts, shared by the
        walkers of every (MaxDofs, MaxBones) pair."""
        order = self.dfs_order(start)
        pos = {b: i for i, b in enumerate(order)}
        nbr, nbr_list = [], []
        for b in order:
            lst = [pos[n] for n in self.out[b] if n in pos]
            m = 0
            for i in lst:
                m |= 1 << i
            nbr.append(m)
            nbr_list.append(lst)
        by_level = {}
        for i, b in enumerate(order):
            by_level[self.level[b]] = by_level.get(self.level[b], 0) | 1 << i
        level_masks = sorted(by_level.items(), reverse=True)      # (level, mask), deepest first
        return (order, [self.dofs[b] for b in order], [self.nchildren[b] > 1 for b in order],
                [self.sided[b] for b in order], [self.side[b] == "L" for b in order],
                [self.side[b] == "R" for b in order], [self.level[b] for b in order], nbr, nbr_list, {},
                level_masks)

    @lru_cache(maxsize=None)
    def dfs_order(self, start):
        """Preorder DFS from ``start`` in out-edge order, DOF-bearing bones only."""
        seen, order, stack = set(), [], [start]
        while stack:
            n = stack.pop()
            if n in seen:
                continue
            seen.add(n)
            if self.dofs[n] > 0:
                order.append(n)
            stack.extend(reversed([m for m in self.out[n] if m not in seen]))
        return tuple(order)


# ------------------------------------------------------------------ algebras

class Enumerate:
    """Sets of decompositions; a decomposition is a frozenset of frozensets."""

    def unit(self):
        return frozenset([frozenset()])

    def prepend(self, walker, parts, result):
        ps = frozenset(walker.names_of(p) for p in parts)
        return frozenset(ps | d for d in result)

    def union(self, results):
        out = set()
        for r in results:
            out |= r
        return frozenset(out)


class MinByCount:
    """For every partition count k, the cheapest decomposition: {k: (cost, parts)}.

    ``part_cost(frozenset_of_names) -> float`` (``inf`` when infeasible) is
    cached by the caller.
    """

    def __init__(self, part_cost):
        self.part_cost = part_cost
        self._cost = {}

    def unit(self):
        return {0: (0.0, None)}

    def prepend(self, walker, parts, result):
        """Parts are kept as a linked list of (walker, masks) nodes; names are
        resolved only for the winners (:func:`unroll`)."""
        if not parts:
            return result
        cache = self._cost.get(id(walker.part_cache))
        if cache is None:
            cache = self._cost[id(walker.part_cache)] = {}
        c = 0.0
        bud = walker.budget
        for p in parts:
            v = cache.get(p)
            if v is None:
                v = cache[p] = self.part_cost(walker.names_of(p))
                if bud is not None:
                    bud.left -= COST_STEPS
            c += v
        if bud is not None:
            bud.left -= len(result)
        if c == float("inf"):
            return {}
        k0 = len(parts)
        node = (walker, tuple(parts))
        return {k + k0: (v + c, (node, ps)) for k, (v, ps) in result.items()}

    @staticmethod
    def unroll(linked):
        """Linked parts -> tuple of frozensets of bone names."""
        out = []
        while linked:
            (walker, masks), linked = linked
            out += [walker.names_of(m) for m in masks]
        return tuple(out)

    def union(self, results):
        out = {}
        for r in results:
            for k, (v, ps) in r.items():
                if k not in out or v < out[k][0] - 1e-12:
                    out[k] = (v, ps)
        return out


# ------------------------------------------------------------------ sweeps

# Walk steps (one per bone the walk passes, per visited state, per depth-path
# extension, per partition-count entry carried, COST_STEPS per partition costed)
# that the walks of one component may take.  The walk's states multiply at split
# bones when a partition may hold many bones (the Kinect skeleton's capacity of
# 27, kits with many channels), and every start bone and (MaxDofs, MaxBones)
# pair walks anew, so without a bound the sweep grows beyond minutes on a
# 35-bone shark.  Within the bounds nothing changes; past STATE_CAP a walk
# follows only the first branch of each further split (one of the walk's own
# branches, so every decomposition found is still a candidate of the paper's
# sweep), and past STEP_BUDGET no further walk is started.
STEP_BUDGET = 120_000
# Walk states (memoised to-visit sets) one walk may branch into before it
# follows only the first branch at each further split bone.
STATE_CAP = 24
# ... and at most this many states x bones per walk (a 4000-bone rig: 6 states).
STATE_BONES = 24_000
# Steps charged for costing a new partition (a Hungarian assignment or more).
COST_STEPS = 200
# A sweep of more walks x bones than this is walked in a spread order (below).
SPREAD_ABOVE = 20_000


def _dof_classes(dofs, capacity, dof_low):
    """MaxDofs values from ``capacity`` down to ``dof_low`` that give distinct walks.

    The walk compares MaxDofs only with sums of bone DOF counts (a partition's
    DOFs plus the next bone's, or a breadth set's), so two values with no such
    sum between them give the same walk: one representative per class, the
    largest (the first the paper's downward sweep meets).  Exact: the set of
    decompositions does not change.
    """
    reach = 1                        # bit s set: s is a sum of some of the bones' DOF counts
    top = (1 << (capacity + 1)) - 1
    for d in dofs:
        if d > 0:
            reach = (reach | (reach << d)) & top
            if reach == top:
                break
    # going down, md starts a new class exactly when md + 1 is a reachable sum
    return [md for md in range(capacity, dof_low - 1, -1) if md == capacity or reach >> (md + 1) & 1]


def _spread_order(n):
    """range(n) in a fixed pseudo-random order (seeded: the same on every run)."""
    order = list(range(n))
    random.Random(n).shuffle(order)
    return order


def _sweeps(ctx, comp, capacity, dof_low):
    """(start, MaxDofs, MaxBones) triples of §4.1.2 for one component.

    MaxBones above the most bones that MaxDofs can hold gives the same walk as
    one more than that number, and MaxDofs values between two reachable DOF sums
    give the same walk (:func:`_dof_classes`), so the sweep skips those (it never
    changes the set of decompositions, only the work).  A large sweep (more than
    :data:`SPREAD_ABOVE` walks x bones) comes in a spread order: the paper's
    first walk (largest MaxDofs and MaxBones), the finest one (MaxBones 1: every
    bone alone), then the others in a fixed pseudo-random order, so that a sweep
    bounded by :data:`STEP_BUDGET` has seen many starts and sizes.
    """
    bearing = [b for b in comp if ctx.dofs[b] > 0]
    if not bearing:
        return []
    small = sorted(ctx.dofs[b] for b in bearing)
    pairs = []
    for max_dofs in _dof_classes(small, capacity, dof_low):
        fit, acc = 0, 0
        for d in small:
            if acc + d > max_dofs:
                break
            acc, fit = acc + d, fit + 1
        top = min(len(bearing), fit + 1)
        pairs += [(max_dofs, max_bones) for max_bones in range(top, 0, -1)]
    triples = [(s, md, mb) for s in bearing for md, mb in pairs]
    if len(triples) * len(bearing) > SPREAD_ABOVE:
        # the paper's first walk, then the finest (every bone alone: feasible whenever a
        # decomposition is), then the rest spread
        first, finest = triples[0], triples[len(pairs) - 1]
        rest = [t for t in triples[1:] if t != finest]
        triples = [first, finest] + [rest[i] for i in _spread_order(len(rest))]
    return triples


class _Budget:
    """Walk steps left for one component (shared by its walkers)."""

    def __init__(self, steps):
        self.left = steps
        self.walks = 0
        self.cut = False


def component_walkers(arm, count, capacity, symmetric, budget=None, notes=None):
    """Per weakly connected component (with DOF-bearing bones): its walkers,
    made one at a time; the walks stop when the component's step budget
    (``budget``, default :data:`STEP_BUDGET`) is spent.

    ``notes`` (a list) receives one line per component whose walk was bounded.
    """
    ctx = _Context(arm, count, symmetric)
    bearing_all = [b for b in arm.bones if count(b) > 0]
    dof_low = max((count(b) for b in bearing_all), default=0)
    steps = STEP_BUDGET if budget is None else budget

    def walkers(comp, triples):
        bud = _Budget(steps)
        for s, md, mb in triples:
            if bud.left <= 0 and bud.walks:
                break
            bud.walks += 1
            yield Walker(ctx, s, md, mb, bud)
        if (bud.cut or bud.walks < len(triples)) and notes is not None:
            notes.append(f"the partition walk on the component of {comp[0]!r} was bounded: {bud.walks} of "
                         f"{len(triples)} walks, {steps} steps (a large rig or many channels; narrow it with "
                         f"--bones for the full search)")

    comps = []
    for comp in arm.components():
        triples = _sweeps(ctx, comp, capacity, dof_low)
        if triples:
            comps.append(walkers(comp, triples))
    return comps


def enumerate_decompositions(arm, count, capacity, symmetric, limit=None):
    """All candidate decompositions (sets of partitions), deduplicated.

    Returns a list of decompositions, each a tuple of partitions (tuples of bone
    names in armature order), partitions sorted by their first bone; the list is
    in a stable order.  ``limit`` caps the Cartesian product (``None``: no cap);
    a :class:`OverflowError` is raised when the cap is exceeded.  On a sweep
    bounded by the step budget (:func:`component_walkers`) the list holds the
    decompositions of the walks made.
    """
    alg = Enumerate()
    per_comp = []
    for walkers in component_walkers(arm, count, capacity, symmetric):
        seen = set()
        for w in walkers:
            seen |= w.run(alg)
            w.release()
            if limit is not None and len(seen) > limit:
                raise OverflowError(f"more than {limit} partial decompositions on one component")
        per_comp.append(sorted(seen, key=lambda d: _dkey(arm, d)))
    total = 1
    for c in per_comp:
        total *= len(c)
    if limit is not None and total > limit:
        raise OverflowError(f"{total} decompositions (more than {limit})")
    out = [()]
    for c in per_comp:
        out = [a + tuple(_sorted_parts(arm, d)) for a in out for d in c]
    return [tuple(_sorted_parts(arm, d)) for d in out]


def _sorted_parts(arm, d):
    return sorted((tuple(sorted(p, key=arm.index)) for p in d), key=lambda p: arm.index(p[0]))


def _dkey(arm, d):
    return (len(d), [tuple(arm.index(n) for n in p) for p in _sorted_parts(arm, d)])


def best_by_count(arm, count, capacity, symmetric, part_cost, notes=None):
    """Per component, {k: (cost, parts)}: the cheapest partial decomposition
    with k partitions, over every walk of the sweep (no enumeration).

    ``notes`` (a list) receives a line per component whose sweep was bounded
    (:func:`_sweeps`)."""
    alg = MinByCount(part_cost)
    out = []
    for walkers in component_walkers(arm, count, capacity, symmetric, notes=notes):
        table = {}
        for w in walkers:
            table = alg.union([table, w.run(alg)])
            w.release()
        out.append({k: (v, alg.unroll(ps)) for k, (v, ps) in table.items()})
    return out
