"""Armature model: DOF derivation, graph, validation, bone filter, symmetry names.

Expected values come from outside the code under test: the reference dump of
the paper's Drone rig (``extracted_dofs`` per bone), Blender's documented
behaviour (checked against Blender itself, ``bpy``, in a subprocess where it
matters), hand-built armatures whose answer is obvious, and independent
computations (ancestor walks, scipy's connected components).
"""
from __future__ import annotations

import importlib.util
import json
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest
from hypothesis import given, settings, HealthCheck
from hypothesis import strategies as st
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import connected_components

from waldo.mapping.armature import (armature_from_dict, armature_to_dict, filter_bones, load_armature,
                              select_bones)
from waldo.mapping.errors import MappingError
from waldo.mapping.symmetry import mirror_name, side

ROOT = Path(__file__).resolve().parents[1]
REFERENCE_DRONE = Path(__file__).parent / "data" / "Drone.reference.json"   # the original plug-in's export
EXAMPLE_DRONE = ROOT / "examples" / "drone.json"


def arm(*bones, **top):
    """An armature from bone dicts (the waldo-armature layout)."""
    return armature_from_dict({"format": "waldo-armature", "version": 1, "name": "T", "bones": list(bones), **top})


def dofs(a, name):
    b = a[name]
    return "".join(b.rot), "".join(b.loc)


def reference_extracted():
    """{bone: (rot, loc, level)} as the original plug-in reported them for Drone.blend."""
    data = json.loads(REFERENCE_DRONE.read_text(encoding="utf-8"))
    return {b["name"]: ("".join(sorted(b["extracted_dofs"]["rot"])), "".join(sorted(b["extracted_dofs"]["loc"])),
                        b["extracted_dofs"]["level"]) for b in data["bones"]}


# ---------------------------------------------------------------- the Drone

@pytest.mark.parametrize("path", [REFERENCE_DRONE, EXAMPLE_DRONE], ids=["reference", "example"])
def test_drone_dofs_equal_extracted_dofs(path):
    expected = reference_extracted()
    a = load_armature(path)
    assert set(a.names) == set(expected)
    for name, (rot, loc, level) in expected.items():
        b = a[name]
        assert "".join(sorted(b.rot)) == rot, name
        assert "".join(sorted(b.loc)) == loc, name
        assert b.level == level, name
    assert a.dof_count == 13                     # paper Fig. 3: 5 bones, 13 DOFs
    assert a.max_level == 3                      # max level 2, plus one


@pytest.mark.parametrize("path", [REFERENCE_DRONE, EXAMPLE_DRONE], ids=["reference", "example"])
def test_drone_components(path):
    a = load_armature(path)
    comps = a.components()
    assert {frozenset(c) for c in comps} == {frozenset({"Head"}), frozenset({"Wheel", "Body", "Arm.L", "Arm.R"})}
    for c in comps:                              # bones keep armature order inside a component
        assert list(c) == sorted(c, key=a.index)


# ---------------------------------------------------------------- levels, locks

def test_levels_count_ancestors_in_any_order():
    # children listed before their parents
    a = arm({"name": "c", "parent": "b"}, {"name": "d", "parent": "c"}, {"name": "b", "parent": "a"},
            {"name": "a"}, {"name": "x"}, {"name": "y", "parent": "a"})
    assert {n: a[n].level for n in a.names} == {"a": 0, "b": 1, "c": 2, "d": 3, "x": 0, "y": 1}
    assert a.max_level == 4
    assert set(a.children("a")) == {"b", "y"}


def test_locks_remove_axes():
    a = arm({"name": "r", "lock_rotation": [True, False, True], "lock_location": [False, True, False]},
            {"name": "all", "lock_rotation": [True, True, True], "lock_location": [True, True, True]})
    assert dofs(a, "r") == ("y", "xz")
    assert dofs(a, "all") == ("", "")


def test_connected_bone_cannot_translate():
    # Blender: a bone whose head is connected to its parent's tail has no location
    a = arm({"name": "p"}, {"name": "c", "parent": "p", "use_connect": True},
            {"name": "free", "parent": "p", "use_connect": False})
    assert dofs(a, "c") == ("xyz", "")
    assert dofs(a, "free") == ("xyz", "xyz")
    assert dofs(a, "p") == ("xyz", "xyz")


