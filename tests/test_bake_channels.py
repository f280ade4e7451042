"""Baking keys only what the rig map drives (issue 12 item 7), checked by Blender evaluating the keys.

Expected channels are read from the raw rig-map document and the bones' locks as docs/formats.md
defines them; expected rotations come from scipy (intrinsic ``from_euler``, upper-case axes =
R_o0·R_o1·R_o2), the evaluated pose from Blender's own ``frame_set``.
"""
import numpy as np
import pytest
from scipy.spatial.transform import Rotation

bpy = pytest.importorskip("bpy")

from waldo.blender import keyframes as kf  # noqa: E402
from waldo.blender.armature_io import build_armature  # noqa: E402
from waldo.blender.bake import bake_samples  # noqa: E402
from waldo.blender.rigmap import rigmap_from_dict  # noqa: E402

F, T = False, True
BONES = {   # name: (rotation mode, lock_rotation, lock_location, lock_rotations_4d, rig-map order)
    "Base": ("XYZ", [T, T, F], [F, T, T], F, "z"),          # turns about z, slides along x
    "Arm": ("XYZ", [F, T, F], [T, T, T], F, "zx"),          # two Euler channels, y locked
    "Twist": ("QUATERNION", [T, F, T], [T, T, T], F, "y"),  # one axis: w and y only
    "Ball": ("QUATERNION", [F, F, F], [T, T, T], F, "xz"),  # two axes: every component
    "Hinge": ("QUATERNION", [T, T, F], [T, T, T], T, "z"),  # 4D locks: x and y components locked
    "Idle": ("XYZ", [F, F, F], [F, F, F], F, ""),           # in the configuration, bound to nothing
}
EXPECTED = {   # (data path, index) keyed on the armature: worked out by hand from BONES
    ('pose.bones["Base"].rotation_euler', 2), ('pose.bones["Base"].location', 0),
    ('pose.bones["Arm"].rotation_euler', 0), ('pose.bones["Arm"].rotation_euler', 2),
    ('pose.bones["Twist"].rotation_quaternion', 0), ('pose.bones["Twist"].rotation_quaternion', 2),
    *{('pose.bones["Ball"].rotation_quaternion', i) for i in range(4)},
    ('pose.bones["Hinge"].rotation_quaternion', 0), ('pose.bones["Hinge"].rotation_quaternion', 3),
}


def _doc():
    bones = [{"name": "Root", "parent": None, "head": [0, 0, 0], "tail": [0, 0, 0.2], "roll": 0.0}]
    for i, (name, (mode, lr, ll, four, _o)) in enumerate(BONES.items()):
        bones.append({"name": name, "parent": "Root", "head": [0.1 * i, 0, 0.2], "tail": [0.1 * i, 0.1, 0.3],
                      "roll": 0.3 * i, "rotation_mode": mode, "lock_rotation": lr, "lock_location": ll,
                      "lock_rotations_4d": four})
    bones += [   # a two-bone chain whose end owns a targetless IK: its loc binding moves a goal Empty
        {"name": "Upper", "parent": "Root", "head": [0, 0.5, 0.2], "tail": [0, 0.5, 0.6], "roll": 0.0},
        {"name": "Lower", "parent": "Upper", "head": [0, 0.5, 0.6], "tail": [0, 0.8, 0.9], "use_connect": True,
         "constraints": [{"type": "IK", "name": "IK", "chain_count": 2, "subtarget": "", "use_tail": True}]}]
    return {"format": "waldo-armature", "version": 1, "name": "K", "bones": bones}


def _rigmap():
    binds = []
    for name, (*_x, order) in BONES.items():
        for slot, axis in enumerate(order):
            binds.append({"element": f"{name}.{axis}", "bone": name, "channel": "rot", "axis": axis, "slot": slot,
                          "sign": -1 if slot else 1, "scale": 0.5 if name == "Arm" else 1.0})
    binds.append({"element": "hip.x", "bone": "Base", "channel": "loc", "axis": "x", "slot": None,
                  "sign": 1, "scale": 1.0})
    binds.append({"element": "ik.y", "bone": "Lower", "channel": "loc", "axis": "y", "slot": None,
                  "sign": 1, "scale": 1.0})
    conf = {"name": "All", "phrase": "all", "bones": list(BONES) + ["Lower"],
            "rotation_orders": {n: b[4] for n, b in BONES.items() if b[4]}, "bindings": binds}
    return {"format": "waldo-rigmap", "version": 1, "armature": "K", "elements": [], "total_cost": 0.0,
            "configurations": [conf]}


def _samples():
    out = []
    for i in range(11):      # 0 .. 1 s at 10 Hz
        v = {f"{n}.{a}": 7.0 * (i + 1) * (k + 1) - 20.0 for n, b in BONES.items() for k, a in enumerate(b[4])}
        v.update({"hip.x": 0.03 * i, "ik.y": 0.01 * i})
        out.append((i / 10, v))
    return out


def test_bake_keys_only_the_driven_channels_and_sets_the_range():
    bpy.ops.wm.read_factory_settings(use_empty=True)
    obj = build_armature(_doc(), "K")
    scene = bpy.context.scene
    assert (scene.frame_start, scene.frame_end) == (1, 250)
    doc = _rigmap()
    samples = _samples()
    frames = bake_samples(obj, rigmap_from_dict(doc), samples, fps=10, start_frame=5, scene=scene)
    assert frames == list(range(5, 16))
    assert (scene.frame_start, scene.frame_end) == (5, 15)          # the take's range, not 1-250

    keyed = {(fc.data_path, fc.array_index) for fc in kf.fcurves(obj)}
    assert keyed == EXPECTED                                         # no locked, undriven or idle channel
    goal = bpy.data.objects[obj.pose.bones["Lower"]["waldo_ik_goal"]]
    assert {(fc.data_path, fc.array_index) for fc in kf.fcurves(goal)} == {("location", i) for i in range(3)}

    for pb in obj.pose.bones:            # forget the last pose: only the keys may bring it back
        pb.location, pb.rotation_euler, pb.rotation_quaternion = (0, 0, 0), (0, 0, 0), (1, 0, 0, 0)
    conf = doc["configurations"][0]
    for (_t, v), f in zip(samples, frames):
        scene.frame_set(f)               # Blender evaluates the action
        for name, order in conf["rotation_orders"].items():
            ang = [0.0] * len(order)
            for b in conf["bindings"]:
                if b["bone"] == name and b["channel"] == "rot":
                    ang[b["slot"]] += b["sign"] * b["scale"] * v[b["element"]]
            want = Rotation.from_euler(order.upper(), ang, degrees=True)
            got = Rotation.from_matrix(np.array(obj.pose.bones[name].matrix_basis.to_3x3()))
            assert (got.inv() * want).magnitude() < 1e-5, (name, f)
        base = obj.pose.bones["Base"].matrix_basis.translation
        assert list(base) == pytest.approx([v["hip.x"], 0, 0], abs=1e-6)
        assert obj.pose.bones["Idle"].matrix_basis.to_3x3().is_identity
