"""Optimality: on small armatures the solver's cost equals an exhaustive search
of the same candidate space — every decomposition the partitioning produces ×
every source armature template (every labelled forest of the partition's size,
every split side labelling, every target-to-source bijection) × every element
association (every Euler/Tait-Bryan sequence, every injective channel choice).

The exhaustive search here shares no code with the solver beyond the metric
definitions it is checking against (the armature loader, the element catalog,
and the walk that defines the candidate decompositions).
"""
import random
from itertools import permutations, product

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings, strategies as st

from waldo.mapping.armature import armature_from_dict
from waldo.mapping.elements import parse_elements
from waldo.mapping.options import MappingOptions
from waldo.mapping.partitioning import enumerate_decompositions
from waldo.mapping.solver import solve

from test_mapping_metrics import loop_similarity

EULER = ["xyx", "xyz", "xzx", "xzy", "yxy", "yxz", "yzx", "yzy", "zxy", "zxz", "zyx", "zyz"]
# Sequences regular at the rest pose (all angles 0): three distinct axes (Tait-Bryan); a proper-Euler
# sequence repeats its first axis at a middle angle of 0.
REGULAR = [s for s in EULER if len(set(s)) == 3]


def zager(pt, ps, iterations):
    """Scores by explicit neighbour sums (independent of mapping.similarity),
    best match = 1 (paper §4.2.1)."""
    return loop_similarity(pt, ps, iterations, "max")


def labelled_forests(m, sequential_only):
    for par in product([None] + list(range(m)), repeat=m):
        if any(p == i for i, p in enumerate(par)):
            continue
        ok = True
        for i in range(m):          # acyclic
            seen, cur = set(), i
            while cur is not None:
                if cur in seen:
                    ok = False
                    break
                seen.add(cur)
                cur = par[cur]
            if not ok:
                break
        if not ok:
            continue
        if sequential_only and any(sum(1 for p in par if p == i) > 1 for i in range(m)):
            continue
        yield par


def level_of(par, i):
    d = 0
    while par[i] is not None:
        i, d = par[i], d + 1
    return d


def valid_side_labellings(par, want_sides):
    """Paper's split alternatives: none, or the children subtrees of the unique
    lowest split labelled L/R/none (whole subtrees) with #L == #R >= 1."""
    m = len(par)
    yield (None,) * m
    if not want_sides:
        return
    kids = [[j for j in range(m) if par[j] == i] for i in range(m)]
    splits = [i for i in range(m) if len(kids[i]) >= 2]
    if not splits:
        return
    low = min(level_of(par, i) for i in splits)
    at = [i for i in splits if level_of(par, i) == low]
    if len(at) != 1:
        return
    s = at[0]

    def under(c):
        return {j for j in range(m) if j == c or _anc(par, j, c)}
    subs = [under(c) for c in kids[s]]
    for lab in product([None, "L", "R"], repeat=len(subs)):
        if lab.count("L") != lab.count("R") or lab.count("L") == 0:
            continue
        sides = [None] * m
        for sub, v in zip(subs, lab):
            for j in sub:
                sides[j] = v
        yield tuple(sides)


def _anc(par, j, c):
    cur = par[j]
    while cur is not None:
        if cur == c:
            return True
        cur = par[cur]
    return False


def sym(a, b):
    return 0.0 if a == b else (0.5 if a is None or b is None else 1.0)


def brute_partition(arm, names, channels, w, iterations, paper_euler=False):
    bones = sorted((arm[n] for n in names), key=lambda b: arm.index(b.name))
    m = len(bones)
    idx = {b.name: i for i, b in enumerate(bones)}
    pt = [idx.get(b.parent) for b in bones]
    base = min(b.level for b in bones)
    lt = [b.level - base for b in bones]
    st_ = [b.side for b in bones]
    has_split = any(sum(1 for p in pt if p == i) >= 2 for i in range(m))
    max_level = arm.max_level
    perms = np.array(list(permutations(range(m))))
    rows = np.arange(m)
    topo = np.inf
    for par in labelled_forests(m, not has_split):
        ns = np.zeros((m, m)) if m == 1 else 1 - zager(pt, par, iterations)
        ls = [level_of(par, j) for j in range(m)]
        for sides in valid_side_labellings(par, any(s is not None for s in st_)):
            c = np.array([[w["node"] * ns[i, j] + w["chain"] * abs(lt[i] - ls[j]) / max_level
                           + w["symmetry"] * sym(st_[i], sides[j]) for j in range(m)] for i in range(m)])
            topo = min(topo, float(c[rows, perms].sum(1).min()))
    # elements
    choices = []
    for b in bones:
        if len(b.rot) == 3:
            choices.append(EULER if paper_euler else REGULAR)
        elif len(b.rot) == 2:
            choices.append(["".join(b.rot), "".join(reversed(b.rot))])
        else:
            choices.append(["".join(b.rot)])
    elem = np.inf
    for combo in product(*choices):
        slots = []
        for b, seq in zip(bones, combo):
            nd = len(seq) + len(b.loc)
            slots += [("rot", a, nd) for a in seq] + [("loc", a, nd) for a in b.loc]
        if len(slots) > len(channels):
            continue
        costs = [[(w["range"] * ch.range_cost(4.0)
                   + w["annoyance"] * ch.annoyance_cost(k, a if (k == "rot" or ch.axis) else "L")) / nd
                  for ch in channels] for (k, a, nd) in slots]
        for pick in permutations(range(len(channels)), len(slots)):
            elem = min(elem, sum(costs[s][c] for s, c in enumerate(pick)))
    return topo + elem


