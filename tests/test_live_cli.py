"""``waldo live``: the simulated EV3 brick drives an armature through the real Blender-side live-link server.

The server runs in the bpy module; the test's main thread calls its ``tick`` (what Blender's timer does)
while ``waldo live`` runs in a thread.  Bone rotations are checked against scipy's Rotation computed from
the rig map's bindings, keys by evaluating the F-curves.
"""
import json
import math
import socket
from pathlib import Path

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from waldo.assist.cli import main
from waldo.assist.live import LiveSession, SessionError, plan_elements
from waldo.capture.ev3.sim import FaultPlan, SimBrick, SimServer, StaticScript
from waldo.capture.ev3.stream import Event, Sample
from livelink_driver import run_ticking

ROOT = Path(__file__).resolve().parents[1]
PORTS = {"A": "large", "B": "large", "C": "large", "D": "medium", "4": "touch"}


def _free_port():
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


@pytest.fixture(scope="module")
def rigmap_path(tmp_path_factory):
    out = tmp_path_factory.mktemp("live") / "lamp.rigmap.json"
    assert main(["map", str(ROOT / "examples/lamp.json"), "--elements", "3xlarge,1xmedium,1xtouch",
                 "--mode", "tui", "-o", str(out)]) == 0
    return out


@pytest.fixture
def sim():
    script = StaticScript({"A": 10, "B": 20, "C": -30, "D": 40, "4": 0})
    brick = SimBrick(PORTS, script, FaultPlan(latency_s=0.002))
    server = SimServer(brick, port=0, beacon_port=None).start()
    yield script, f"wifi:127.0.0.1:{server.port}:{brick.serial}"
    server.stop()


def _expected_matrix(conf, deltas, bone):
    order = conf["rotation_orders"][bone]
    angles = [0.0] * len(order)
    for b in conf["bindings"]:
        if b["bone"] == bone and b["channel"] == "rot":
            angles[b["slot"]] += b["sign"] * b["scale"] * deltas[b["element"]]
    return Rotation.from_euler(order.upper(), angles, degrees=True).as_matrix()   # intrinsic, R_o0·R_o1·R_o2


def test_live_poses_blender_from_the_brick_and_touch_keys(rigmap_path, sim, capsys):
    bpy = pytest.importorskip("bpy")
    from waldo.blender import keyframes as kf
    from waldo.blender.armature_io import build_armature
    from waldo.blender.livelink.apply import BlenderApplier
    from waldo.blender.livelink.server import LiveLinkServer
    from waldo.blender.posing import Poser
    from waldo.blender.rigmap import load_rigmap as load_blender_rigmap

    script, spec = sim
    doc = json.loads(rigmap_path.read_text())
    conf = next(c for c in doc["configurations"] if c["phrase"] == "lower arm")
    bpy.ops.wm.read_factory_settings(use_empty=True)
    obj = build_armature(json.loads((ROOT / "examples/lamp.json").read_text()), "Lamp")
    bpy.context.scene.frame_set(7)
    poser = Poser(obj, load_blender_rigmap(rigmap_path))
    server = LiveLinkServer("tok", BlenderApplier(obj, poser), port=0)
    port = server.start()[1]
    argv = ["live", str(rigmap_path), "--token", "tok", "--blender-port", str(port), "--brick", spec,
            "--configuration", "lower arm", "--register-now", "--rate", "50", "--duration", "1.6"]
    stage = [0]

    def during(t):
        if stage[0] == 0 and t > 0.5:                      # registered by now: move the motors
            for p, v in {"A": 25, "B": 5, "C": -10}.items():
                script.set(p, v)
            stage[0] = 1
        elif stage[0] == 1 and t > 0.9:
            script.set("4", 1)                           # press the touch sensor
            stage[0] = 2
        elif stage[0] == 2 and t > 1.1:
            script.set("4", 0)
            stage[0] = 3
    rc = run_ticking(server, argv, during)
    out = capsys.readouterr()
    assert rc == 0, out.err
    assert poser.config.name == conf["name"]                   # the session switched Blender's configuration
    assert poser.offsets == {"large1": 10.0, "large2": 20.0, "large3": -30.0, "medium1": 40.0}   # 1st reading
    deltas = {"large1": 15.0, "large2": -15.0, "large3": 20.0}
    for bone in conf["bones"]:
        got = np.array(obj.pose.bones[bone].matrix_basis)[:3, :3]
        assert np.allclose(got, _expected_matrix(conf, deltas, bone), atol=1e-5), bone
    curves = {(fc.data_path, fc.array_index): fc for fc in kf.fcurves(obj)}
    for bone in conf["bones"]:                                  # the press keyed the configuration's bones
        assert any(p.startswith(f'pose.bones["{bone}"]') for p, _ in curves), bone
    fc = curves[('pose.bones["Head"].rotation_quaternion', 0)] if ('pose.bones["Head"].rotation_quaternion', 0) \
        in curves else next(c for (p, i), c in curves.items() if p.startswith('pose.bones["Head"].rotation'))
    assert [round(k.co.x) for k in fc.keyframe_points] == [7]
    assert "1 commands (1 presses)" in out.out and list(server.refusals) == []
    sent = int(out.out.split("sent ")[1].split()[0])
    assert 40 <= sent <= 90 and server.stats["applied"] >= sent


