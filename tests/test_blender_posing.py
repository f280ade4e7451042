"""Posing from element values and the animation commands, with the real bpy.

Expected rotations come from scipy.spatial.transform.Rotation (intrinsic
``from_euler`` with upper-case axes = R_o0·R_o1·R_o2), never from the code under test.
"""
import math
from pathlib import Path

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

bpy = pytest.importorskip("bpy")

from waldo.blender import keyframes as kf   # noqa: E402
from waldo.blender.recording import Recorder  # noqa: E402
from waldo.blender.armature_io import build_armature  # noqa: E402
from waldo.blender.posing import Poser      # noqa: E402
from waldo.blender.rigmap import rigmap_from_dict  # noqa: E402
from waldo.mapping.errors import MappingError  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
MODES = {"Q": "QUATERNION", "E_XYZ": "XYZ", "E_ZXY": "ZXY", "E_YZX": "YZX", "E_XZY": "XZY",
         "E_ZYX": "ZYX", "E_YXZ": "YXZ", "AA": "AXIS_ANGLE"}


def _doc():
    bones = [{"name": "Root", "parent": None, "head": [0, 0, 0], "tail": [0, 0, 0.2], "roll": 0.0}]
    for i, (name, mode) in enumerate(MODES.items()):
        bones.append({"name": name, "parent": "Root", "head": [0.1 * i, 0, 0.2], "tail": [0.1 * i, 0.1, 0.3],
                      "roll": 0.2 * i, "rotation_mode": mode})
    bones += [
        {"name": "Arm.L", "parent": "Root", "head": [0.2, 0, 0.2], "tail": [0.5, 0.1, 0.1], "roll": 0.4},
        {"name": "Arm.R", "parent": "Root", "head": [-0.2, 0, 0.2], "tail": [-0.5, 0.1, 0.1], "roll": -0.4,
         "rotation_mode": "XYZ"},
        {"name": "Upper", "parent": "Root", "head": [0, 0.5, 0.2], "tail": [0, 0.5, 0.6], "roll": 0.0},
        {"name": "Lower", "parent": "Upper", "head": [0, 0.5, 0.6], "tail": [0, 0.8, 0.9], "use_connect": True,
         "constraints": [{"type": "IK", "name": "IK", "chain_count": 2, "subtarget": "", "use_tail": True}]},
    ]
    return {"format": "waldo-armature", "version": 1, "name": "T", "bones": bones}


def _rigmap(orders):
    binds, confs = [], []
    k = 0
    for bone, order in orders.items():
        for slot, axis in enumerate(order):
            k += 1
            binds.append({"element": f"large{k}", "bone": bone, "channel": "rot", "axis": axis, "slot": slot,
                          "sign": -1 if k % 3 == 0 else 1, "scale": 0.5 if k % 4 == 0 else 1.0})
    confs.append({"name": "All", "phrase": "all", "bones": list(orders) + ["Root"], "rotation_orders": orders,
                  "bindings": binds + [
                      {"element": "hip.x", "bone": "Root", "channel": "loc", "axis": "x", "slot": None,
                       "sign": 1, "scale": 1.0},
                      {"element": "hip.z", "bone": "Root", "channel": "loc", "axis": "z", "slot": None,
                       "sign": -1, "scale": 2.0}]})
    confs.append({"name": "Reach", "phrase": "reach", "bones": ["Lower"], "rotation_orders": {},
                  "bindings": [{"element": f"ik.{a}", "bone": "Lower", "channel": "loc", "axis": a, "slot": None,
                                "sign": 1, "scale": 1.0} for a in "xyz"]})
    return {"format": "waldo-rigmap", "version": 1, "armature": "T", "elements": [], "total_cost": 0.0,
            "configurations": confs}


ORDERS = {"Q": "xyx", "E_XYZ": "zyx", "E_ZXY": "xyz", "E_YZX": "yzy", "E_XZY": "zxz", "E_ZYX": "yx",
          "E_YXZ": "z", "AA": "xzy"}


@pytest.fixture()
def rig():
    """A fresh scene with the test armature (function scope: some tests reload files)."""
    bpy.ops.wm.read_factory_settings(use_empty=True)
    return build_armature(_doc(), "T")


def _expected(poser, bone, values, conf=None):
    """Independent R from the rig-map semantics (read from the raw document), with scipy."""
    conf = conf or _rigmap(ORDERS)["configurations"][0]
    order = conf["rotation_orders"][bone]
    ang = [0.0] * len(order)
    for b in conf["bindings"]:
        if b["bone"] == bone and b["channel"] == "rot":
            ang[b["slot"]] += b["sign"] * b["scale"] * (values[b["element"]] - poser.offsets.get(b["element"], 0.0))
    return Rotation.from_euler(order.upper(), ang, degrees=True)


