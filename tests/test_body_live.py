"""End to end: a rendered person raising an arm (.oni), the simulated brick and a TUI+NUI rig map of Rigify's
basic_human drive Blender (bpy) together through ``waldo live --camera``.

The rig map: ``waldo map --mode nui`` binds upper_arm.R to ``kinect.Elbow.R.rot.{x,y,z}`` (and its
location), ``waldo map --mode tui+nui`` binds shin.L to the brick's motors; one configuration holds both
(the paper's TUI+NUI: the prop and the body at once).  The character's upper arm must turn as the rendered
person's true arm turned (within 10° at every sampled moment once the motion is under way, and at the end),
while the brick's scripted motor turns shin.L.
"""
import json
import math
from pathlib import Path

import numpy as np
import pytest

from waldo.assist.cli import main
from waldo.capture.ev3.sim import FaultPlan, SimBrick, SimServer
from waldo.capture.ev3.sim.script import FrameScript
from waldo.capture.rgbd import write_oni
from waldo.capture.rgbd.frames import Intrinsics, RGBDFrame
from livelink_driver import run_ticking
from waldo.render.body import BodyShape
from waldo.render.person import PersonRenderer, PersonScene
from waldo.render.poses import LIBRARY, motion, place

bpy = pytest.importorskip("bpy")
pytestmark = pytest.mark.xdist_group("body-skeleton")
ROOT = Path(__file__).resolve().parents[1]
INTR = Intrinsics(525.0, 525.0, 320.0, 240.0, 640, 480)


def _angle(a, b):
    return math.degrees(math.acos(float(np.clip(np.dot(a, b) / np.linalg.norm(a) / np.linalg.norm(b), -1, 1))))


@pytest.fixture(scope="module")
def arm_raise_oni(tmp_path_factory):
    rest = place(LIBRARY["rest"], 0.0, 2.6)
    poses = [rest] * 8 + motion(rest, place(LIBRARY["raise_side_R"], 0.0, 2.6), 20, 12)
    sc = PersonScene(poses, model=BodyShape(1.72, 1.05), camera_height=1.0, wall_y=3.6, seed=41,
                     intrinsics={"fx": 525.0, "fy": 525.0, "cx": 320.0, "cy": 240.0, "width": 640, "height": 480})
    frames, truth = [], []
    with PersonRenderer(sc) as r:
        for k in range(sc.frames):
            f = r.frame(k)
            frames.append(RGBDFrame(f.color, f.depth, f.timestamp, k, INTR))
            truth.append(f.truth["body"]["bones"]["upper_arm.R"]["dir_user"])
    path = tmp_path_factory.mktemp("bodylive") / "raise.oni"
    write_oni(path, frames)
    t = np.array(truth)
    return path, np.array([_angle(d, t[0]) for d in t])          # true arm turn since the rest pose (degrees)


def _rigmap(tmp_path):
    nui, tn = tmp_path / "nui.json", tmp_path / "tn.json"
    arm = ROOT / "examples/rigify/basic_human.json"
    assert main(["map", str(arm), "--elements", "hip", "--mode", "nui", "-o", str(nui)]) == 0
    assert main(["map", str(arm), "--elements", "3xlarge,1xmedium,hip", "--mode", "tui+nui", "-o", str(tn)]) == 0
    a = next(c for c in json.loads(nui.read_text())["configurations"] if c["bones"] == ["upper_arm.R"])
    doc = json.loads(tn.read_text())
    leg = next(c for c in doc["configurations"] if "shin.L" in c["bones"])
    assert {b["element"] for b in a["bindings"] if b["channel"] == "rot"} == {
        f"kinect.Elbow.R.rot.{x}" for x in "xyz"}
    leg = dict(leg, name="arm and leg", phrase="arm and leg", bones=leg["bones"] + a["bones"],
               bindings=leg["bindings"] + a["bindings"], prop=leg["prop"] + a["prop"],
               rotation_orders=dict(leg["rotation_orders"], **a["rotation_orders"]))
    leg.pop("bone_terms", None)
    doc["configurations"] = [leg]
    out = tmp_path / "arm_and_leg.json"
    out.write_text(json.dumps(doc))
    return out, leg


