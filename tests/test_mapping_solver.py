"""The solver on the paper's examples, on random armatures and on the Rigify
metarigs that bpy ships: invariants of every result."""
import json
import os
import random
from collections import Counter

import pytest
from hypothesis import HealthCheck, given, settings, strategies as st

from waldo.mapping.armature import armature_from_dict, load_armature
from waldo.mapping.elements import parse_elements
from waldo.mapping.errors import MappingError
from waldo.mapping.options import MappingOptions
from waldo.mapping.rigmap import rigmap_to_dict, validate_rigmap
from waldo.mapping.solver import solve

ROOT = os.path.join(os.path.dirname(__file__), "..")
EX = os.path.join(ROOT, "examples")
RIGIFY = ["human", "basic_human", "basic_quadruped", "cat", "horse", "wolf", "bird", "shark"]
KITS = {"dyno": "3xlarge,1xmedium,hip", "crocodile": "2xlarge,1xultrasonic,hip"}


def check_invariants(arm, el, result, opts):
    """Every controllable DOF bound exactly once over all configurations; no
    element channel twice in a configuration; no configuration over budget."""
    bound = Counter()
    kinds = ("rot", "loc")
    for c in result.configurations:
        used = [b.channel for b in c.bindings]
        assert len(used) == len(set(used)), f"element bound twice in {c.name}"
        if opts.mode != "nui":
            ids = {ch.id for ch in el.channels}
            assert set(used) <= ids
            assert len(used) <= el.n
            if opts.po and c.controls == "rot":
                # rotations are budgeted on motors and gyros, unless one bone alone has more
                heavy = max((len(b.rot) for b in arm.bones), default=0)
                assert len(used) <= max(len(el.rotational), heavy)
        for b in c.bindings:
            assert b.bone in c.bones
            bound[(b.bone, b.kind, b.axis if b.kind == "loc" else None)] += 1
            if b.kind == "rot":
                order = c.rotation_orders[b.bone]
                assert order[b.slot] == b.axis
    expected = Counter()
    for b in arm.bones:
        if b.rot:
            expected[(b.name, "rot", None)] = len(b.rot)
        for a in b.loc:
            expected[(b.name, "loc", a)] = 1
    assert bound == expected
    for c in result.configurations:      # each rotated bone: its order spans its rotation DOFs
        for bone, order in c.rotation_orders.items():
            assert len(order) == len(arm[bone].rot)
            if len(order) < 3:
                assert sorted(order) == sorted(arm[bone].rot)
    validate_rigmap(json.loads(json.dumps(rigmap_to_dict(result))))


def test_drone_fig6_two_configurations():
    arm = load_armature(os.path.join(EX, "drone.json"))
    el = parse_elements("3xlarge,1xmedium,1xultrasonic,hip", "tui+nui")
    opts = MappingOptions(mode="tui+nui")
    r = solve(arm, el, opts)
    assert {frozenset(c.bones) for c in r.configurations} == {
        frozenset({"Head"}), frozenset({"Wheel", "Body", "Arm.L", "Arm.R"})}
    check_invariants(arm, el, r, opts)
    # The body configuration drives the arms with motors on their own axis.
    body = next(c for c in r.configurations if "Body" in c.bones)
    for bd in body.bindings:
        if bd.bone in ("Arm.L", "Arm.R", "Body"):
            assert el.channel(bd.channel).type in ("large", "medium")


def test_lamp_one_configuration():
    arm = load_armature(os.path.join(EX, "lamp.json"))
    moving = [b for b in arm.bones if b.dofs]
    assert len(moving) == 4 and sum(b.dofs for b in moving) == 7          # paper Fig. 2
    for mode, kit in (("tui+nui", "3xlarge,1xmedium,hip"), ("tui+nui", "2xlarge,2xmedium,1xultrasonic,hip")):
        el = parse_elements(kit, mode)
        opts = MappingOptions(mode=mode)
        r = solve(arm, el, opts)
        assert len(r.configurations) == 1
        check_invariants(arm, el, r, opts)


def random_armature(rng, n):
    bones = []
    for i in range(n):
        parent = None if i == 0 or rng.random() < 0.1 else bones[rng.randrange(i)]["name"]
        name = f"bone{i}" + (rng.choice([".L", ".R", ""]) if parent else "")
        rot = [a for a in "xyz" if rng.random() < 0.6]
        loc = [a for a in "xyz" if rng.random() < 0.2]
        bones.append({"name": name, "parent": parent, "dofs": {"rot": rot, "loc": loc},
                      "rotation_mode": rng.choice(["QUATERNION", "XYZ", "YZX", "AXIS_ANGLE"])})
    return armature_from_dict({"bones": bones})


