"""Registration math on exact synthetic brick poses (plus noise), independent of the tracker."""
import json
from pathlib import Path

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from waldo.assist.registration import BrickObservation, RegistrationRefused, Thresholds, register
from waldo.assist.registration.geometry import bone_rest_matrix, fit_similarity, swing_twist
from waldo.assist.registration.synthetic import build_prop
from waldo.assist.cli import main
from waldo.mapping.armature import load_armature

ROOT = Path(__file__).resolve().parents[1]
LINEAR = {"ultrasonic1": 0.5, "hip.x": 0.0, "hip.y": 0.9, "hip.z": 1.0}


def lamp_rigmap(tmp_dir):
    """The lamp's rig map as ``waldo map`` writes it (default elements: 3 large, medium, ultrasonic, hip)."""
    out = Path(tmp_dir) / "lamp.rigmap.json"
    assert main(["map", str(ROOT / "examples" / "lamp.json"), "-o", str(out)]) == 0
    return json.loads(out.read_text())


@pytest.fixture(scope="module")
def lamp(tmp_path_factory):
    arm = load_armature(ROOT / "examples" / "lamp.json")
    cfg = lamp_rigmap(tmp_path_factory.mktemp("rigmap"))["configurations"][0]
    return arm, cfg, build_prop(arm, cfg, scale=0.8, front=(-1, 0, 0))


def _true_poses(prop, angles, T_cam_prop):
    """Brick poses written out here with scipy: T_cam_B = T_cam_P · T_mount · Rot(axis, angle) (pivot 0)."""
    model = prop.model
    out = {}

    def pose(bid):
        if bid in out:
            return out[bid]
        b = model.bricks[bid]
        if b.parent is None:
            T = T_cam_prop @ prop.T_prop_brick[bid]
        else:
            J = np.eye(4)
            if b.joint is not None:
                J[:3, :3] = Rotation.from_rotvec(np.radians(angles[bid]) * b.joint.axis).as_matrix()
            T = pose(b.parent) @ b.T_parent_brick @ J
        out[bid] = T
        return T
    for bid in model.bricks:
        pose(bid)
    return out


def _camera_pose(rng, d=1.0):
    R = Rotation.from_euler("xyz", [-100 + rng.uniform(-20, 20), rng.uniform(-30, 30), rng.uniform(-20, 20)],
                            degrees=True).as_matrix()
    T = np.eye(4)
    T[:3, :3], T[:3, 3] = R, [rng.uniform(-.1, .1), rng.uniform(-.1, .1), d]
    return T


def _noisy(T, rng, deg, mm):
    N = np.eye(4)
    N[:3, :3] = Rotation.from_rotvec(np.radians(deg) * rng.normal(size=3) / np.sqrt(3)).as_matrix()
    N[:3, 3] = rng.normal(size=3) * mm / 1000 / np.sqrt(3)
    return T @ N


def _transform_error_mm(reg, T_cam_prop, prop, arm, bones):
    """Largest distance (camera frame, mm) between where the estimate and the truth put the rest bones."""
    S_inv = reg.camera_to_character.inverse()
    errs = []
    for b in bones:
        for p in (arm[b].head, arm[b].tail):
            truth = T_cam_prop[:3, :3] @ (prop.scale * np.asarray(p)) + T_cam_prop[:3, 3]
            errs.append(np.linalg.norm(S_inv(np.asarray(p, float)) - truth) * 1000)
    return max(errs)


def test_bone_rest_matrix_matches_blender():
    bpy = pytest.importorskip("bpy")
    from mathutils import Vector
    rng = np.random.default_rng(5)
    cases = [((0, 0, 0), (0, 0, 1), 0.0), ((0, 0, 0), (0, -1, 0), 0.3), ((0, 0, 0), (0, 1, 0), -1.0),
             ((0.67, 0, 1.3), (1.58, 0, 0.15), 0.9076)]
    cases += [(tuple(rng.normal(size=3)), tuple(rng.normal(size=3)), float(rng.uniform(-3, 3))) for _ in range(6)]
    for head, tail, roll in cases:
        M = np.array(bpy.types.Bone.MatrixFromAxisRoll(Vector(np.subtract(tail, head)).normalized(), roll))
        assert np.allclose(bone_rest_matrix(head, tail, roll), M, atol=1e-5), (head, tail, roll)


