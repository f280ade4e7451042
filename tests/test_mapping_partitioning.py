"""The partitioning walk against the paper's Fig. 3 counts and a brute-force
check of the memoised minimum-by-count search."""
import hashlib
import random

import pytest
from hypothesis import given, settings, strategies as st

from waldo.mapping.armature import armature_from_dict, load_armature
from waldo.mapping.partitioning import best_by_count, enumerate_decompositions




def _drone():
    import os
    here = os.path.dirname(__file__)
    return load_armature(os.path.join(here, "data", "Drone.reference.json"))


def _sets(decs):
    return {frozenset(frozenset(p) for p in d) for d in decs}


def S(*parts):
    return frozenset(frozenset(p) for p in parts)


H = ("Head",)


def test_drone_three_decompositions_with_symmetry():
    # Paper §4.1.2 / Fig. 3 and original-system.md §3.4 (n = 3 L + 1 M + 1 US + 3 hip = 8).
    decs = enumerate_decompositions(_drone(), lambda b: b.dofs, 8, symmetric=True)
    assert _sets(decs) == {
        S(H, ("Wheel", "Body", "Arm.L", "Arm.R")),
        S(H, ("Wheel", "Body"), ("Arm.L",), ("Arm.R",)),
        S(H, ("Wheel",), ("Body",), ("Arm.L",), ("Arm.R",)),
    }


def test_drone_eight_decompositions_without_symmetry_rules():
    decs = enumerate_decompositions(_drone(), lambda b: b.dofs, 8, symmetric=False)
    assert len(decs) == 8
    expected_extra = {
        S(H, ("Wheel", "Body", "Arm.L"), ("Arm.R",)), S(H, ("Wheel", "Body", "Arm.R"), ("Arm.L",)),
        S(H, ("Body", "Arm.L"), ("Wheel",), ("Arm.R",)), S(H, ("Body", "Arm.R"), ("Wheel",), ("Arm.L",)),
        S(H, ("Arm.L", "Body", "Arm.R"), ("Wheel",)),
    }
    assert expected_extra <= _sets(decs)


def _random_armature(rng, n, sided=True):
    bones = []
    for i in range(n):
        parent = None if i == 0 or rng.random() < 0.15 else bones[rng.randrange(i)]["name"]
        name = f"b{i}"
        if sided and parent is not None and rng.random() < 0.4:
            name += rng.choice([".L", ".R"])
        rot = [a for a in "xyz" if rng.random() < 0.5]
        loc = [a for a in "xyz" if rng.random() < 0.25]
        if rng.random() < 0.1:
            rot, loc = [], []
        bones.append({"name": name, "parent": parent, "dofs": {"rot": rot, "loc": loc}})
    return armature_from_dict({"bones": bones})


def _hash_cost(p):
    h = hashlib.sha256(",".join(sorted(p)).encode()).digest()
    return (h[0] + 256 * h[1]) / 6553.6


@settings(max_examples=60, deadline=None)
@given(seed=st.integers(0, 10**9), n=st.integers(1, 9), cap=st.integers(3, 8), sym=st.booleans())
def test_min_by_count_equals_enumeration(seed, n, cap, sym):
    """best_by_count (memoised walk, no listing) finds, for every partition
    count, the cost minimum of the enumerated decompositions, with an arbitrary
    partition cost."""
    arm = _random_armature(random.Random(seed), n)
    count = lambda b: b.dofs
    if any(b.dofs > cap for b in arm.bones):
        cap = max(b.dofs for b in arm.bones)
    per_comp = best_by_count(arm, count, cap, sym, _hash_cost)
    comps = [c for c in arm.components() if any(arm[b].dofs for b in c)]
    assert len(per_comp) == len(comps)
    for comp, table in zip(comps, per_comp):
        sub = set(comp)
        decs = enumerate_decompositions(arm, count, cap, sym)
        brute = {}
        for d in decs:
            parts = [p for p in d if set(p) <= sub]
            c = sum(_hash_cost(p) for p in parts)
            k = len(parts)
            brute[k] = min(brute.get(k, float("inf")), c)
        assert set(table) == set(brute)
        for k in brute:
            assert table[k][0] == pytest.approx(brute[k])


@settings(max_examples=60, deadline=None)
@given(seed=st.integers(0, 10**9), n=st.integers(1, 9), cap=st.integers(3, 8), sym=st.booleans())
def test_decompositions_are_partitions_within_budget(seed, n, cap, sym):
    arm = _random_armature(random.Random(seed), n)
    if any(b.dofs > cap for b in arm.bones):
        cap = max(b.dofs for b in arm.bones)
    bearing = {b.name for b in arm.bones if b.dofs}
    for d in enumerate_decompositions(arm, lambda b: b.dofs, cap, sym):
        flat = [x for p in d for x in p]
        assert sorted(flat) == sorted(bearing)            # every DOF-bearing bone exactly once
        for p in d:
            assert sum(arm[x].dofs for x in p) <= cap       # MaxDofs bound
            # a partition is connected through parent/child links
            ps, seen, todo = set(p), {p[0]}, [p[0]]
            while todo:
                x = todo.pop()
                nb = {arm[x].parent} | set(arm.children(x))
                for y in nb & ps - seen:
                    seen.add(y)
                    todo.append(y)
            assert seen == ps