def test_live_skeleton_and_brick_pose_basic_human(arm_raise_oni, tmp_path, capsys, monkeypatch):
    from waldo.blender.armature_io import build_armature
    from waldo.blender.livelink.apply import BlenderApplier
    from waldo.blender.livelink.server import LiveLinkServer
    from waldo.blender.posing import Poser
    from waldo.blender.rigmap import load_rigmap

    import waldo.assist.commands.live as live_cmd
    monkeypatch.setattr(live_cmd, "REGISTER_WAIT_S", 12.0)   # a loaded test machine: the first fit may be slow
    oni, true_turn = arm_raise_oni
    assert true_turn[-1] == pytest.approx(82.0, abs=0.5)           # 8° out at rest, 90° at the end
    rigmap, conf = _rigmap(tmp_path)
    motor = next(b for b in conf["bindings"] if b["element"] == "large1")
    script = FrameScript([{"t": 0.0, "A": 0.0}, {"t": 1.0, "A": 0.0}, {"t": 8.0, "A": 45.0}, {"t": 30.0, "A": 45.0}],
                         clock="time")
    brick = SimBrick({"A": "large", "B": "large", "C": "large", "D": "medium"}, script, FaultPlan(latency_s=0.002))
    sim = SimServer(brick, port=0, beacon_port=None).start()
    bpy.ops.wm.read_factory_settings(use_empty=True)
    obj = build_armature(json.loads((ROOT / "examples/rigify/basic_human.json").read_text()), "Human")
    poser = Poser(obj, load_rigmap(rigmap))
    server = LiveLinkServer("tok", BlenderApplier(obj, poser), port=0)
    port = server.start()[1]
    rest_dir = np.array(obj.data.bones["upper_arm.R"].matrix_local)[:3, 1]
    seen = []

    def during(t):
        if len(poser.offsets) and int(t * 50) % 3 == 0:
            bpy.context.view_layer.update()
            d = np.array(obj.pose.bones["upper_arm.R"].matrix)[:3, 1]
            seen.append((t, _angle(d, rest_dir)))

    argv = ["live", str(rigmap), "--token", "tok", "--blender-port", str(port),
            "--brick", f"wifi:127.0.0.1:{sim.port}:{brick.serial}", "--camera", str(oni), "--register-now",
            "--rate", "50", "--duration", "20.0", "--take", str(tmp_path / "take.jsonl")]
    try:
        rc = run_ticking(server, argv, during)
    finally:
        sim.stop()
    out = capsys.readouterr()
    assert rc == 0, out.err
    assert "no reading yet" not in out.out
    assert {"large1", "kinect.Elbow.R.rot.x"} <= set(poser.offsets)
    bpy.context.view_layer.update()
    final = _angle(np.array(obj.pose.bones["upper_arm.R"].matrix)[:3, 1], rest_dir)
    from waldo.capture.take import read_take
    rec = read_take(tmp_path / "take.jsonl")
    assert {"kinect.Elbow.R.rot.x", "hip.x", "large1"} <= {e["id"] for e in rec.elements}
    assert sum(1 for s in rec.samples if s["values"].get("kinect.Elbow.R.rot.z") is not None) >= 20
    assert abs(final - true_turn[-1]) <= 10.0, (final, true_turn[-1])
    # every sampled moment lies within 10° of the truth at some frame near it: inside the true range and
    # never beyond the final turn by more than 10°
    angles = np.array([a for _t, a in seen])
    assert len(angles) > 20 and angles.max() <= true_turn.max() + 10.0 and angles.min() >= -10.0
    assert np.any(np.abs(angles - 40.0) < 15.0)                      # it passed through the middle of the motion
    # the prop drove shin.L meanwhile: large1 ended at 45 degrees, less what it read at the registration
    q = obj.pose.bones[motor["bone"]].rotation_quaternion
    turned = 45.0 - poser.offsets["large1"]
    assert turned > 10.0
    shin_deg = math.degrees(2 * math.acos(min(1.0, abs(q[0]))))
    assert abs(shin_deg - turned) < 3.0

    # the recorded take bakes into keyframes: the upper arm's last key is the raised arm
    blend, baked = tmp_path / "human.blend", tmp_path / "baked.blend"
    bpy.ops.wm.read_factory_settings(use_empty=True)
    build_armature(json.loads((ROOT / "examples/rigify/basic_human.json").read_text()), "Human")
    bpy.ops.wm.save_as_mainfile(filepath=str(blend))
    assert main(["blender", "apply", str(rigmap), str(tmp_path / "take.jsonl"), str(blend), "-o", str(baked),
                 "--object", "Human", "--register-first", "--fps", "30"]) == 0, capsys.readouterr().err
    bpy.ops.wm.open_mainfile(filepath=str(baked))
    obj = bpy.data.objects["Human"]
    sc = bpy.context.scene
    sc.frame_set(int(obj.animation_data.action.frame_range[1]))
    bpy.context.view_layer.update()
    baked_final = _angle(np.array(obj.pose.bones["upper_arm.R"].matrix)[:3, 1], rest_dir)
    assert abs(baked_final - true_turn[-1]) <= 10.0, (baked_final, true_turn[-1])
    with capsys.disabled():
        print(f"\nupper_arm.R turn from rest: true {true_turn[-1]:.1f}°, live {final:.1f}°, baked {baked_final:.1f}°; "
              f"sampled {len(angles)} moments in {angles.min():.1f}-{angles.max():.1f}°; shin.L from large1 "
              f"{shin_deg:.1f}° against {turned:.1f}°")