def test_similarity_fit_recovers_a_known_transform():
    rng = np.random.default_rng(1)
    R = Rotation.random(random_state=3).as_matrix()
    x = rng.normal(size=(12, 3))
    y = 7.5 * x @ R.T + [1.0, -2.0, 0.5]
    S = fit_similarity(x, y)
    assert S.scale == pytest.approx(7.5, rel=1e-9)
    assert np.allclose(S.R, R, atol=1e-9) and np.allclose(S.t, [1.0, -2.0, 0.5], atol=1e-9)
    with pytest.raises(ValueError, match="collinear"):
        fit_similarity(np.outer(np.arange(5.0), [1, 2, 3]), np.outer(np.arange(5.0), [3, 2, 1]))


def test_swing_twist_separates_the_axis_part():
    a = np.array([0.0, 0.6, 0.8])
    twist = Rotation.from_rotvec(np.radians(23.0) * a)
    perp = np.cross(a, [1.0, 0, 0])
    swing = Rotation.from_rotvec(np.radians(4.0) * perp / np.linalg.norm(perp))
    t, s = swing_twist((swing * twist).as_matrix(), a)
    assert t == pytest.approx(23.0, abs=1e-9) and s == pytest.approx(4.0, abs=1e-9)
    assert swing_twist(Rotation.from_rotvec(np.radians(-170) * a).as_matrix(), a)[0] == pytest.approx(-170)


def test_exact_poses_give_exact_offsets_and_transform(lamp):
    arm, cfg, prop = lamp
    rng = np.random.default_rng(2)
    angles = {b: float(rng.uniform(-6, 6)) for b, m in prop.model.bricks.items() if m.joint}
    readings = {el: float(rng.uniform(-500, 500)) for el in ("large1", "large2", "large3", "medium1")}
    readings.update({"ultrasonic1": 0.42, "hip.x": 0.1, "hip.z": -0.2})
    T_cam_prop = _camera_pose(rng)
    poses = _true_poses(prop, angles, T_cam_prop)
    obs = {b: BrickObservation(T) for b, T in poses.items()}
    reg = register(prop.model, obs, readings, arm, cfg).require_ok()
    for b, m in prop.model.bricks.items():
        if m.element:
            assert reg.offsets[m.element] == pytest.approx(readings[m.element] - angles[b], abs=1e-6)
    assert reg.offsets["ultrasonic1"] == 0.42 and reg.offsets["hip.z"] == -0.2
    assert reg.camera_to_character.scale == pytest.approx(1 / prop.scale, rel=1e-9)
    assert _transform_error_mm(reg, T_cam_prop, prop, arm, cfg["bones"]) < 1e-6
    assert reg.fit_rms_mm < 1e-6
    # the bone residual in degrees is the rotation the element angles give each bone
    for bd in cfg["bindings"]:
        if bd["channel"] == "rot":
            b = prop.model.brick_of(bd["element"]).id
            assert reg.bones[bd["bone"]].rest_deg == pytest.approx(abs(angles[b]), abs=1e-6)
    assert not reg.warnings, reg.warnings


def test_noisy_poses_within_1deg_and_5mm(lamp):
    arm, cfg, prop = lamp
    rng = np.random.default_rng(3)
    worst_off, worst_t = 0.0, 0.0
    for trial in range(20):
        angles = {b: float(rng.uniform(-5, 5)) for b, m in prop.model.bricks.items() if m.joint}
        readings = {m.element: float(rng.uniform(-90, 90)) for m in prop.model.bricks.values() if m.element}
        readings.update(LINEAR)
        T_cam_prop = _camera_pose(rng, d=rng.uniform(0.5, 1.5))
        poses = _true_poses(prop, angles, T_cam_prop)
        obs = {b: BrickObservation(_noisy(T, rng, 0.3, 1.0)) for b, T in poses.items()}
        reg = register(prop.model, obs, readings, arm, cfg).require_ok()
        for b, m in prop.model.bricks.items():
            if m.element:
                worst_off = max(worst_off, abs(reg.offsets[m.element] - (readings[m.element] - angles[b])))
        worst_t = max(worst_t, _transform_error_mm(reg, T_cam_prop, prop, arm, cfg["bones"]))
    print(f"\nnoise 0.3 deg / 1 mm per brick: worst offset error {worst_off:.2f} deg, transform {worst_t:.2f} mm")
    assert worst_off < 1.0 and worst_t < 5.0


