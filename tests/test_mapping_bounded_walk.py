"""The partition walk's sweep at interactive speed: the skipped (MaxDofs,
MaxBones) values never change the candidate set, and where the step budget
bounds a large sweep, the result still equals the full sweep on rigs where the
full sweep can be run (and is the same on every run)."""
import os
import random

import pytest
from hypothesis import given, settings, strategies as st

import waldo.mapping.partitioning as P
from waldo.mapping.armature import load_armature
from waldo.mapping.elements import parse_elements
from waldo.mapping.options import MappingOptions
from waldo.mapping.solver import solve

from test_mapping_partitioning import _random_armature

EX = os.path.join(os.path.dirname(__file__), "..", "examples")


def _full_sweep_sets(arm, count, cap, sym):
    """Every start x every MaxDofs in [largest bone, cap] x every MaxBones in [1, bones]: the paper's sweep."""
    ctx = P._Context(arm, count, sym)
    low = max(count(b) for b in arm.bones if count(b))
    out = []
    for comp in arm.components():
        bearing = [b for b in comp if count(arm[b])]
        if not bearing:
            continue
        seen = set()
        for s in bearing:
            for md in range(cap, low - 1, -1):
                for mb in range(len(bearing), 0, -1):
                    seen |= P.Walker(ctx, s, md, mb).run(P.Enumerate())
        out.append(seen)
    return out


@settings(max_examples=40, deadline=None)
@given(seed=st.integers(0, 10**9), n=st.integers(1, 8), cap=st.integers(3, 12), sym=st.booleans())
def test_skipped_sweep_values_change_nothing(seed, n, cap, sym):
    arm = _random_armature(random.Random(seed), n)
    count = lambda b: b.dofs
    if not any(b.dofs for b in arm.bones):
        return
    cap = max(cap, max(b.dofs for b in arm.bones))
    got = []
    for walkers in P.component_walkers(arm, count, cap, sym):
        seen = set()
        for w in walkers:
            seen |= w.run(P.Enumerate())
        got.append(seen)
    assert got == _full_sweep_sets(arm, count, cap, sym)


@pytest.mark.parametrize("rig,kit,mode,po", [("basic_human", "", "nui", False),
                                             ("basic_human", "8xlarge,8xmedium,4xgyro,hip", "tui+nui", False),
                                             ("shark", "3xlarge,1xmedium,hip", "tui+nui", False)])
def test_bounded_sweep_finds_the_full_sweeps_optimum(monkeypatch, rig, kit, mode, po):
    arm = load_armature(os.path.join(EX, "rigify", rig + ".json"))
    el, opts = parse_elements(kit, mode), MappingOptions(mode=mode, po=po)
    bounded = solve(arm, el, opts)
    assert any("bounded" in n for n in bounded.notes)
    again = solve(arm, el, opts)
    assert [c.bones for c in again.configurations] == [c.bones for c in bounded.configurations]
    monkeypatch.setattr(P, "STEP_BUDGET", 10**12)
    monkeypatch.setattr(P, "SPREAD_ABOVE", 10**12)
    full = solve(arm, el, opts)
    assert not any("bounded" in n for n in full.notes)
    assert bounded.total_cost == pytest.approx(full.total_cost, abs=1e-9)


def test_bounded_output_is_the_same_in_every_process():
    """Deterministic across processes (string hashing is randomised per process)."""
    import subprocess
    import sys
    code = ("import json, sys; from mapping.armature import load_armature; from mapping.elements import "
            "parse_elements; from mapping.options import MappingOptions; from mapping.solver import solve; "
            "from mapping.rigmap import rigmap_to_dict; "
            "print(json.dumps(rigmap_to_dict(solve(load_armature(sys.argv[1]), parse_elements('', 'nui'), "
            "MappingOptions(mode='nui')))))")
    root = os.path.join(os.path.dirname(__file__), "..")
    outs = [subprocess.run([sys.executable, "-c", code, os.path.join(EX, "rigify", "shark.json")], cwd=root,
                           env=dict(os.environ, PYTHONHASHSEED=seed), capture_output=True, text=True, check=True).stdout
            for seed in ("1", "2")]
    assert outs[0] == outs[1] and "bounded" in outs[0]          # the bound was at work
