"""Every mapping is usable at the registered rest pose (all relative readings 0).

For each rotated bone of every configuration, the Jacobian of the bone's
orientation with respect to the readings bound to it is computed with
scipy.spatial.transform.Rotation from the rig map's semantics (``R = R_o0·R_o1·R_o2``,
angle = sign·scale·reading, docs/formats.md), by central differences at zero, and
must have full rank (one independent direction per rotation DOF): a proper-Euler
binding such as ``xyx`` has rank 2 there (gimbal lock at rest).
"""
import os
from functools import lru_cache

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from waldo.mapping.armature import load_armature
from waldo.mapping.elements import parse_elements
from waldo.mapping.errors import MappingError
from waldo.mapping.options import MappingOptions
from waldo.mapping.rigmap import rigmap_to_dict
from waldo.mapping.solver import solve

EX = os.path.join(os.path.dirname(__file__), "..", "examples")
RIGS = ["basic_human", "basic_quadruped", "shark", "horse", "bird", "human", "cat", "wolf"]
# the kits of the other tests, then five they never used
KITS = ["3xlarge,1xmedium,hip", "2xlarge,1xultrasonic,hip", "3xlarge,1xmedium,1xultrasonic,hip",
        "3xgyro", "2xlarge,1xinfrared", "1xlarge,1xmedium,1xgyro,1xultrasonic", "4xmedium,2xinfrared,hip",
        "8xlarge,8xmedium,4xgyro,hip"]


def _orientation(order, angles_deg):
    return Rotation.from_euler(order.upper(), angles_deg, degrees=True) if order else Rotation.identity()


def rest_rank(conf, bone):
    """(rank at rest, rotation DOFs bound) for one bone of a rig-map configuration."""
    order = conf["rotation_orders"].get(bone, "")
    binds = [b for b in conf["bindings"] if b["bone"] == bone and b["channel"] == "rot"]
    return _rank(order, tuple((b["slot"], b["sign"] * b["scale"]) for b in binds))


@lru_cache(maxsize=None)
def _rank(order, slots):
    """Rank of d(orientation)/d(readings) at zero readings, by central differences."""
    if not slots:
        return 0, 0

    def orient(readings):
        ang = [0.0] * len(order)
        for (slot, gain), v in zip(slots, readings):
            ang[slot] += gain * v
        return _orientation(order, ang)

    h, cols = 1e-3, []
    for k in range(len(slots)):
        d = np.zeros(len(slots))
        d[k] = h
        cols.append((orient(d) * orient(-d).inv()).as_rotvec() / (2 * np.radians(h)))
    return int(np.linalg.matrix_rank(np.array(cols).T, tol=1e-6)), len(slots)


def assert_regular_at_rest(data, arm):
    for conf in data["configurations"]:
        for bone in {b["bone"] for b in conf["bindings"] if b["channel"] == "rot"}:
            rank, n = rest_rank(conf, bone)
            assert n == len(arm[bone].rot), (conf["name"], bone)
            assert rank == n, f"{arm.name} {conf['name']}: {bone} order {conf['rotation_orders'][bone]} is " \
                              f"singular at rest (rank {rank} of {n})"


def test_the_check_sees_a_proper_euler_binding_as_singular():
    conf = {"rotation_orders": {"b": "xyx"}, "bindings": [
        {"bone": "b", "channel": "rot", "axis": a, "slot": i, "sign": 1, "scale": 1.0} for i, a in enumerate("xyx")]}
    assert rest_rank(conf, "b") == (2, 3)
    conf["rotation_orders"]["b"] = "xyz"
    for b, a in zip(conf["bindings"], "xyz"):
        b["axis"] = a
    assert rest_rank(conf, "b") == (3, 3)


def test_paper_option_reproduces_the_singular_fig4_head_and_default_does_not():
    arm = load_armature(os.path.join(EX, "drone.json"))
    el = parse_elements("3xlarge,1xmedium,1xultrasonic,hip")
    paper = rigmap_to_dict(solve(arm, el, MappingOptions(paper_euler=True)))
    head = next(c for c in paper["configurations"] if c["bones"] == ["Head"])
    assert head["rotation_orders"]["Head"] == "xyx"            # Fig. 4
    assert rest_rank(head, "Head") == (2, 3)
    assert_regular_at_rest(rigmap_to_dict(solve(arm, el, MappingOptions())), arm)


@pytest.mark.parametrize("rig", RIGS)
def test_no_rotated_bone_is_singular_at_rest(rig):
    """Every kit in P&O, or in P|O where P&O cannot hold a 6-DOF bone (and the dyno kit in P|O too); NUI."""
    arm = load_armature(os.path.join(EX, "rigify", rig + ".json"))
    for kit in KITS:
        mode = "tui+nui" if "hip" in kit else "tui"
        for po in (False, True):
            try:
                result = solve(arm, parse_elements(kit, mode), MappingOptions(mode=mode, po=po))
            except MappingError as e:        # a 6-DOF bone on fewer than 6 channels needs P|O
                assert not po and "DOFs to drive at once" in str(e)
                continue
            assert_regular_at_rest(rigmap_to_dict(result), arm)
            if kit != KITS[0]:
                break
    assert_regular_at_rest(rigmap_to_dict(solve(arm, parse_elements("", "nui"), MappingOptions(mode="nui"))), arm)


@pytest.mark.parametrize("paper", [False, True])
def test_equal_cost_orders_prefer_the_bones_own_blender_order(paper):
    """Three gyros cost the same on every axis: even with the paper's proper-Euler alternatives the
    tie goes to the bone's own order, Blender's YXZ = Rz·Rx·Ry = rig-map order "zxy"."""
    from waldo.mapping.armature import armature_from_dict
    arm = armature_from_dict({"bones": [{"name": "b", "parent": None, "rotation_mode": "YXZ",
                                         "lock_location": [True, True, True]}]})
    r = solve(arm, parse_elements("3xgyro", "tui"), MappingOptions(mode="tui", paper_euler=paper))
    assert r.configurations[0].rotation_orders == {"b": "zxy"}
    z, x, y = (Rotation.from_euler(a, 10 * (i + 1), degrees=True) for i, a in enumerate("zxy"))
    # scipy lower-case = extrinsic: "yxz" applies y, then x, then z, as Blender's YXZ mode does
    want = Rotation.from_euler("yxz", [30, 20, 10], degrees=True)
    assert ((z * x * y).inv() * want).magnitude() < 1e-9