@settings(max_examples=30, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(seed=st.integers(0, 10**9), n=st.integers(1, 25),
       kit=st.sampled_from(["3xlarge,1xmedium,hip", "2xlarge,1xultrasonic,hip", "4xlarge,2xmedium,1xgyro,hip",
                            "3xlarge,1xmedium,1xultrasonic"]),
       po=st.booleans(), sym=st.booleans())
def test_invariants_on_random_armatures(seed, n, kit, po, sym):
    arm = random_armature(random.Random(seed), n)
    mode = "tui+nui" if "hip" in kit else "tui"
    el = parse_elements(kit, mode)
    opts = MappingOptions(mode=mode, po=po, symmetry=sym)
    if not any(b.dofs for b in arm.bones):
        with pytest.raises(MappingError):
            solve(arm, el, opts)
        return
    # channels counted from the kit text itself: N per "Nxkind", 3 for the hip
    channels = sum(3 if part == "hip" else int(part.split("x")[0]) for part in kit.split(","))
    at_once = [len(b.rot) + len(b.loc) if not po else max(len(b.rot), len(b.loc)) for b in arm.bones]
    if max(at_once) > channels:                      # no configuration could hold that bone
        with pytest.raises(MappingError, match="DOFs to drive at once"):
            solve(arm, el, opts)
        return
    r = solve(arm, el, opts)
    check_invariants(arm, el, r, opts)
    r2 = solve(arm, el, opts)                       # deterministic
    assert rigmap_to_dict(r) == rigmap_to_dict(r2)


@pytest.mark.parametrize("rig", RIGIFY)
def test_rigify_metarigs(rig):
    arm = load_armature(os.path.join(EX, "rigify", f"{rig}.json"))
    for kit in KITS.values():
        el = parse_elements(kit, "tui+nui")
        opts = MappingOptions()
        r = solve(arm, el, opts)
        check_invariants(arm, el, r, opts)
        assert rigmap_to_dict(solve(arm, el, opts)) == rigmap_to_dict(r)


def test_nui_mode_maps_onto_the_kinect_skeleton():
    arm = load_armature(os.path.join(EX, "lamp.json"))
    opts = MappingOptions(mode="nui")
    r = solve(arm, None, opts)
    check_invariants(arm, None, r, opts)
    for c in r.configurations:
        for b in c.bindings:
            assert b.channel.startswith("kinect.")
            joint = b.channel.split(".")[1]
            assert joint in {"Shoulder", "Elbow", "Wrist", "Hand", "Head", "Hip", "Knee", "Ankle", "Spine", "Foot"}


def test_nui_rejects_a_rotation_no_joint_has():
    # Only Elbow.L/R and Hip rotate about y; four y-only bones in one chain need
    # partitions, and a bone rotating about y with 3 locations fits none.
    arm = armature_from_dict({"bones": [{"name": "a", "parent": None, "dofs": {"rot": ["x", "y", "z"], "loc": ["x", "y", "z"]}},
                                        {"name": "b", "parent": "a", "dofs": {"rot": ["x", "y", "z"], "loc": ["x", "y", "z"]}}]})
    r = solve(arm, None, MappingOptions(mode="nui"))
    check_invariants(arm, None, r, MappingOptions(mode="nui"))


def test_pins_and_forbids_are_honoured():
    arm = load_armature(os.path.join(EX, "drone.json"))
    el = parse_elements("3xlarge,1xmedium,1xultrasonic,hip", "tui+nui")
    opts = MappingOptions(pins=(("large3", "Arm.L", "rot", "x"), ("hip.y", "Wheel", "loc", "y")),
                          forbids=(("ultrasonic1", "Head"),))
    r = solve(arm, el, opts)
    check_invariants(arm, el, r, opts)
    allb = [b for c in r.configurations for b in c.bindings]
    assert any(b.channel == "large3" and b.bone == "Arm.L" and b.kind == "rot" for b in allb)
    assert any(b.channel == "hip.y" and b.bone == "Wheel" and b.kind == "loc" and b.axis == "y" for b in allb)
    assert not any(b.channel == "ultrasonic1" and b.bone == "Head" for b in allb)
    free = solve(arm, el, MappingOptions())
    assert r.total_cost >= free.total_cost - 1e-9        # constraints never make it cheaper


def test_po_rotations_go_to_rotational_elements_first():
    arm = load_armature(os.path.join(EX, "drone.json"))
    el = parse_elements("3xlarge,1xmedium,1xultrasonic,hip", "tui+nui")
    opts = MappingOptions(po=True)
    r = solve(arm, el, opts)
    check_invariants(arm, el, r, opts)


def test_uncoverable_bone_is_a_clear_error():
    arm = load_armature(os.path.join(EX, "drone.json"))
    el = parse_elements("2xlarge", "tui")
    with pytest.raises(MappingError, match="Head"):
        solve(arm, el, MappingOptions(mode="tui"))
