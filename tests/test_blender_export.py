"""Armature export/import with the real bpy: example files, round trips, derived DOFs."""
import json
import math
from pathlib import Path

import pytest

bpy = pytest.importorskip("bpy")

from waldo.blender import armature_io as aio          # noqa: E402
from waldo.blender import export_rigify, make_examples  # noqa: E402
from waldo.blender.docio import dumps_armature        # noqa: E402
from waldo.mapping.armature import armature_from_dict, load_armature  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
DRONE_REF = ROOT / "tests" / "data" / "Drone.reference.json"   # the original plug-in's own export of Drone.blend, kept in the repository
# bone counts measured independently (Blender 5.0.1 with Rigify, recorded in the platform notes §2)
COUNTS = {"human": 159, "basic_human": 29, "basic_quadruped": 34, "cat": 174,
          "horse": 70, "wolf": 190, "bird": 75, "shark": 35}
TOL = 1e-5


@pytest.fixture(scope="module")
def scene():
    import addon_utils
    bpy.ops.wm.read_factory_settings(use_empty=True)
    export_rigify.enable_rigify()
    yield bpy.context.scene
    # Rigify's load_post handler outlives a factory reset (bpy 5.0.1) and then
    # prints a traceback on every file load in this process: leave bpy clean.
    if addon_utils.check("rigify")[1]:
        addon_utils.disable("rigify", default_set=True)
    for handlers in (bpy.app.handlers.load_post, bpy.app.handlers.load_pre):
        for h in list(handlers):
            if getattr(h, "__module__", "").startswith("rigify"):
                handlers.remove(h)


def _close(a, b, tol=TOL):
    return len(a) == len(b) and all(abs(x - y) <= tol for x, y in zip(a, b))


def _assert_same_bones(a, b, tol=TOL):
    """Same bones/parents/head/tail/roll/locks/constraints/mode, in the same order."""
    assert [x["name"] for x in a] == [x["name"] for x in b]
    for x, y in zip(a, b):
        n = x["name"]
        assert (x.get("parent") or None) == (y.get("parent") or None), n
        assert _close(x["head"], y["head"], tol), (n, x["head"], y["head"])
        assert _close(x["tail"], y["tail"], tol), (n, x["tail"], y["tail"])
        assert aio.angle_diff(x["roll"], y["roll"]) <= 1e-4, (n, x["roll"], y["roll"])
        assert bool(x.get("use_connect")) == bool(y.get("use_connect")), n
        assert x.get("rotation_mode", "QUATERNION") == y.get("rotation_mode", "QUATERNION"), n
        for k in ("lock_location", "lock_rotation"):
            assert list(x.get(k) or [False] * 3) == list(y.get(k) or [False] * 3), (n, k)
        xc, yc = x.get("constraints") or [], y.get("constraints") or []
        assert [c["type"] for c in xc] == [c["type"] for c in yc], n
        for cx, cy in zip(xc, yc):
            for key in set(cx) & set(cy):
                vx, vy = cx[key], cy[key]
                if isinstance(vx, float) or isinstance(vy, float):
                    assert abs(vx - vy) <= tol, (n, key)
                else:
                    assert vx == vy, (n, cx["type"], key, vx, vy)


def _dofs(doc):
    return {b.name: (b.rot, b.loc, b.level) for b in armature_from_dict(doc).bones}


def _remove(obj):
    data = obj.data
    bpy.data.objects.remove(obj)
    bpy.data.armatures.remove(data)


@pytest.mark.parametrize("kind", sorted(COUNTS))
def test_committed_metarig_files_have_documented_counts_and_load(kind):
    doc = json.loads((ROOT / "examples/rigify" / f"{kind}.json").read_text())
    assert doc["format"] == "waldo-armature" and doc["version"] == 1
    assert len(doc["bones"]) == COUNTS[kind]
    arm = load_armature(ROOT / "examples/rigify" / f"{kind}.json")
    assert len(arm.bones) == COUNTS[kind]
    assert arm.dof_count > 0