# ---------------------------------------------------------------- constraints

def _limit_rot(**kw):
    c = {"type": "LIMIT_ROTATION", "name": "Limit Rotation", "mute": False, "influence": 1.0}
    for a in "xyz":
        c[f"use_limit_{a}"] = False
        c[f"min_{a}"] = 0.0
        c[f"max_{a}"] = 0.0
    c.update(kw)
    return c


def _limit_loc(**kw):
    c = {"type": "LIMIT_LOCATION", "name": "Limit Location", "mute": False, "influence": 1.0}
    for a in "xyz":
        c[f"use_min_{a}"] = c[f"use_max_{a}"] = False
        c[f"min_{a}"] = c[f"max_{a}"] = 0.0
    c.update(kw)
    return c


def test_limit_rotation_min_equal_max_removes_axis():
    a = arm({"name": "b", "constraints": [_limit_rot(use_limit_x=True, use_limit_z=True,
                                                      min_z=0.3, max_z=0.3)]})
    assert dofs(a, "b") == ("y", "xyz")


def test_limit_rotation_open_range_or_unused_limit_keeps_axis():
    a = arm({"name": "range", "constraints": [_limit_rot(use_limit_x=True, min_x=-0.5, max_x=0.5)]},
            {"name": "unused", "constraints": [_limit_rot(use_limit_y=False, min_y=0.0, max_y=0.0)]})
    assert dofs(a, "range") == ("xyz", "xyz")
    assert dofs(a, "unused") == ("xyz", "xyz")


def test_limit_location_needs_both_bounds_equal():
    a = arm({"name": "fixed", "constraints": [_limit_loc(use_min_x=True, use_max_x=True,
                                                         use_min_y=True, use_max_y=True, min_y=0.2, max_y=0.2)]},
            {"name": "one_sided", "constraints": [_limit_loc(use_min_x=True)]},   # only a floor: x still moves
            {"name": "range", "constraints": [_limit_loc(use_min_z=True, use_max_z=True, min_z=-1.0, max_z=1.0)]})
    assert dofs(a, "fixed") == ("xyz", "z")
    assert dofs(a, "one_sided") == ("xyz", "xyz")
    assert dofs(a, "range") == ("xyz", "xyz")


@pytest.mark.parametrize("off", [{"mute": True}, {"influence": 0.0}], ids=["muted", "influence0"])
def test_inactive_constraints_are_ignored(off):
    a = arm({"name": "p"},
            {"name": "b", "parent": "p", "constraints": [
                _limit_rot(use_limit_x=True, use_limit_y=True, use_limit_z=True, **off),
                _limit_loc(**{f"use_{m}_{x}": True for m in ("min", "max") for x in "xyz"}, **off),
                {"type": "COPY_TRANSFORMS", "subtarget": "p", **off},
                {"type": "TRACK_TO", "subtarget": "p", **off},
                {"type": "IK", "subtarget": "p", "chain_count": 0, **off}]})
    assert dofs(a, "b") == ("xyz", "xyz")
    assert dofs(a, "p") == ("xyz", "xyz")


def test_copy_rotation_and_location_drop_the_copied_axes():
    a = arm({"name": "src"},
            {"name": "cr", "constraints": [{"type": "COPY_ROTATION", "subtarget": "src",
                                            "use_x": True, "use_y": False, "use_z": True}]},
            {"name": "cl", "constraints": [{"type": "COPY_LOCATION", "subtarget": "src",
                                            "use_x": False, "use_y": True, "use_z": False}]},
            # Blender's defaults are use_x = use_y = use_z = True
            {"name": "cr_all", "constraints": [{"type": "COPY_ROTATION", "subtarget": "src"}]})
    assert dofs(a, "cr") == ("y", "xyz")
    assert dofs(a, "cl") == ("xyz", "xz")
    assert dofs(a, "cr_all") == ("", "xyz")
    assert dofs(a, "src") == ("xyz", "xyz")