def test_unseen_brick_refuses_naming_it_and_its_tags(lamp):
    arm, cfg, prop = lamp
    poses = _true_poses(prop, {b: 0.0 for b in prop.model.bricks}, _camera_pose(np.random.default_rng(4)))
    obs = {b: BrickObservation(T, 5, 5, (7, 8)) for b, T in poses.items()}
    obs["large2"] = BrickObservation(None, 0, 5, (4, 5))
    with pytest.raises(RegistrationRefused) as e:
        register(prop.model, obs, {"large1": 0, "large2": 0, "large3": 0, "medium1": 0}, arm, cfg)
    assert [p.brick for p in e.value.problems] == ["large2"]
    assert "brick large2 is not seen (tags 4, 5)" in str(e.value)
    obs["large2"] = BrickObservation(poses["large2"], 1, 5, (4, 5))
    with pytest.raises(RegistrationRefused, match="large2 is seen in only 1 of 5 frames"):
        register(prop.model, obs, {}, arm, cfg)


def test_far_from_rest_says_which_brick_to_turn_and_by_how_much(lamp):
    arm, cfg, prop = lamp
    angles = {b: 0.0 for b in prop.model.bricks}
    turned = prop.model.brick_of("large3").id
    angles[turned] = 15.0
    poses = _true_poses(prop, angles, _camera_pose(np.random.default_rng(6)))
    reg = register(prop.model, {b: BrickObservation(T) for b, T in poses.items()},
                   {"large1": 1.0, "large2": 2.0, "large3": 3.0, "medium1": 4.0, **LINEAR}, arm, cfg)
    rest = [p for p in reg.problems if p.kind == "rest"]
    assert [p.brick for p in rest] == [turned]
    bone = next(bd["bone"] for bd in cfg["bindings"] if bd["element"] == "large3")
    assert f"turn brick {turned} by -15.0°" in rest[0].message and bone in rest[0].message
    assert reg.offsets["large3"] == pytest.approx(3.0 - 15.0, abs=1e-6)    # still computed, but refused
    with pytest.raises(RegistrationRefused):
        reg.require_ok()
    # a looser limit accepts it
    assert register(prop.model, {b: BrickObservation(T) for b, T in poses.items()},
                    {"large1": 1.0, "large2": 2.0, "large3": 3.0, "medium1": 4.0, **LINEAR}, arm, cfg,
                    Thresholds(max_rest_deg=20, max_bone_mm=200)).ok


def swung_poses(prop, d=1.0, deg=8.0):
    """Rest poses with brick large1 turned ``deg`` off its joint axis: (poses, that brick's id)."""
    poses = _true_poses(prop, {b: 0.0 for b in prop.model.bricks}, _camera_pose(np.random.default_rng(7), d=d))
    victim = prop.model.brick_of("large1").id
    axis = prop.model.bricks[victim].joint.axis
    perp = np.cross(axis, [0, 0, 1.0]) if abs(axis[2]) < 0.9 else np.cross(axis, [1.0, 0, 0])
    W = np.eye(4)
    W[:3, :3] = Rotation.from_rotvec(np.radians(deg) * perp / np.linalg.norm(perp)).as_matrix()
    poses[victim] = poses[victim] @ W
    return poses, victim


def test_brick_off_its_axis_and_missing_reading_are_reported(lamp):
    arm, cfg, prop = lamp
    poses, victim = swung_poses(prop)
    reg = register(prop.model, {b: BrickObservation(T) for b, T in poses.items()},
                   {"large2": 0.0, "large3": 0.0, "medium1": 0.0, **LINEAR}, arm, cfg, Thresholds(max_bone_mm=500))
    kinds = {(p.kind, p.brick or p.element) for p in reg.problems}
    assert ("swing", victim) in kinds and ("reading", victim) in kinds
    swing = next(p for p in reg.problems if p.kind == "swing")
    assert swing.value == pytest.approx(8.0, abs=1e-6)