def _basis_rot(pb):
    return np.array(pb.matrix_basis.to_3x3())


def test_rotation_for_every_mode_matches_scipy(rig):
    poser = Poser(rig, rigmap_from_dict(_rigmap(ORDERS)))
    rng = np.random.default_rng(7)
    for _ in range(5):
        values = {f"large{k}": float(rng.uniform(-170, 170)) for k in range(1, 25)}
        poser.apply(values)
        for bone in ORDERS:
            pb = rig.pose.bones[bone]
            exp = _expected(poser, bone, values)
            np.testing.assert_allclose(_basis_rot(pb), exp.as_matrix(), atol=1e-5, err_msg=bone)
            mode = pb.rotation_mode
            if mode == "QUATERNION":
                w, x, y, z = pb.rotation_quaternion
                q = exp.as_quat()                 # scipy: x, y, z, w
                assert min(np.abs(q - [x, y, z, w]).max(), np.abs(q + [x, y, z, w]).max()) < 1e-5
            elif mode == "AXIS_ANGLE":
                angle, *axis = pb.rotation_axis_angle
                got = Rotation.from_rotvec(angle * np.array(axis))
                assert (got.inv() * exp).magnitude() < 1e-5
            else:   # Blender Euler 'ZXY' = extrinsic z, then x, then y
                e = pb.rotation_euler
                got = Rotation.from_euler(mode.lower(), [e["xyz".index(a)] for a in mode.lower()])
                assert (got.inv() * exp).magnitude() < 1e-5, bone


def test_sign_is_the_way_the_element_turns_and_registration_offsets(rig):
    orders = {"E_XYZ": "x"}
    doc = _rigmap(orders)
    poser = Poser(rig, rigmap_from_dict(doc))
    poser.apply({"large1": 30.0})
    # +30° about local x: local y goes towards local +z (right-handed), not the original's negated angle
    m = rig.pose.bones["E_XYZ"].matrix_basis.to_3x3()
    assert m[2][1] == pytest.approx(math.sin(math.radians(30)), abs=1e-6)
    poser.register({"large1": 100.0, "hip.x": 0.4, "hip.z": 1.0})
    poser.apply({"large1": 100.0, "hip.x": 0.4, "hip.z": 1.0})
    assert rig.pose.bones["E_XYZ"].rotation_euler.x == pytest.approx(0.0, abs=1e-7)
    poser.apply({"large1": 110.0, "hip.x": 0.5, "hip.z": 1.25})
    assert rig.pose.bones["E_XYZ"].rotation_euler.x == pytest.approx(math.radians(10), abs=1e-6)
    loc = rig.pose.bones["Root"].location
    assert loc.x == pytest.approx(0.1, abs=1e-6) and loc.z == pytest.approx(-2.0 * 0.25, abs=1e-6)


def test_bad_rigmaps_are_refused_with_a_reason(rig):
    bad = _rigmap({"Q": "xyx"})
    bad["configurations"][0]["bindings"][0]["slot"] = 1      # slot 1 of "xyx" is y, binding says x
    with pytest.raises(MappingError, match="slot 1"):
        rigmap_from_dict(bad)
    bad = _rigmap({"Nope": "x"})
    with pytest.raises(MappingError, match="Nope"):
        Poser(rig, rigmap_from_dict(bad))


def test_targetless_ik_effector_follows_location_binding(rig):
    poser = Poser(rig, rigmap_from_dict(_rigmap({"Q": "x"})), configuration="Reach")
    lower = rig.pose.bones["Lower"]
    rest_tail = np.array(lower.bone.tail_local)
    rest_rot = np.array(lower.bone.matrix_local.to_3x3())
    move = np.array([0.0, -0.1, -0.05])          # bone space, metres (reachable)
    poser.apply({"ik.x": move[0], "ik.y": move[1], "ik.z": move[2]})
    bpy.context.view_layer.update()
    want = rest_tail + rest_rot @ move
    np.testing.assert_allclose(np.array(lower.tail), want, atol=2e-3)
    upper = rig.pose.bones["Upper"]
    assert (np.abs(np.array(upper.matrix_basis.to_3x3()) - np.eye(3)).max() < 1e-6)   # basis untouched
    assert np.linalg.norm(np.array(upper.tail) - np.array(upper.bone.tail_local)) > 1e-3  # the IK moved it