def brute_total(arm, elements, opts):
    chans = list(elements.channels)
    bearing = [b.name for b in arm.bones if b.dofs]
    w = opts.weights
    total_dofs = sum(arm[b].dofs for b in bearing)
    if total_dofs <= len(chans):
        decs = [(tuple(bearing),)]          # one configuration when all DOFs fit (paper §3)
    else:
        decs = enumerate_decompositions(arm, lambda b: b.dofs, len(chans), opts.symmetry)
    k_max = max(len(d) for d in decs)
    cache = {}
    best = np.inf
    for d in decs:
        c = 0.0
        for p in d:
            key = frozenset(p)
            if key not in cache:
                cache[key] = brute_partition(arm, p, chans, w, opts.iterations, opts.paper_euler)
            c += cache[key]
        pac = w["partitions"] * len(bearing) * len(d) / k_max if len(decs) > 1 or len(d) > 1 else 0.0
        best = min(best, c + pac)
    return best


KITS = ["2xlarge,1xmedium,1xultrasonic", "1xlarge,1xmedium,hip", "3xlarge,1xgyro", "2xlarge,hip",
        "1xlarge,1xmedium,1xgyro,1xultrasonic", "1xmedium,1xultrasonic,hip"]


def random_case(rng, n_bones):
    kit = rng.choice(KITS)
    mode = "tui+nui" if "hip" in kit else "tui"
    el = parse_elements(kit, mode)
    n = el.n
    bones = []
    for i in range(n_bones):
        parent = None if i == 0 or rng.random() < 0.2 else bones[rng.randrange(i)]["name"]
        name = f"b{i}" + (rng.choice([".L", ".R"]) if parent and rng.random() < 0.4 else "")
        k = 1 if rng.random() < 0.6 else rng.randint(1, min(3, n))
        rot = sorted(rng.sample("xyz", rng.randint(0, min(3, k))))
        loc = sorted(rng.sample("xyz", min(3, k - len(rot)))) if k > len(rot) else []
        if not rot and not loc:
            rot = [rng.choice("xyz")]
        bones.append({"name": name, "parent": parent, "dofs": {"rot": rot, "loc": loc},
                      "rotation_mode": rng.choice(["QUATERNION", "XYZ", "ZXY"])})
    weights = {k: rng.choice([0.0, 0.5, 1.0, 2.0]) for k in
               ("node", "coverage", "range", "annoyance", "chain", "symmetry", "partitions")}
    return armature_from_dict({"bones": bones}), el, MappingOptions(mode=mode, weights=weights,
                                                                     symmetry=rng.random() < 0.7,
                                                                     paper_euler=rng.random() < 0.5)


@settings(max_examples=25, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(seed=st.integers(0, 10**9), n_bones=st.integers(1, 6))
def test_solver_equals_exhaustive_search(seed, n_bones):
    arm, el, opts = random_case(random.Random(seed), n_bones)
    result = solve(arm, el, opts)
    assert result.total_cost == pytest.approx(brute_total(arm, el, opts), abs=1e-9)


def test_drone_like_six_bone_case_is_optimal():
    # A fixed 6-bone, 5-element case with a symmetric split and a 3-rotation bone.
    bones = [
        {"name": "root", "parent": None, "dofs": {"rot": ["z"], "loc": ["x", "y"]}},
        {"name": "spine", "parent": "root", "dofs": {"rot": ["x", "y", "z"], "loc": []}},
        {"name": "arm.L", "parent": "spine", "dofs": {"rot": ["x"], "loc": []}},
        {"name": "arm.R", "parent": "spine", "dofs": {"rot": ["x"], "loc": []}},
        {"name": "head", "parent": "spine", "dofs": {"rot": ["x", "z"], "loc": []}},
        {"name": "tail", "parent": "root", "dofs": {"rot": ["y"], "loc": []}},
    ]
    arm = armature_from_dict({"bones": bones})
    el = parse_elements("2xlarge,1xmedium,1xultrasonic,1xgyro", "tui")
    for sym_on, paper in ((True, False), (False, False), (True, True)):
        opts = MappingOptions(mode="tui", symmetry=sym_on, paper_euler=paper)
        assert solve(arm, el, opts).total_cost == pytest.approx(brute_total(arm, el, opts), abs=1e-9)
