"""Pose distance read from Blender (blender/indicators.py) and `waldo indicators`, against an
independent forward kinematics of the lamp built with scipy from examples/lamp.json."""
import json
import math
from pathlib import Path

import cv2
import numpy as np
import pytest
from scipy.integrate import trapezoid
from scipy.spatial.transform import Rotation

bpy = pytest.importorskip("bpy")

from waldo.assist.cli import main  # noqa: E402
from waldo.blender import indicators as bind  # noqa: E402
from waldo.blender import keyframes as kf  # noqa: E402
from waldo.blender.armature_io import build_armature  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
LAMP = json.loads((ROOT / "examples/lamp.json").read_text())
BONES = [b["name"] for b in LAMP["bones"]]
OBJ = dict(location=(0.3, -0.2, 0.1), rotation=(0.0, 0.0, 25.0), scale=1.5)     # both objects, degrees
TARGET = {"Base": ((0.0, 0.0, 40.0), (0.05, 0.02, 0.0)), "LowerArm": ((30.0, 0, 0), None),
          "UpperArm": ((-45.0, 0, 0), None), "Head": ((20.0, 10.0, 0), None)}
KEYS = {1: {}, 12: {"Base": ((0, 0, 20.0), (0.02, 0.01, 0.0)), "LowerArm": ((10.0, 0, 0), None)},
        24: TARGET}


# ---- independent model: Blender's bone conventions written out with scipy -------------------------
def _rest(b):
    """Armature-space rest matrix: y along head→tail, the minimal rotation from +Y (roll 0 in the lamp)."""
    d = np.subtract(b["tail"], b["head"])
    d /= np.linalg.norm(d)
    axis = np.cross([0, 1, 0], d)
    rot = Rotation.from_rotvec(axis / np.linalg.norm(axis) * math.acos(np.clip(d[1], -1, 1)))
    m = np.eye(4)
    m[:3, :3], m[:3, 3] = rot.as_matrix() @ Rotation.from_euler("y", b["roll"]).as_matrix(), b["head"]
    return m


def _trs(loc, euler_deg, scale=1.0):
    m = np.eye(4)
    m[:3, :3] = Rotation.from_euler("xyz", euler_deg, degrees=True).as_matrix() * scale
    m[:3, 3] = loc
    return m


def _world_pose(pose):
    """Per bone (world head, world rotation) for ``pose`` = {bone: (euler XYZ deg, location or None)}."""
    obj = _trs(OBJ["location"], OBJ["rotation"], OBJ["scale"])
    rest = {b["name"]: _rest(b) for b in LAMP["bones"]}
    arm = {}
    for b in LAMP["bones"]:                                     # parents come first in the file
        eul, loc = pose.get(b["name"], ((0, 0, 0), None))
        basis = _trs(loc if loc is not None else (0, 0, 0), eul)
        p = b["parent"]
        arm[b["name"]] = (arm[p] @ np.linalg.inv(rest[p]) @ rest[b["name"]] if p else rest[b["name"]]) @ basis
    world = {n: obj @ m for n, m in arm.items()}
    pos = np.array([world[n][:3, 3] for n in BONES])
    rot = np.array([world[n][:3, :3] / OBJ["scale"] for n in BONES])
    return pos, rot


def _expected_D(cur, tgt, rest, angle="geodesic"):
    def dist(a, b):
        if angle == "geodesic":
            th = np.degrees((Rotation.from_matrix(a[1]).inv() * Rotation.from_matrix(b[1])).magnitude())
        else:
            th = np.linalg.norm(Rotation.from_matrix(a[1]).as_euler("xyz", degrees=True)
                                - Rotation.from_matrix(b[1]).as_euler("xyz", degrees=True), axis=1)
        return np.linalg.norm(a[0] - b[0], axis=1), th
    dn, tn = dist(rest, tgt)
    d, t = dist(cur, tgt)
    return 100 * 0.5 * (d.sum() / dn.sum() + t.sum() / tn.sum())


# ---- building the scene ---------------------------------------------------------------------------
def _pose(obj, pose):
    for pb in obj.pose.bones:
        eul, loc = pose.get(pb.name, ((0, 0, 0), None))
        pb.rotation_mode = "XYZ"
        pb.rotation_euler = [math.radians(a) for a in eul]
        pb.location = loc if loc is not None else (0, 0, 0)


def _scene():
    bpy.ops.wm.read_factory_settings(use_empty=True)
    objs = []
    for name in ("Lamp", "TargetLamp"):
        o = build_armature(LAMP, name)
        o.location, o.scale = OBJ["location"], (OBJ["scale"],) * 3
        o.rotation_euler = [math.radians(a) for a in OBJ["rotation"]]
        objs.append(o)
    char, target = objs
    _pose(target, TARGET)
    for f, pose in KEYS.items():
        _pose(char, pose)
        kf.insert_keyframe(char, f)
    bpy.context.scene.render.fps = 24
    return char, target