def test_live_errors_are_one_line(rigmap_path, sim, capsys, monkeypatch):
    script, spec = sim
    monkeypatch.delenv("WALDO_TOKEN", raising=False)
    assert main(["live", str(rigmap_path), "--brick", spec]) == 2
    assert "token" in capsys.readouterr().err
    port = _free_port()                                            # nobody listens there
    assert main(["live", str(rigmap_path), "--token", "t", "--blender-port", str(port), "--brick", spec]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "no Blender live link" in err and "Start Live Link" in err
    bad = rigmap_path.with_name("bad.json")
    bad.write_text('{"format": "waldo-rigmap", "version": 3}')
    assert main(["live", str(bad), "--token", "t", "--brick", spec]) == 2
    assert "version 3" in capsys.readouterr().err


def test_live_refuses_a_wrong_token(rigmap_path, sim, capsys):
    from waldo.blender.livelink.server import LiveLinkServer
    script, spec = sim
    server = LiveLinkServer("right", lambda msg: None, port=0)
    port = server.start()[1]
    try:
        assert main(["live", str(rigmap_path), "--token", "wrong", "--blender-port", str(port),
                     "--brick", spec]) == 2
    finally:
        server.stop()
    err = capsys.readouterr().err
    assert "refused the live link" in err and "wrong token" in err


class _Client:
    def __init__(self):
        self.sent, self.errors = [], []

    def send_values(self, values, t=None):
        self.sent.append(("values", values))
        return len(self.sent)

    def command(self, name, /, wait=True, **args):
        self.sent.append((name, args))
        return len(self.sent)


def _doc(commands=None):
    mk = lambda name, el: {"name": name, "phrase": name.lower(), "bones": [name], "rotation_orders": {name: "x"},
                           "bindings": [{"element": el, "bone": name, "channel": "rot", "axis": "x", "slot": 0,
                                         "sign": 1, "scale": 1.0}],
                           "commands": dict(commands or {"touch1": "insert_keyframe"})}
    return {"format": "waldo-rigmap", "version": 1, "configurations": [mk("Arm", "large1"), mk("Leg", "gyro1")]}


def test_session_sends_bound_fresh_values_and_runs_touch_commands():
    c = _Client()
    s = LiveSession(_doc({"touch1": "next_configuration"}), c, ["large1", "gyro1", "touch1", "medium1"])
    s.on_sample(Sample(0.0, 0, {"large1": 5.0, "gyro1": None, "touch1": 0, "medium1": 3.0}))
    s.on_sample(Sample(0.1, 1, {"large1": 6.0, "gyro1": 1.0}, stale=True))
    s.on_sample(Sample(0.2, 2, {"large1": float("nan"), "gyro1": 2.0}))
    assert c.sent == [("values", {"large1": 5.0}), ("values", {"gyro1": 2.0})]     # unbound, None, NaN left out
    assert s.stats.stale == 1
    s.on_event(Event(0.3, 3, "touch1", "pressed"))
    s.on_event(Event(0.4, 4, "touch1", "released"))
    s.on_event(Event(0.5, 5, "touch1", "pressed"))
    assert c.sent[2:] == [("configuration", {"name": "Leg"}), ("configuration", {"name": "Arm"})]   # wraps
    assert s.stats.presses == 2 and s.stats.commands == 2


def test_session_toggles_recording_and_refuses_what_it_cannot_run():
    c = _Client()
    s = LiveSession(_doc({"touch1": "toggle_record"}), c, ["large1", "touch1"])
    s.on_event(Event(0.0, 0, "touch1", "pressed"))
    s.on_event(Event(0.1, 1, "touch1", "pressed"))
    assert c.sent == [("record", {"on": True}), ("record", {"on": False})]
    with pytest.raises(SessionError, match="does not know"):
        LiveSession(_doc({"touch1": "launch_rocket"}), c, ["large1"])
    with pytest.raises(SessionError, match="none of the elements"):
        plan_elements(_doc(), ["medium1"])
    assert plan_elements(_doc(), ["large1"]) == (["large1"], ["gyro1"])
    with pytest.raises(SessionError, match="no configuration 'Tail'"):
        LiveSession(_doc(), c, ["large1"], configuration="Tail")
    assert LiveSession(_doc(), c, ["large1"], configuration="leg").config["name"] == "Leg"   # by phrase
    assert math.isclose(LiveSession(_doc(), c, ["large1"]).register({"large1": 12, "x": 1})["large1"], 12.0)