def test_copy_transforms_drops_everything():
    a = arm({"name": "src"}, {"name": "b", "constraints": [{"type": "COPY_TRANSFORMS", "subtarget": "src"}]})
    assert dofs(a, "b") == ("", "")
    assert "b" in a.names and a["b"].dofs == 0


@pytest.mark.parametrize("ctype", ["TRACK_TO", "DAMPED_TRACK"])
def test_tracking_constraints_drive_rotation_only(ctype):
    # Blender's Track To / Damped Track set the orientation; the bone can still translate
    a = arm({"name": "aim"}, {"name": "b", "constraints": [{"type": ctype, "subtarget": "aim"}]})
    assert dofs(a, "b") == ("", "xyz")
    assert dofs(a, "aim") == ("xyz", "xyz")


# ---------------------------------------------------------------- IK

def chain(n, connected=True, **owner_extra):
    """b0 <- b1 <- ... <- b{n-1}, plus a free root 'tgt'; owner_extra updates the last bone."""
    bones = [{"name": "b0"}]
    for i in range(1, n):
        bones.append({"name": f"b{i}", "parent": f"b{i - 1}", "use_connect": connected})
    bones[-1].update(owner_extra)
    bones.append({"name": "tgt"})
    return bones


@pytest.mark.parametrize("count, members", [(1, {"b3"}), (2, {"b2", "b3"}), (3, {"b1", "b2", "b3"}),
                                            (0, {"b0", "b1", "b2", "b3"})])
def test_ik_chain_members_lose_rotation(count, members):
    a = arm(*chain(4, constraints=[{"type": "IK", "subtarget": "tgt", "chain_count": count}]))
    no_rot = {n for n in ("b0", "b1", "b2", "b3") if not a[n].rot}
    assert no_rot == members
    assert dofs(a, "tgt") == ("xyz", "xyz")      # the IK target keeps its own DOFs


def test_ik_owner_with_target_loses_location():
    a = arm(*chain(3, connected=False, constraints=[{"type": "IK", "subtarget": "tgt", "chain_count": 2}]))
    assert dofs(a, "b2") == ("", "")
    assert dofs(a, "tgt") == ("xyz", "xyz")
    assert dofs(a, "b0") == ("xyz", "xyz")       # outside the chain
    assert "b2" in a.names                       # IK bones stay in the armature


def test_targetless_ik_owner_keeps_location_even_when_connected():
    a = arm(*chain(3, connected=True, constraints=[{"type": "IK", "subtarget": "", "chain_count": 2}]))
    assert dofs(a, "b2") == ("", "xyz")          # end effector: dragged by its position
    assert dofs(a, "b1") == ("", "")             # chain member, connected
    assert dofs(a, "b0") == ("xyz", "xyz")


BPY_ORACLE = textwrap.dedent("""
    import json, sys
    import bpy
    names = json.loads(sys.argv[1])
    out = {"flip": {n: bpy.utils.flip_name(n) for n in names}, "ik": {}}
    bpy.ops.wm.read_factory_settings(use_empty=True)
    data = bpy.data.armatures.new("A")
    ob = bpy.data.objects.new("A", data)
    bpy.context.scene.collection.objects.link(ob)
    bpy.context.view_layer.objects.active = ob
    bpy.ops.object.mode_set(mode="EDIT")
    prev = None
    for i in range(4):
        b = data.edit_bones.new(f"b{i}")
        b.head, b.tail = (0, 0, i), (0, 0, i + 1)
        if prev is not None:
            b.parent, b.use_connect = prev, True
        prev = b
    t = data.edit_bones.new("tgt")
    t.head, t.tail = (1, 0, 0), (1, 0, 1)
    bpy.ops.object.mode_set(mode="POSE")
    owner = ob.pose.bones["b3"]
    for k in range(4):
        for c in list(owner.constraints):
            owner.constraints.remove(c)
        c = owner.constraints.new("IK")
        c.target, c.subtarget, c.chain_count = ob, "tgt", k
        out["ik"][str(k)] = sorted(p.name for p in ob.pose.bones if p.is_in_ik_chain)
    print("ORACLE" + json.dumps(out))
""")