@pytest.fixture
def blend(tmp_path):
    _scene()
    path = tmp_path / "lamp.blend"
    bpy.ops.wm.save_as_mainfile(filepath=str(path))
    return path


def test_read_pose_is_the_world_pose_of_the_bone_matrices():
    char, _ = _scene()
    pose = bind.read_pose(char, 12)
    pos, rot = _world_pose(KEYS[12])
    assert pose.names == tuple(BONES)
    assert np.allclose(pose.positions, pos, atol=1e-5) and np.allclose(pose.rotations, rot, atol=1e-5)
    rest = bind.rest_pose(char)
    rpos, rrot = _world_pose({})
    assert np.allclose(rest.positions, rpos, atol=1e-5) and np.allclose(rest.rotations, rrot, atol=1e-5)
    basis = bind.read_pose(char, 12, ["Base"], space="basis")       # the pose bone's own channels
    assert np.allclose(basis.positions[0], KEYS[12]["Base"][1], atol=1e-6)
    assert np.allclose(basis.rotations[0], Rotation.from_euler("xyz", KEYS[12]["Base"][0], degrees=True)
                       .as_matrix(), atol=1e-6)


def test_evaluate_over_keyed_frames_matches_independent_D():
    char, target = _scene()
    res = bind.evaluate(char, target)                          # keyed frames, armature rest as rest pose
    assert [f for f, _ in res] == sorted(KEYS)
    tgt, rest = _world_pose(TARGET), _world_pose({})
    for f, pd in res:
        assert pd.D == pytest.approx(_expected_D(_world_pose(KEYS[f]), tgt, rest), abs=1e-3)
    assert res[0][1].D == pytest.approx(100, abs=1e-3) and res[-1][1].D == pytest.approx(0, abs=1e-3)
    eu = bind.evaluate(char, target, [12], angle="euler")
    assert eu[0][1].D == pytest.approx(_expected_D(_world_pose(KEYS[12]), tgt, rest, "euler"), abs=1e-3)
    assert eu[0][1].D != pytest.approx(res[1][1].D, abs=1e-2)


def test_logger_samples_the_live_pose():
    char, target = _scene()
    kf.delete_all(char)                            # posed by hand from now on, as the live link does
    _pose(char, KEYS[12])                          # the pose when the test starts is the initial pose
    clock = iter([100.0, 100.25, 100.5, 100.75]).__next__
    heard = []
    log = bind.PoseDistanceLogger(char, target, clock=clock, on_notice=lambda t, d: heard.append((t, d)))
    log.register()
    assert bpy.app.timers.is_registered(log._timer)
    steps = [KEYS[12], {k: v for k, v in TARGET.items() if k != "Head"}, TARGET]
    for pose in steps:
        _pose(char, pose)
        assert log.tick() == pytest.approx(0.25)
    log.unregister()
    assert not bpy.app.timers.is_registered(log._timer)
    tgt, rest = _world_pose(TARGET), _world_pose(KEYS[12])
    assert [t for t, _ in log.rows] == pytest.approx([0.25, 0.5, 0.75])
    want = [_expected_D(_world_pose(pose), tgt, rest) for pose in steps]
    assert want[0] == pytest.approx(100) and want[-1] == pytest.approx(0, abs=1e-9)
    assert [d for _, d in log.rows] == pytest.approx(want, abs=1e-3)
    first = next(k for k, w in enumerate(want) if w <= 10.0)           # the paper's 10 % notice
    assert log.notice_t == pytest.approx(0.25 * (first + 1))
    assert heard == [(log.notice_t, log.rows[first][1])]
    assert bind.PoseDistanceLogger(char, target).csv_text() == "t_s,D_percent\n"


def test_cli_table_json_and_work_from_a_logger_csv(blend, tmp_path, capsys):
    tgt, rest = _world_pose(TARGET), _world_pose({})
    assert main(["indicators", str(blend), "--object", "Lamp", "--target", "TargetLamp", "--json"]) == 0
    out = capsys.readouterr().out
    doc = json.loads(out[out.index("{"):])
    assert [r["frame"] for r in doc["frames"]] == [1, 12, 24]
    for r in doc["frames"]:
        assert r["D_percent"] == pytest.approx(_expected_D(_world_pose(KEYS[r["frame"]]), tgt, rest), abs=1e-3)
    # a log as the logger writes it: D falls 100 → 0 linearly over 4 s, then stays at 0
    t = np.arange(0, 6.25, 0.25)
    d = np.clip(100 * (1 - t / 4), 0, None)
    csv = tmp_path / "pose_log.csv"
    csv.write_text("t_s,D_percent\n" + "".join(f"{a},{b}\n" for a, b in zip(t, d)))
    assert main(["indicators", str(blend), "--object", "Lamp", "--target", "TargetLamp", "--frames", "12",
                 "--rest-frame", "1", "--bones", "Lower*,Upper*", "--log", str(csv), "--json"]) == 0
    out = capsys.readouterr().out
    doc = json.loads(out[out.index("{"):])
    k = t <= 4
    assert doc["work"]["T_s"] == pytest.approx(4.0)
    assert doc["work"]["W_percent"] == pytest.approx(trapezoid(d[k], t[k]) / 4) == pytest.approx(50)
    assert doc["work"]["notice_s"] == pytest.approx(3.75)          # first sample with D ≤ 10 %
    sub = [BONES.index("LowerArm"), BONES.index("UpperArm")]
    cur = tuple(a[sub] for a in _world_pose(KEYS[12]))
    assert doc["frames"][0]["D_percent"] == pytest.approx(
        _expected_D(cur, tuple(a[sub] for a in tgt), tuple(a[sub] for a in rest)), abs=1e-3)
    # the plain table names every frame
    assert main(["indicators", str(blend), "--object", "Lamp", "--target", "TargetLamp"]) == 0
    lines = capsys.readouterr().out.splitlines()
    assert [ln.split()[0] for ln in lines if ln.split() and ln.split()[0].isdigit()] == ["1", "12", "24"]