def test_export_of_a_fresh_metarig_matches_blender_edit_bones_and_committed_file(scene):
    obj = export_rigify.create_metarig("shark")
    doc = aio.armature_to_dict(obj)
    # independent facts: the edit bones Blender itself reports
    bpy.context.view_layer.objects.active = obj
    bpy.ops.object.mode_set(mode="EDIT")
    edit = {e.name: (tuple(e.head), tuple(e.tail), e.roll, e.parent.name if e.parent else None)
            for e in obj.data.edit_bones}
    bpy.ops.object.mode_set(mode="OBJECT")
    assert len(doc["bones"]) == COUNTS["shark"] == len(edit)
    for b in doc["bones"]:
        head, tail, roll, parent = edit[b["name"]]
        assert _close(b["head"], head) and _close(b["tail"], tail), b["name"]
        assert aio.angle_diff(b["roll"], roll) < 1e-4, (b["name"], b["roll"], roll)
        assert b["parent"] == parent
        assert b["rotation_mode"] == obj.pose.bones[b["name"]].rotation_mode
    committed = json.loads((ROOT / "examples/rigify/shark.json").read_text())
    _assert_same_bones(committed["bones"], doc["bones"])
    _remove(obj)


def test_drone_round_trip_matches_reference_and_extracted_dofs(scene):
    ref = json.loads(DRONE_REF.read_text())
    obj = aio.build_armature(ref, "Drone")
    doc = aio.armature_to_dict(obj)
    _assert_same_bones(ref["bones"], doc["bones"])
    got = _dofs(doc)
    for b in ref["bones"]:           # the original plug-in's report: an independent fact
        ex = b["extracted_dofs"]
        assert got[b["name"]] == (tuple(ex["rot"]), tuple(ex["loc"]), ex["level"]), b["name"]
    assert sum(len(r) + len(l) for r, l, _ in got.values()) == 13
    committed = json.loads((ROOT / "examples/drone.json").read_text())
    _assert_same_bones(committed["bones"], doc["bones"])
    _remove(obj)


def test_metarig_round_trip_through_build_armature(scene):
    obj = export_rigify.create_metarig("human")
    first = aio.armature_to_dict(obj)
    _remove(obj)
    rebuilt = aio.build_armature(json.loads(dumps_armature(first)), "human_copy")
    second = aio.armature_to_dict(rebuilt)
    assert len(second["bones"]) == COUNTS["human"]
    _assert_same_bones(first["bones"], second["bones"])
    assert [b["bone_collections"] for b in first["bones"]] == [b["bone_collections"] for b in second["bones"]]
    assert _dofs(first) == _dofs(second)
    _remove(rebuilt)