FLIP_NAMES = ["Arm.L", "arm_r", "L-hand", "r.thigh", "Foot L", "l_hand", "LeftHand", "RightArm", "hand_right",
              "Hand left", "hand_RIGHT", "Leftie", "Arm.L.001", "spine", "Brightness", "upperleftarm", "Cleft",
              "eyelid_Left_upper", "Arm.L.R", "Leg_L", "forearm.R.012"]
WORD_WITH_NUMBER = ["HandLeft.001", "hand_right.002", "LeftFoot.003"]


@pytest.fixture(scope="module")
def blender():
    """What Blender itself says (flip_name, is_in_ik_chain), computed in a separate process."""
    if importlib.util.find_spec("bpy") is None:
        pytest.skip("bpy not installed")
    proc = subprocess.run([sys.executable, "-c", BPY_ORACLE, json.dumps(FLIP_NAMES + WORD_WITH_NUMBER)],
                          capture_output=True, text=True, timeout=120)
    line = [ln for ln in proc.stdout.splitlines() if ln.startswith("ORACLE")]
    assert line, proc.stderr[-2000:]
    return json.loads(line[-1][len("ORACLE"):])


def test_ik_chain_count_matches_blender(blender):
    for k, members in blender["ik"].items():
        a = arm(*chain(4, constraints=[{"type": "IK", "subtarget": "tgt", "chain_count": int(k)}]))
        assert sorted(n for n in ("b0", "b1", "b2", "b3", "tgt") if not a[n].rot) == members, k


def test_muted_ik_changes_nothing():
    a = arm(*chain(3, constraints=[{"type": "IK", "subtarget": "tgt", "chain_count": 0, "mute": True}]))
    assert [dofs(a, n) for n in ("b0", "b1", "b2")] == [("xyz", "xyz"), ("xyz", ""), ("xyz", "")]


def test_targetless_ik_does_not_undo_limit_location():
    fix_all = _limit_loc(**{f"use_{m}_{x}": True for m in ("min", "max") for x in "xyz"})
    a = arm(*chain(2, connected=True, constraints=[{"type": "IK", "chain_count": 1}, fix_all]))
    assert dofs(a, "b1") == ("", "")


def test_ik_with_an_object_target_is_not_targetless():
    a = arm(*chain(3, connected=False, constraints=[{"type": "IK", "target": "Empty", "subtarget": "",
                                                    "chain_count": 2}]))
    assert dofs(a, "b2") == ("", "")


# ---------------------------------------------------------------- explicit DOFs, bridges

def test_explicit_dofs_override_derivation():
    a = arm({"name": "p"},
            {"name": "b", "parent": "p", "use_connect": True, "lock_rotation": [True, True, True],
             "constraints": [{"type": "COPY_TRANSFORMS", "subtarget": "p"}],
             "dofs": {"rot": ["z", "x"], "loc": ["y"]}})
    assert dofs(a, "b") == ("xz", "y")


def test_zero_dof_bone_stays_as_bridge():
    a = arm({"name": "root"},
            {"name": "bridge", "parent": "root", "lock_rotation": [True] * 3, "lock_location": [True] * 3},
            {"name": "leaf", "parent": "bridge"})
    assert a["bridge"].dofs == 0
    assert a.names == ("root", "bridge", "leaf")
    assert a["leaf"].level == 2
    assert [set(c) for c in a.components()] == [{"root", "bridge", "leaf"}]


# ---------------------------------------------------------------- validation