def test_cli_png_draws_the_curve_and_threshold(blend, tmp_path, capsys):
    png, log = tmp_path / "curve.png", tmp_path / "new_log.csv"
    assert main(["indicators", str(blend), "--object", "Lamp", "--target", "TargetLamp", "--frames", "1-24",
                 "--log", str(log), "--png", str(png)]) == 0
    out = capsys.readouterr().out
    assert "amount of work W" in out and log.is_file()
    t, d = np.loadtxt(log, delimiter=",", skiprows=1).T
    assert t == pytest.approx((np.arange(1, 25) - 1) / 24, abs=1e-6) and d[0] == pytest.approx(100, abs=1e-3)
    img = cv2.imread(str(png))
    assert img is not None and img.shape[0] > 200 and img.shape[1] > 300
    from waldo.render.curves import CURVE_BGR, THRESHOLD_BGR
    near = lambda c: np.linalg.norm(img.astype(int) - c, axis=2) < 30   # noqa: E731
    cy, cx = np.nonzero(near(CURVE_BGR))
    ty, tx = np.nonzero(near(THRESHOLD_BGR) & (np.arange(img.shape[1]) > 150)[None])
    y100, y0 = cy[cx == cx.min()].mean(), cy[cx == cx.max()].mean()      # D = 100 % at left, 0 % at right
    assert d[-1] == pytest.approx(0, abs=1e-3) and y0 > y100
    assert np.median(ty) == pytest.approx(y0 - 0.10 * (y0 - y100), abs=4)   # the 10 % line
    row = near(THRESHOLD_BGR)[int(np.median(ty))]
    assert np.count_nonzero(np.diff(row.astype(int)) == 1) > 10          # dashed: many separate dashes


@pytest.mark.parametrize("extra, message", [
    (["--target", "Nope"], "no armature object named 'Nope'"),
    (["--target", "Lamp"], "same object"),
    (["--target", "TargetLamp", "--frames", "1,x"], "--frames"),
    (["--target", "TargetLamp", "--bones", "Tail*"], "no bone"),
    (["--target", "TargetLamp", "--png", "curve.jpg"], ".png"),
    (["--target", "Drone"], "has no bone"),
    (["--target", "TargetLamp", "--log", "BAD"], "line 2"),
])
def test_cli_errors_are_one_line(tmp_path, capsys, extra, message):
    _scene()
    build_armature(json.loads((ROOT / "examples/drone.json").read_text()), "Drone")
    blend = tmp_path / "lamp.blend"
    bpy.ops.wm.save_as_mainfile(filepath=str(blend))
    bad = tmp_path / "bad.csv"
    bad.write_text("t_s,D_percent\nzero,hundred\n")
    extra = [str(bad) if e == "BAD" else e for e in extra]
    capsys.readouterr()
    assert main(["indicators", str(blend), "--object", "Lamp"] + extra) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("waldo: ") and message in err[0]


def test_cli_missing_file_and_unkeyed_character(tmp_path, capsys):
    assert main(["indicators", str(tmp_path / "none.blend"), "--object", "A", "--target", "B"]) == 2
    assert "no such .blend file" in capsys.readouterr().err
    char, _ = _scene()
    kf.delete_all(char)
    _pose(char, {})
    blend = tmp_path / "still.blend"
    bpy.ops.wm.save_as_mainfile(filepath=str(blend))
    assert main(["indicators", str(blend), "--object", "Lamp", "--target", "TargetLamp"]) == 2
    assert "no keyframes" in capsys.readouterr().err
    # a target in the rest pose gives D nothing to normalise by
    assert main(["indicators", str(blend), "--object", "TargetLamp", "--target", "Lamp", "--frames", "1"]) == 2
    assert "rest pose" in capsys.readouterr().err
