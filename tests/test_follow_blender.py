"""The prop follows Blender: the real Blender-side server and follower in bpy, ``waldo live`` and the simulated brick.

What each test checks comes from outside the code under test: the simulated motors' true positions, and the
keyed angles the test chose, turned into motor angles by the binding's own formula (value = offset + θ /
(sign·scale)) and compared with Blender's pose through scipy.
"""
import json
import time
from pathlib import Path

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

bpy = pytest.importorskip("bpy")

from livelink_driver import run_ticking  # noqa: E402

from waldo.blender import keyframes as kf  # noqa: E402
from waldo.blender.armature_io import build_armature  # noqa: E402
from waldo.blender.livelink import follow  # noqa: E402
from waldo.blender.livelink.apply import BlenderApplier  # noqa: E402
from waldo.blender.livelink.server import LiveLinkServer  # noqa: E402
from waldo.blender.posing import Poser  # noqa: E402
from waldo.blender.rigmap import rigmap_from_dict  # noqa: E402
from waldo.capture.ev3.sim import FaultPlan, SimBrick, SimServer, StaticScript  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
PORTS = {"A": "large", "B": "large", "C": "large", "D": "medium", "1": "gyro"}
START = {"A": 10, "B": 20, "C": -30, "D": 40, "1": 5}         # first readings = the registered rest pose
PORT_OF = {"large1": "A", "large2": "B", "large3": "C", "medium1": "D", "gyro1": "1"}


def _b(element, bone, axis, slot, sign=1, scale=1.0):
    return {"element": element, "bone": bone, "channel": "rot", "axis": axis, "slot": slot, "sign": sign,
            "scale": scale}


RIGMAP = {"format": "waldo-rigmap", "version": 1, "armature": "Lamp",
          "elements": [{"id": e, "type": e.rstrip("0123456789")} for e in PORT_OF],
          "configurations": [{"name": "All", "phrase": "all", "bones": ["Base", "LowerArm", "UpperArm", "Head"],
                              "rotation_orders": {"Base": "z", "LowerArm": "x", "UpperArm": "x", "Head": "yx"},
                              "bindings": [_b("medium1", "Base", "z", 0, 1, 0.5),     # geared: 2° of motor a degree
                                           _b("large1", "LowerArm", "x", 0, -1),
                                           _b("large2", "UpperArm", "x", 0),
                                           _b("gyro1", "Head", "y", 0),
                                           _b("large3", "Head", "x", 1)]}]}
KEYED = {"Base": {"z": 30.0}, "LowerArm": {"x": -40.0}, "UpperArm": {"x": 50.0}, "Head": {"x": 25.0, "y": 10.0}}
AXIS = {"x": 0, "y": 1, "z": 2}


def _motor_angle(element):
    """The angle the rig map gives the motor for the keyed pose: offset + θ / (sign·scale)."""
    b = next(b for b in RIGMAP["configurations"][0]["bindings"] if b["element"] == element)
    return START[PORT_OF[element]] + KEYED[b["bone"]][b["axis"]] / (b["sign"] * b["scale"])


@pytest.fixture
def scene(tmp_path):
    bpy.ops.wm.read_factory_settings(use_empty=True)
    obj = build_armature(json.loads((ROOT / "examples/lamp.json").read_text()), "Lamp")
    sc = bpy.context.scene
    for frame, scale in ((1, 0.0), (10, 1.0)):                  # rest at 1, the keyed pose at 10
        sc.frame_set(frame)
        for bone, axes in KEYED.items():
            pb = obj.pose.bones[bone]
            pb.rotation_mode = "XYZ"
            pb.rotation_euler = [np.radians(scale * axes.get(a, 0.0)) for a in "xyz"]
        kf.insert_keyframe(obj, what="rotation", bones=list(KEYED), scene=sc)
    sc.frame_set(1)
    path = tmp_path / "lamp.rigmap.json"
    path.write_text(json.dumps(RIGMAP))
    poser = Poser(obj, rigmap_from_dict(RIGMAP))
    server = LiveLinkServer("tok-follow-0123456789", BlenderApplier(obj, poser), port=0)
    port = server.start()[1]
    follower = follow.attach(server)
    script = StaticScript(dict(START))
    brick = SimBrick(PORTS, script, FaultPlan(latency_s=0.002))
    sim = SimServer(brick, port=0, beacon_port=None).start()
    argv = ["live", str(path), "--token", "tok-follow-0123456789", "--blender-port", str(port), "--brick",
            f"wifi:127.0.0.1:{sim.port}:{brick.serial}", "--register-now", "--rate", "60"]
    yield obj, server, follower, brick, script, argv
    follow.detach(server)
    server.stop()
    sim.stop()


def _true(brick, script, element):
    port = PORT_OF[element]
    return brick.ports[port].position(brick.clock(), script.frame(0, 0).get(port, 0))


def _once(at, fn):
    done = []

    def during(t):
        if not done and t > at:
            done.append(t)
            fn()
    return during