@pytest.mark.parametrize("doc, words", [
    ({"bones": [{"name": "a", "parent": "b"}, {"name": "b", "parent": "c"}, {"name": "c", "parent": "a"}]},
     ["cycle", "a", "b", "c"]),
    ({"bones": [{"name": "a", "parent": "a"}]}, ["cycle", "a"]),
    ({"bones": [{"name": "a", "parent": "ghost"}]}, ["ghost"]),
    ({"bones": [{"name": "a"}, {"name": "a"}]}, ["'a'", "twice"]),
    ({"bones": [{"parent": None}]}, ["name"]),
    ({"bones": [{"name": ""}]}, ["name"]),
    ({"bones": [{"name": "a", "head": [0, 1]}]}, ["head"]),
    ({"bones": [{"name": "a", "head": [0, "x", 1]}]}, ["head"]),
    ({"bones": [{"name": "a", "head": [0, float("nan"), 1]}]}, ["head"]),
    ({"bones": [{"name": "a", "rotation_mode": "EULER"}]}, ["rotation_mode", "EULER"]),
    ({"bones": [{"name": "a", "lock_rotation": [True, False]}]}, ["lock_rotation"]),
    ({"bones": [{"name": "a", "dofs": {"rot": ["w"]}}]}, ["dofs"]),
    ({"format": "waldo-rigmap", "bones": [{"name": "a"}]}, ["waldo-rigmap"]),
    ({"format": "waldo-armature", "version": 2, "bones": [{"name": "a"}]}, ["version", "2"]),
    ({"bones": []}, ["bones"]),
    ([1, 2], ["object"]),
], ids=["cycle", "self-parent", "unknown-parent", "duplicate", "no-name", "empty-name", "head-len", "head-type",
        "head-nan", "rotation-mode", "lock-len", "dofs-axis", "format", "version", "no-bones", "not-object"])
def test_structural_errors_are_mapping_errors(doc, words):
    with pytest.raises(MappingError) as e:
        armature_from_dict(doc)
    for w in words:
        assert w in str(e.value)


def test_cycle_message_names_the_cycle_in_order():
    with pytest.raises(MappingError) as e:
        arm({"name": "root"}, {"name": "a", "parent": "b"}, {"name": "b", "parent": "a"},
            {"name": "kid", "parent": "a"})
    msg = str(e.value)
    assert "root" not in msg and "kid" not in msg
    assert ("a -> b -> a" in msg) or ("b -> a -> b" in msg)


def test_file_not_json_reports_the_line(tmp_path):
    p = tmp_path / "broken.json"
    p.write_text('{\n "bones": [\n  {"name": "a",},\n ]\n}\n', encoding="utf-8")
    with pytest.raises(MappingError) as e:
        load_armature(p)
    assert "line 3" in str(e.value) and str(p) in str(e.value)


def test_missing_file(tmp_path):
    with pytest.raises(MappingError) as e:
        load_armature(tmp_path / "nope.json")
    assert "nope.json" in str(e.value)


def test_file_errors_name_the_file(tmp_path):
    p = tmp_path / "cyc.json"
    p.write_text(json.dumps({"bones": [{"name": "a", "parent": "b"}, {"name": "b", "parent": "a"}]}))
    with pytest.raises(MappingError) as e:
        load_armature(p)
    assert str(p) in str(e.value) and "cycle" in str(e.value)


@pytest.mark.parametrize("bad", [
    {"type": "LIMIT_ROTATION", "use_limit_x": True, "min_x": None, "max_x": 0.0},
    {"type": "IK", "subtarget": "", "chain_count": "two"},
    {"type": "COPY_ROTATION", "influence": "full"},
], ids=["limit-none", "chain-count-text", "influence-text"])
def test_malformed_constraint_values_are_mapping_errors(bad):
    with pytest.raises(MappingError):
        arm({"name": "p"}, {"name": "b", "parent": "p", "constraints": [bad]})


def test_constraints_must_be_a_list():
    with pytest.raises(MappingError):
        arm({"name": "b", "constraints": 5})


# ---------------------------------------------------------------- bone filter

def test_select_exact_names_and_globs():
    a = load_armature(EXAMPLE_DRONE)
    assert select_bones(a, ["Head"]) == {"Head"}
    assert select_bones(a, ["Arm.*"]) == {"Arm.L", "Arm.R"}
    assert select_bones(a, ["*.[LR]", "Body"]) == {"Arm.L", "Arm.R", "Body"}
    assert select_bones(a, ["?ody"]) == {"Body"}