def test_keys_survive_save_and_reopen(rig, tmp_path):
    obj = rig
    poser = Poser(obj, rigmap_from_dict(_rigmap(ORDERS)))
    expected = {}
    rng = np.random.default_rng(3)
    for frame in (1, 12, 30):
        values = {f"large{k}": float(rng.uniform(-90, 90)) for k in range(1, 25)}
        values.update({"hip.x": float(rng.uniform(-1, 1)), "hip.z": float(rng.uniform(-1, 1))})
        poser.apply(values)
        kf.insert_keyframe(obj, frame=frame, what="both", bones=list(ORDERS) + ["Root"])
        expected[frame] = {b: _expected(poser, b, values) for b in ORDERS}
        expected[frame]["Root.loc"] = (values["hip.x"], -2.0 * values["hip.z"])
    path = tmp_path / "keys.blend"
    bpy.ops.wm.save_as_mainfile(filepath=str(path), copy=True)
    bpy.ops.wm.open_mainfile(filepath=str(path))
    o = bpy.data.objects["T"]
    curves = {(fc.data_path, fc.array_index): fc for fc in kf.fcurves(o)}
    for frame, exp in expected.items():
        for bone, rot in ((b, exp[b]) for b in ORDERS):
            pb = o.pose.bones[bone]
            path_ = f'pose.bones["{bone}"].{kf.rotation_path(pb)}'
            vals = [curves[(path_, i)].evaluate(frame) for i in range(4 if pb.rotation_mode in
                                                                     ("QUATERNION", "AXIS_ANGLE") else 3)]
            if pb.rotation_mode == "QUATERNION":
                got = Rotation.from_quat([vals[1], vals[2], vals[3], vals[0]])
            elif pb.rotation_mode == "AXIS_ANGLE":
                got = Rotation.from_rotvec(vals[0] * np.array(vals[1:]) / np.linalg.norm(vals[1:]))
            else:
                got = Rotation.from_euler(pb.rotation_mode.lower(),
                                          [vals["xyz".index(a)] for a in pb.rotation_mode.lower()])
            assert (got.inv() * rot).magnitude() < 1e-4, (frame, bone)
        lx = curves[('pose.bones["Root"].location', 0)].evaluate(frame)
        lz = curves[('pose.bones["Root"].location', 2)].evaluate(frame)
        assert (lx, lz) == pytest.approx(exp["Root.loc"], abs=1e-5)


fresh = rig


def test_delete_at_frame_delete_all_and_navigation(fresh):
    obj, scene = fresh, bpy.context.scene
    scene.frame_start, scene.frame_end = 1, 80
    for f in (5, 10):
        obj.pose.bones["E_XYZ"].rotation_euler = (0.1 * f, 0, 0)
        kf.insert_keyframe(obj, frame=f, what="rotation", bones=["E_XYZ", "Q"])
    assert {kp.co.x for fc in kf.fcurves(obj) for kp in fc.keyframe_points} == {5.0, 10.0}
    assert kf.delete_keys_at(obj, frame=5, bones=["E_XYZ"]) == 3
    frames = {fc.data_path: sorted(kp.co.x for kp in fc.keyframe_points) for fc in kf.fcurves(obj)}
    assert frames['pose.bones["E_XYZ"].rotation_euler'] == [10.0]
    assert frames['pose.bones["Q"].rotation_quaternion'] == [5.0, 10.0]
    assert kf.delete_all(obj) == 7 and kf.fcurves(obj) == []
    scene.frame_set(20)
    assert kf.step_frame(10) == 30 and kf.step_frame(-24) == 6 and kf.step_frame(-24) == 0
    assert kf.last_frame() == 80 and kf.first_frame() == 1