def _chain_doc():
    """A leg with IK (bone target), an arm with targetless IK, and tracking/copy constraints."""
    def bone(name, parent, head, tail, connect=True, cons=(), **kw):
        d = {"name": name, "parent": parent, "head": head, "tail": tail, "roll": 0.3,
             "use_connect": connect, "constraints": list(cons)}
        d.update(kw)
        return d
    ik_t = {"type": "IK", "name": "IK", "mute": False, "influence": 1.0, "target": "Rig", "subtarget": "Foot.IK",
            "chain_count": 2, "use_tail": True}
    ik_free = {"type": "IK", "name": "IK", "mute": False, "influence": 1.0, "target": None, "subtarget": "",
               "chain_count": 2, "use_tail": True}
    return {"format": "waldo-armature", "version": 1, "name": "Rig", "object": "Rig", "bones": [
        bone("Hips", None, [0, 0, 1.0], [0, 0, 1.2], connect=False, rotation_mode="XZY"),
        bone("Thigh", "Hips", [0, 0, 1.2], [0, 0.05, 0.6], connect=False,
             lock_rotation=[False, True, False]),
        bone("Shin", "Thigh", [0, 0.05, 0.6], [0, 0, 0.1], cons=[ik_t], rotation_mode="YXZ"),
        bone("Arm", "Hips", [0.2, 0, 1.2], [0.5, 0, 1.2], connect=False),
        bone("Hand", "Arm", [0.5, 0, 1.2], [0.7, 0, 1.2], cons=[ik_free]),
        bone("Eye", "Hips", [0, -0.1, 1.3], [0, -0.15, 1.3], connect=False,
             cons=[{"type": "DAMPED_TRACK", "name": "Damped Track", "mute": False, "influence": 1.0,
                    "target": "Rig", "subtarget": "Hand", "track_axis": "TRACK_Y"}]),
        bone("Copy", "Hips", [0, 0.1, 1.3], [0, 0.15, 1.3], connect=False,
             cons=[{"type": "COPY_ROTATION", "name": "Copy Rotation", "mute": False, "influence": 0.5,
                    "target": "Rig", "subtarget": "Arm", "use_x": True, "use_y": False, "use_z": True},
                   {"type": "LIMIT_LOCATION", "name": "Limit Location", "mute": False, "influence": 1.0,
                    "use_min_x": True, "use_max_x": True, "min_x": 0.0, "max_x": 0.0,
                    "use_min_z": True, "use_max_z": False, "min_z": -0.2, "max_z": 0.0}]),
        bone("Muted", "Hips", [0, 0.2, 1.3], [0, 0.25, 1.3], connect=False,
             cons=[{"type": "TRACK_TO", "name": "Track To", "mute": True, "influence": 1.0,
                    "target": "Rig", "subtarget": "Hand", "track_axis": "TRACK_Y", "up_axis": "UP_Z"}]),
        # Blender lists bones depth-first, roots in creation order: the second root comes last
        bone("Foot.IK", None, [0, 0, 0.1], [0, -0.15, 0.1], connect=False, rotation_mode="AXIS_ANGLE",
             lock_location=[False, False, True]),
    ]}


def test_constraints_locks_modes_round_trip_and_ik_chains_agree_with_blender(scene):
    src = _chain_doc()
    obj = aio.build_armature(src, "Rig")
    doc = aio.armature_to_dict(obj)
    _assert_same_bones(src["bones"], doc["bones"])
    shin = next(b for b in doc["bones"] if b["name"] == "Shin")["constraints"][0]
    assert shin["target"] == obj.name and shin["subtarget"] == "Foot.IK"
    arm = armature_from_dict(doc)
    assert _dofs(src) == _dofs(doc)
    # Blender's own IK-chain flag (an independent fact) agrees with the loader's chains
    for pb in obj.pose.bones:
        assert pb.is_in_ik_chain == (arm[pb.name].ik_role in ("chain", "effector")), pb.name
    assert arm["Hand"].loc == ("x", "y", "z") and arm["Hand"].rot == ()
    assert arm["Foot.IK"].ik_role == "target" and arm["Foot.IK"].loc == ("x", "y")
    assert arm["Eye"].rot == () and arm["Copy"].rot == ("y",) and arm["Copy"].loc == ("y", "z")
    assert arm["Muted"].rot == ("x", "y", "z")
    _remove(obj)


def test_lamp_has_seven_dofs_and_bends_about_armature_x(scene):
    doc = json.loads((ROOT / "examples/lamp.json").read_text())
    arm = armature_from_dict(doc)
    assert [b.name for b in arm.bones] == ["Base", "LowerArm", "UpperArm", "Head"]
    assert arm.dof_count == 7
    assert arm["Base"].rot == ("z",) and arm["Base"].loc == ("x", "y", "z")
    obj = aio.build_armature(doc, "Lamp")
    for b in obj.data.bones:
        length = math.dist(b.head_local, b.tail_local)
        assert 0.03 <= length <= 0.5, (b.name, length)       # a desk lamp, in metres
        if b.name != "Base":
            x_axis = b.matrix_local.col[0].xyz
            assert abs(abs(x_axis.x) - 1.0) < 1e-6, (b.name, tuple(x_axis))
    _assert_same_bones(make_examples.lamp_document()["bones"], aio.armature_to_dict(obj)["bones"])
    _remove(obj)