def test_select_from_list_file_with_comments(tmp_path):
    a = load_armature(EXAMPLE_DRONE)
    lst = tmp_path / "bones.txt"
    lst.write_text("# bones to map\nHead   # the head\n\n  Arm.?  \n", encoding="utf-8")
    assert select_bones(a, [f"@{lst}"]) == {"Head", "Arm.L", "Arm.R"}


def test_pattern_matching_nothing_is_an_error(tmp_path):
    a = load_armature(EXAMPLE_DRONE)
    with pytest.raises(MappingError) as e:
        select_bones(a, ["Head", "Tail*"])
    assert "Tail*" in str(e.value)
    lst = tmp_path / "l.txt"
    lst.write_text("Nobody\n", encoding="utf-8")
    with pytest.raises(MappingError):
        select_bones(a, [f"@{lst}"])
    with pytest.raises(MappingError):
        select_bones(a, [f"@{tmp_path / 'missing.txt'}"])


def test_unselected_bones_become_bridges():
    a = load_armature(EXAMPLE_DRONE)
    f = filter_bones(a, ["Arm.*"])
    assert f.names == a.names
    assert {n: f[n].dofs for n in f.names} == {"Head": 0, "Wheel": 0, "Body": 0, "Arm.L": 1, "Arm.R": 1}
    assert {frozenset(c) for c in f.components()} == {frozenset(c) for c in a.components()}
    assert [f[n].level for n in f.names] == [a[n].level for n in a.names]


# ---------------------------------------------------------------- symmetry names

@pytest.mark.parametrize("name, s, mirrored", [
    ("Arm.L", "L", "Arm.R"), ("Arm.R", "R", "Arm.L"), ("arm_l", "L", "arm_r"), ("thigh_r", "R", "thigh_l"),
    ("L-hand", "L", "R-hand"), ("r.thigh", "R", "l.thigh"), ("Foot L", "L", "Foot R"),
    ("LeftHand", "L", "RightHand"), ("hand_right", "R", "hand_left"), ("RightArm", "R", "LeftArm"),
    ("Arm.L.001", "L", "Arm.R.001"), ("spine", None, "spine"), ("Head", None, "Head"), ("Body", None, "Body"),
])
def test_side_and_mirror_name(name, s, mirrored):
    assert side(name) == s
    assert mirror_name(name) == mirrored
    assert mirror_name(mirror_name(name)) == name


def test_mirror_name_agrees_with_blender(blender):
    for n in FLIP_NAMES:
        assert mirror_name(n) == blender["flip"][n], n
        assert (side(n) is None) == (blender["flip"][n] == n), n


def test_left_right_word_before_a_number_extension(blender):
    for n in WORD_WITH_NUMBER:
        assert blender["flip"][n] != n
        assert mirror_name(n) == blender["flip"][n], n
        assert side(n) == ("L" if "left" in n.lower() else "R"), n


def test_left_right_inside_a_word_is_not_a_side(blender):
    for n in ("Brightness", "upperleftarm", "Cleft", "eyelid_Left_upper"):
        assert blender["flip"][n] == n
        assert side(n) is None, n
        assert mirror_name(n) == n, n


# ---------------------------------------------------------------- round trip

def test_round_trip_keeps_bones():
    a = load_armature(EXAMPLE_DRONE)
    b = armature_from_dict(armature_to_dict(a))
    assert b.name == a.name and b.bones == a.bones
    h = arm(*chain(3, constraints=[{"type": "IK", "chain_count": 2}]),
            {"name": "lk", "parent": "b0", "lock_rotation": [True, False, False],
             "constraints": [_limit_loc(use_min_x=True, use_max_x=True)]},
            {"name": "ex", "dofs": {"rot": ["y"], "loc": []}})
    h2 = armature_from_dict(json.loads(json.dumps(armature_to_dict(h))))
    assert h2.bones == h.bones


def test_round_trip_keeps_is_in_ik_chain_bones():
    a = arm({"name": "p"}, {"name": "c", "parent": "p", "is_in_ik_chain": True})
    assert a["c"].rot == ()
    assert armature_from_dict(armature_to_dict(a)).bones == a.bones


# ---------------------------------------------------------------- property: levels and components