def test_copy_and_paste_and_mirrored_paste(fresh):
    obj, scene = fresh, bpy.context.scene
    left = obj.pose.bones["Arm.L"]
    left.rotation_quaternion = Rotation.from_euler("XYZ", [20, -35, 50], degrees=True).as_quat()[[3, 0, 1, 2]]
    left.location = (0.05, 0.02, -0.03)
    kf.insert_keyframe(obj, frame=1, bones=["Arm.L"])
    left.rotation_quaternion = (1, 0, 0, 0)
    kf.insert_keyframe(obj, frame=2, bones=["Arm.L"])
    pose = kf.copy_pose(obj, frame=1, bones=["Arm.L"])
    kf.paste_pose(obj, pose, frame=40)
    kf.paste_pose(obj, pose, frame=40, mirrored=True)
    scene.frame_set(1)
    bpy.context.view_layer.update()
    want_l = np.array(obj.pose.bones["Arm.L"].matrix)
    scene.frame_set(2)
    scene.frame_set(40)                        # the pasted keys, evaluated by Blender
    bpy.context.view_layer.update()
    np.testing.assert_allclose(np.array(obj.pose.bones["Arm.L"].matrix), want_l, atol=1e-5)
    # mirrored: Arm.R's armature-space matrix is Arm.L's reflected through the YZ plane
    s = np.diag([-1.0, 1.0, 1.0, 1.0])
    got_r = np.array(obj.pose.bones["Arm.R"].matrix)
    refl = s @ want_l @ s
    # (S·M·S keeps the frame right-handed: the bone's x axis is reflected and negated)
    np.testing.assert_allclose(got_r, refl, atol=1e-5)
    assert any(fc.data_path == 'pose.bones["Arm.R"].rotation_euler' for fc in kf.fcurves(obj))


def test_recorder_keys_one_frame_per_scene_frame(fresh):
    obj, scene = fresh, bpy.context.scene
    scene.render.fps, scene.render.fps_base = 24, 1.0
    scene.frame_set(10)
    now = [100.0]
    rec = Recorder(obj, bones=["E_XYZ"], what="rotation", clock=lambda: now[0])
    rec.start()
    got = []
    for i in range(30):            # 30 pose updates at 60 Hz over 0.5 s → frames 10..21
        now[0] = 100.0 + i / 60.0
        obj.pose.bones["E_XYZ"].rotation_euler.x = i * 0.01
        f = rec.update()
        if f is not None:
            got.append((f, i * 0.01))
    rec.stop()
    assert rec.update() is None
    assert [f for f, _ in got] == list(range(10, 22))
    fc = next(fc for fc in kf.fcurves(obj) if fc.data_path.endswith("rotation_euler") and fc.array_index == 0)
    assert sorted(kp.co.x for kp in fc.keyframe_points) == [float(f) for f, _ in got]
    for f, v in got:
        assert fc.evaluate(f) == pytest.approx(v, abs=1e-6)


@pytest.mark.parametrize("mode", ["YXZ", "XYZ", "ZXY"])
def test_mapped_euler_bone_maps_elements_one_to_one_onto_its_fcurves(mode):
    """The solver's own binding of an Euler bone (here three gyros on one bone): each element's
    degrees become exactly one of the bone's rotation_euler F-curves (the issue: a YXZ bone gave
    (30, 40, 50) -> (47.8, -9.0, 42.9)); the pose is Blender's own Euler composition."""
    from waldo.mapping.armature import armature_from_dict
    from waldo.mapping.elements import parse_elements
    from waldo.mapping.options import MappingOptions
    from waldo.mapping.rigmap import rigmap_to_dict
    from waldo.mapping.solver import solve
    bpy.ops.wm.read_factory_settings(use_empty=True)
    doc = {"format": "waldo-armature", "version": 1, "name": "E", "bones": [
        {"name": "Neck", "parent": None, "head": [0, 0, 0], "tail": [0, 0.1, 0.2], "roll": 0.3,
         "rotation_mode": mode, "lock_location": [True, True, True]}]}
    result = solve(armature_from_dict(doc), parse_elements("3xgyro", "tui"), MappingOptions(mode="tui"))
    rigmap = rigmap_to_dict(result)
    obj = build_armature(doc, "E")
    poser = Poser(obj, rigmap_from_dict(rigmap))
    readings = {"gyro1": 30.0, "gyro2": 40.0, "gyro3": 50.0}
    poser.apply(readings)
    kf.insert_keyframe(obj, frame=1, what="rotation", bones=["Neck"])
    curves = {fc.array_index: fc for fc in kf.fcurves(obj) if fc.data_path.endswith("rotation_euler")}
    binds = rigmap["configurations"][0]["bindings"]
    assert sorted(b["axis"] for b in binds) == ["x", "y", "z"]
    for b in binds:
        want = b["sign"] * b["scale"] * readings[b["element"]]
        assert math.degrees(curves["xyz".index(b["axis"])].evaluate(1)) == pytest.approx(want, abs=1e-4)
    # Blender's Euler mode is extrinsic in the mode's letter order (scipy lower-case axes)
    e = {b["axis"]: b["sign"] * b["scale"] * readings[b["element"]] for b in binds}
    want = Rotation.from_euler(mode.lower(), [e[a] for a in mode.lower()], degrees=True).as_matrix()
    np.testing.assert_allclose(_basis_rot(obj.pose.bones["Neck"]), want, atol=1e-5)
