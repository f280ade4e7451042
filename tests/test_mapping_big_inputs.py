"""Big and odd inputs: linear-time loading checks, kits larger than any armature
can use, partitions larger than the exact template search, rigs deeper than
Python's recursion limit.  Expected values come from naive re-computations here
(parent walks, union-find), never from the code under test; speed is measured in
bench/mapping.py, not here."""
import json
import os
import random
import sys

import pytest

from waldo.assist.cli import main
from waldo.mapping.armature import armature_from_dict
from waldo.mapping.elements import parse_elements
from waldo.mapping.errors import MappingError
from waldo.mapping.options import MappingOptions
from waldo.mapping.solver import solve

EX = os.path.join(os.path.dirname(__file__), "..", "examples")


def _random_forest(rng, n):
    return [{"name": f"b{i}", "parent": None if i == 0 or rng.random() < 0.1 else f"b{rng.randrange(i)}"}
            for i in range(n)]


@pytest.mark.parametrize("seed", range(5))
def test_levels_and_components_equal_naive_walks(seed):
    rng = random.Random(seed)
    raw = _random_forest(rng, 300)
    rng.shuffle(raw)                                       # parents need not come first
    arm = armature_from_dict({"bones": raw})
    parent = {b["name"]: b["parent"] for b in raw}

    def root_and_depth(n):
        d = 0
        while parent[n] is not None:
            n, d = parent[n], d + 1
        return n, d
    for b in arm.bones:
        assert b.level == root_and_depth(b.name)[1]
    groups = {}
    for b in raw:
        groups.setdefault(root_and_depth(b["name"])[0], set()).add(b["name"])
    assert {frozenset(c) for c in arm.components()} == {frozenset(g) for g in groups.values()}


def test_cycles_are_named_short_and_long():
    n = 20000
    raw = [{"name": f"b{i}", "parent": f"b{i - 1}" if i else None} for i in range(n)]
    with_pair = raw + [{"name": "x", "parent": "y"}, {"name": "y", "parent": "x"}]
    with pytest.raises(MappingError, match=r"parent cycle: (x -> y -> x|y -> x -> y)$"):
        armature_from_dict({"bones": with_pair})
    raw[0]["parent"] = f"b{n - 1}"                        # the whole chain is one cycle: named in brief
    with pytest.raises(MappingError, match=r"parent cycle: b0 -> b19999 -> b19998 -> b19997 -> \.\.\. "
                                           r"\(19995 more\) -> b1 -> b0$"):
        armature_from_dict({"bones": raw})


def _map(capsys, *args):
    rc = main(["map", *args])
    out, err = capsys.readouterr()
    return rc, out, err


@pytest.mark.parametrize("count", ["999", "99999999999999999999"])
def test_huge_kits_are_capped_to_what_the_armature_can_use(capsys, count):
    rc, out, err = _map(capsys, os.path.join(EX, "rigify", "basic_human.json"), "--elements", f"{count}xlarge,hip",
                        "--json")
    assert rc == 0, err
    data = json.loads(out)
    larges = [e for e in data["elements"] if e["type"] == "large"]
    assert len(larges) == 129                              # basic_human's DOF count (tests/test_mapping_solver.py)
    assert any("large elements given" in n and "129 used" in n for n in data["notes"])
    # 132 channels hold all 129 DOFs: one configuration of all 29 bones, its prop a copy of the rig's shape
    assert len(data["configurations"]) == 1 and len(data["configurations"][0]["bones"]) == 29


def test_element_counts_without_an_armature_are_bounded():
    with pytest.raises(MappingError, match="at most"):
        parse_elements("99999999999999999999xlarge", "tui")


def test_a_rig_deeper_than_the_recursion_limit_maps():
    """A comb: a 400-bone spine with a side bone on each vertebra (400 split bones in a row)."""
    bones = []
    for i in range(400):
        bones.append({"name": f"s{i}", "parent": f"s{i - 1}" if i else None, "dofs": {"rot": ["x"], "loc": []}})
        bones.append({"name": f"c{i}", "parent": f"s{i}", "dofs": {"rot": ["y"], "loc": []}})
    arm = armature_from_dict({"bones": bones})
    frame, depth = sys._getframe(), 0
    while frame is not None:
        frame, depth = frame.f_back, depth + 1
    old = sys.getrecursionlimit()
    sys.setrecursionlimit(depth + 250)                    # fewer frames than split bones
    try:
        result = solve(arm, parse_elements("3xlarge,1xmedium", "tui"), MappingOptions(mode="tui"))
    finally:
        sys.setrecursionlimit(old)
    bound = {(b.bone, b.axis) for c in result.configurations for b in c.bindings}
    assert bound == {(b["name"], b["dofs"]["rot"][0]) for b in bones}
    assert any("bounded" in n for n in result.notes)