@st.composite
def forests(draw):
    n = draw(st.integers(1, 14))
    parents = [None] + [draw(st.one_of(st.none(), st.integers(0, i - 1))) for i in range(1, n)]
    order = draw(st.permutations(range(n)))         # parents need not come first in the file
    bones = []
    for i in order:
        b = {"name": f"n{i}", "parent": None if parents[i] is None else f"n{parents[i]}",
             "use_connect": parents[i] is not None and draw(st.booleans()),
             "lock_rotation": draw(st.lists(st.booleans(), min_size=3, max_size=3)),
             "lock_location": draw(st.lists(st.booleans(), min_size=3, max_size=3))}
        bones.append(b)
    return parents, bones


@settings(max_examples=60, deadline=None, database=None, suppress_health_check=[HealthCheck.too_slow])
@given(forests())
def test_levels_components_and_locks_on_random_forests(forest):
    parents, bones = forest
    a = arm(*bones)
    n = len(parents)
    for i in range(n):                               # level = number of ancestors
        depth, p = 0, parents[i]
        while p is not None:
            depth, p = depth + 1, parents[p]
        assert a[f"n{i}"].level == depth
    rows = [i for i in range(n) if parents[i] is not None]
    g = coo_matrix(([1] * len(rows), (rows, [parents[i] for i in rows])), shape=(n, n))
    _, label = connected_components(g, directed=True, connection="weak")
    expected = {}
    for i in range(n):
        expected.setdefault(label[i], set()).add(f"n{i}")
    assert {frozenset(c) for c in a.components()} == {frozenset(c) for c in expected.values()}
    for b in bones:                                  # locks and connection, the Blender rules
        rot = "".join(x for x, lk in zip("xyz", b["lock_rotation"]) if not lk)
        loc = "" if b["use_connect"] else "".join(x for x, lk in zip("xyz", b["lock_location"]) if not lk)
        assert dofs(a, b["name"]) == (rot, loc)


def test_formats_doc_armature_example_derives_what_it_says():
    import re
    text = (ROOT / "docs" / "formats.md").read_text(encoding="utf-8")
    example = json.loads(re.findall(r"```json\n(.*?)```", text, re.S)[0])
    a = armature_from_dict(example)
    assert dofs(a, "Base") == ("z", "xyz")
    assert dofs(a, "LowerArm") == ("x", "")


@pytest.mark.parametrize("where,value", [
    ({"use_connect": "false"}, "'false'"),
    ({"is_in_ik_chain": "false"}, "'false'"),
    ({"constraints": [{"type": "LIMIT_ROTATION", "use_limit_x": "no", "min_x": 0, "max_x": 0}]}, "'no'"),
    ({"constraints": [{"type": "COPY_ROTATION", "mute": "false", "use_x": True}]}, "'false'"),
    ({"constraints": [{"type": "LIMIT_LOCATION", "use_min_y": 1, "use_max_y": 1}]}, "1"),
    ({"constraints": [{"type": "COPY_LOCATION", "use_z": "yes"}]}, "'yes'"),
    ({"constraints": [{"type": "IK", "chain_count": 1, "use_tail": "true"}]}, "'true'")])
def test_string_and_number_booleans_are_refused_naming_the_bone(where, value):
    """JSON strings read by truthiness would silently change the DOFs ("false" is truthy)."""
    doc = {"bones": [{"name": "Root", "parent": None}, {"name": "Arm", "parent": "Root", **where}]}
    with pytest.raises(MappingError, match=r"bone 'Arm'.* must be true or false, got " + value.replace("'", ".")):
        armature_from_dict(doc)
    with pytest.raises(MappingError):
        armature_from_dict(json.loads(json.dumps(doc)))


def test_real_booleans_still_work():
    doc = {"bones": [{"name": "Root", "parent": None},
                     {"name": "Arm", "parent": "Root", "use_connect": False, "is_in_ik_chain": False,
                      "constraints": [{"type": "COPY_ROTATION", "mute": True}]}]}
    a = armature_from_dict(doc)
    assert a["Arm"].rot == ("x", "y", "z") and a["Arm"].loc == ("x", "y", "z")