def test_frame_change_moves_every_motor_to_the_keyed_pose(scene, capsys):
    obj, server, follower, brick, script, argv = scene
    rc = run_ticking(server, argv + ["--duration", "2.2"], _once(0.6, lambda: bpy.context.scene.frame_set(10)))
    out = capsys.readouterr()
    assert rc == 0, out.err
    assert follower.sent["frame"] == 1 and list(server.refusals) == []
    for e in ("large1", "large2", "large3", "medium1"):
        assert abs(_true(brick, script, e) - _motor_angle(e)) <= 2.0, (e, _true(brick, script, e), _motor_angle(e))
        assert brick.ports[PORT_OF[e]].state == "free"            # released: the animator takes over
    # the readings, through the rig map in Blender, reproduce the keyed angles (Blender's own pose, by scipy)
    pbs = obj.pose.bones
    for bone in ("Base", "LowerArm", "UpperArm"):
        want = Rotation.from_euler("XYZ", [KEYED[bone].get(a, 0.0) for a in "xyz"], degrees=True)
        got = Rotation.from_matrix(np.array(pbs[bone].matrix_basis)[:3, :3])
        assert np.degrees((want.inv() * got).magnitude()) <= 2.0, bone
    assert abs(np.degrees(pbs["Head"].rotation_euler.x) - KEYED["Head"]["x"]) <= 2.0   # the motor's slot
    assert "set by hand" in out.err and "Head (gyro1)" in out.err
    assert follower.by_hand() == [("Head", "gyro1")]


def test_limit_rotation_brakes_at_the_limit_and_releases_when_turned_back(scene, capsys):
    obj, server, follower, brick, script, argv = scene
    con = obj.pose.bones["UpperArm"].constraints.new("LIMIT_ROTATION")
    con.owner_space, con.use_limit_x, con.min_x, con.max_x = "LOCAL", True, np.radians(-20), np.radians(30)
    brick.ports["B"].give_deg = 1.25          # a braked motor yields a little to the hand: more than 1 count + rounding
    held = {}

    def during(t):                                                # the hand: +70° over 1 s, then back to 0
        hand = 70 * min(t - 0.5, 1.0) if t < 2.0 else max(0.0, 70 - 70 * (t - 2.0))
        script.set("B", START["B"] + max(0.0, hand))
        if 1.4 < t < 1.9:
            held[round(t, 2)] = (_true(brick, script, "large2"), brick.ports["B"].state)
    rc = run_ticking(server, argv + ["--duration", "3.3"], during)
    out = capsys.readouterr()
    assert rc == 0, out.err
    limit = START["B"] + 30.0                                     # θ = v − offset reaches 30°
    assert held and all(s == "hold" and abs(p - limit) <= 2.0 for p, s in held.values()), (held, out)
    assert brick.ports["B"].state == "free"                        # turned back: released
    assert _true(brick, script, "large2") < limit - 20            # and it followed the hand down
    assert follower.sent["limits"] >= 1


def test_a_stall_is_reported_and_a_dropped_link_stops_the_moves(scene, capsys):
    obj, server, follower, brick, script, argv = scene
    follower.speed_deg_s = 40.0                                   # slow: no motor arrives before the drop
    brick.ports["D"].stops = (-1000, START["D"] + 5)               # the base is blocked 5° on
    dropped = []

    def during(t):
        if t > 0.6 and not follower.sent["frame"]:
            bpy.context.scene.frame_set(10)
        elif t > 1.1 and not dropped:
            dropped.append(brick.clock())
            server.stop()                                          # Blender goes away mid-move
    rc = run_ticking(server, argv + ["--duration", "3"], during)
    out = capsys.readouterr()
    assert rc == 2 and "live link to Blender was lost" in out.err
    assert "medium1 stalled" in out.err
    d = brick.ports["D"]
    assert min(t for t in d.stop_times if t >= d.stalled_at) - d.stalled_at <= 0.5   # 200 ms: bench/follow.py
    for e in ("large1", "large2", "large3"):
        m = brick.ports[PORT_OF[e]]
        assert m.state == "free" and min(t for t in m.stop_times if t >= dropped[0]) - dropped[0] <= 0.5, e
        assert abs(_true(brick, script, e) - START[PORT_OF[e]]) < abs(_motor_angle(e) - START[PORT_OF[e]]) - 5, e


def test_no_motion_moves_nothing(scene, capsys):
    obj, server, follower, brick, script, argv = scene
    rc = run_ticking(server, argv + ["--no-motion", "--duration", "1.4"],
                     _once(0.6, lambda: bpy.context.scene.frame_set(10)))
    out = capsys.readouterr()
    assert rc == 0 and "motion off" in out.out
    assert follower.sent["frame"] == 1                             # Blender sent the pose; nothing moved
    for e in ("large1", "large2", "large3", "medium1"):
        m = brick.ports[PORT_OF[e]]
        assert not m.stop_times and m.state == "free" and _true(brick, script, e) == START[PORT_OF[e]], e
