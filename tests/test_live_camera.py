"""``waldo live --camera``: the hip from a depth recording and the EV3 brick drive Blender together.

A rendered person (ground truth: a 20 cm step to their right) is written to an .oni file; ``waldo live``
plays it at its own pace beside the simulated brick, registers the rest pose from the first readings of
both, and streams to the real Blender-side live-link server in the bpy module.  The Base bone's location
must follow the person's true step through the rig map's hip bindings.
"""
import json
from pathlib import Path

import numpy as np
import pytest

from waldo.assist.cli import main
from waldo.capture.ev3.sim import FaultPlan, SimBrick, SimServer, StaticScript
from waldo.capture.rgbd import write_oni
from waldo.capture.rgbd.frames import Intrinsics, RGBDFrame
from livelink_driver import run_ticking
from waldo.render.person import PersonPose, PersonRenderer, PersonScene, ramp

bpy = pytest.importorskip("bpy")
ROOT = Path(__file__).resolve().parents[1]
INTR = Intrinsics(525.0, 525.0, 320.0, 240.0, 640, 480)


@pytest.fixture(scope="module")
def sidestep_oni(tmp_path_factory):
    poses = ramp(8, 15, 24, PersonPose(0.0, 2.5), x=-0.20)          # world -x is the person's right
    scene = PersonScene(poses, camera_height=1.0, pitch_deg=0.0, wall_y=3.5, seed=31,
                        intrinsics={"fx": 525.0, "fy": 525.0, "cx": 320.0, "cy": 240.0, "width": 640, "height": 480})
    with PersonRenderer(scene) as r:
        frames, truth = [], []
        for k in range(scene.frames):
            f = r.frame(k)
            frames.append(RGBDFrame(f.color, f.depth, f.timestamp, k, INTR))
            truth.append(f.truth["hip_user"])
    path = tmp_path_factory.mktemp("livecam") / "sidestep.oni"
    write_oni(path, frames)
    return path, np.array(truth)


def test_live_camera_hip_moves_the_base_bone(sidestep_oni, tmp_path, capsys):
    from waldo.blender.armature_io import build_armature
    from waldo.blender.livelink.apply import BlenderApplier
    from waldo.blender.livelink.server import LiveLinkServer
    from waldo.blender.posing import Poser
    from waldo.blender.rigmap import load_rigmap

    oni, truth = sidestep_oni
    step = truth[-1] - truth[0]
    assert step == pytest.approx([0.20, 0.0, 0.0], abs=1e-6)       # the person's right is user +x
    rigmap = tmp_path / "lamp.json"
    assert main(["map", str(ROOT / "examples/lamp.json"), "--elements", "3xlarge,1xmedium,hip", "-o",
                 str(rigmap)]) == 0
    doc = json.loads(rigmap.read_text())
    conf = doc["configurations"][0]
    hip_binds = [b for b in conf["bindings"] if b["element"].startswith("hip.")]
    assert {b["element"] for b in hip_binds} == {"hip.x", "hip.y", "hip.z"}

    brick = SimBrick({"A": "large", "B": "large", "C": "large", "D": "medium"},
                     StaticScript({"A": 0, "B": 0, "C": 0, "D": 0}), FaultPlan(latency_s=0.002))
    sim = SimServer(brick, port=0, beacon_port=None).start()
    bpy.ops.wm.read_factory_settings(use_empty=True)
    obj = build_armature(json.loads((ROOT / "examples/lamp.json").read_text()), "Lamp")
    poser = Poser(obj, load_rigmap(rigmap))
    server = LiveLinkServer("tok", BlenderApplier(obj, poser), port=0)
    port = server.start()[1]
    take = tmp_path / "take.jsonl"
    argv = ["live", str(rigmap), "--token", "tok", "--blender-port", str(port),
            "--brick", f"wifi:127.0.0.1:{sim.port}:{brick.serial}", "--camera", str(oni), "--register-now",
            "--rate", "50", "--duration", "2.6", "--take", str(take)]
    try:
        rc = run_ticking(server, argv)
    finally:
        sim.stop()
    out = capsys.readouterr()
    assert rc == 0, out.err
    assert "registered the rest pose from the first readings" in out.out
    assert "no reading yet" not in out.out                     # both streams were in the registration
    assert set(poser.offsets) >= {"hip.x", "hip.y", "hip.z", "large1", "medium1"}
    loc = np.array(obj.pose.bones["Base"].location)
    expected = np.zeros(3)
    for b in hip_binds:
        axis = "xyz".index(b["axis"])
        expected[axis] += b["sign"] * b["scale"] * step["xyz".index(b["element"][-1])]
    assert np.abs(loc - expected).max() <= 0.03, (loc, expected)
    from waldo.capture.take import read_take
    rec = read_take(take)
    ids = {e["id"] for e in rec.elements}
    assert {"hip.x", "hip.y", "hip.z", "large1"} <= ids
    hip_samples = [s for s in rec.samples if "hip.x" in s["values"]]
    assert 30 <= len(hip_samples) <= 47                         # one per frame that was tracked in time


def test_live_camera_errors_are_one_line(tmp_path, capsys):
    rigmap = tmp_path / "lamp.json"
    assert main(["map", str(ROOT / "examples/lamp.json"), "--elements", "3xlarge,1xmedium,hip", "-o",
                 str(rigmap)]) == 0
    brick = SimBrick({"A": "large"}, StaticScript({"A": 0}), FaultPlan(latency_s=0.001))
    sim = SimServer(brick, port=0, beacon_port=None).start()
    try:
        capsys.readouterr()
        assert main(["live", str(rigmap), "--token", "t", "--brick", f"wifi:127.0.0.1:{sim.port}:{brick.serial}",
                     "--camera", str(tmp_path / "missing.oni")]) == 2
    finally:
        sim.stop()
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "no such recording" in err
