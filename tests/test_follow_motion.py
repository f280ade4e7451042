"""capture.ev3.motion on the simulated brick: moves at a bounded speed, stalls stop, limits brake and release.

What is checked comes from the simulated motors themselves (their true position, the speed each move was given,
the instant a move ran into an obstacle and the instant the stop arrived), not from the controller's own view.
"""
import time

import pytest

from waldo.capture.ev3 import wifi
from waldo.capture.ev3.client import Client
from waldo.capture.ev3.motion import Motion
from waldo.capture.ev3.sim import FaultPlan, SimBrick, SimServer, StaticScript
from waldo.capture.ev3.sim.devices import MAX_SPEED_DEG_S
from waldo.capture.ev3.stream import Poller, Sample

PORTS = {"A": "large", "B": "large", "C": "large", "D": "medium"}
MOTORS = {"large1": ("A", "large"), "large2": ("B", "large"), "large3": ("C", "large"), "medium1": ("D", "medium")}


@pytest.fixture
def rig():
    script = StaticScript({p: 0 for p in PORTS})
    brick = SimBrick(PORTS, script, FaultPlan(latency_s=0.002))
    server = SimServer(brick, port=0, beacon_port=None).start()
    poller = Poller(lambda: Client(wifi.connect("127.0.0.1", server.port, brick.serial), reply_timeout_s=0.2),
                    rate_hz=60)
    poller.open()
    motion = Motion(lambda: poller.client, MOTORS)
    yield script, brick, poller, motion, server
    poller.close()
    server.stop()


def _true(brick, port, script):
    return brick.ports[port].position(brick.clock(), script.frame(0, 0).get(port, 0))


def _run(poller, motion, seconds, during=None):
    """The live loop: every fresh sample goes to the motion controller; returns the last values."""
    end = time.monotonic() + seconds
    last = {}
    for rec in poller.records():
        if isinstance(rec, Sample) and not rec.stale:
            last = rec.values
            motion.update(rec.values)
            if during is not None and during(rec.values):
                break
        elif isinstance(rec, Sample) and poller.client is None:
            motion.link_lost()
        if time.monotonic() > end:
            break
    return last


def test_four_motors_reach_their_targets_no_faster_than_asked(rig):
    script, brick, poller, motion, _ = rig
    now = _run(poller, motion, 0.05)
    targets = {"large1": 90, "large2": -90, "large3": 45, "medium1": 90}
    speed = 300.0
    assert sorted(motion.go(targets, now, speed)) == sorted(targets)
    for e, (port, kind) in MOTORS.items():
        m = brick.ports[port]
        assert m.state == "step" and abs(m._v) <= speed            # the speed each motor was given
        assert abs(m._v) >= speed - MAX_SPEED_DEG_S[m.type_id] / 100   # rounded down by at most 1 %
    t0 = time.monotonic()
    _run(poller, motion, 2.0, lambda v: not motion.moves)
    took = time.monotonic() - t0
    assert not motion.moves and not motion.stalls
    for e, (port, _) in MOTORS.items():
        assert abs(_true(brick, port, script) - targets[e]) <= 1.0, e
        assert brick.ports[port].state == "free"                # released: the animator takes over
    assert took >= 90 / speed - 0.05                             # 90° at 300°/s cannot take less than 0.3 s
    script.set("A", 10)                                          # the hand turns the released motor
    assert _true(brick, "A", script) == pytest.approx(100, abs=1)


def test_hold_keeps_the_pose_and_travel_is_bounded(rig):
    script, brick, poller, motion, _ = rig
    now = _run(poller, motion, 0.05)
    motion.max_travel_deg = 120
    assert motion.go({"large1": 60, "large2": 500}, now, 400, hold=True) == ["large1"]
    assert any("large2" in r and "travel limit" in r for r in motion.reports)
    _run(poller, motion, 2.0, lambda v: not motion.moves)
    assert brick.ports["A"].state == "hold" and brick.ports["B"].state == "free"
    script.set("A", -40)                                          # pushed by hand: the brake holds
    assert abs(_true(brick, "A", script) - 60) <= 1.0
    assert _true(brick, "B", script) == pytest.approx(0)


def test_a_stall_stops_the_motor_and_is_reported(rig):
    script, brick, poller, motion, _ = rig
    brick.ports["B"].stops = (-1000, 30)                          # something blocks the prop at 30°
    now = _run(poller, motion, 0.05)
    motion.go({"large1": 90, "large2": 90}, now, 300)
    _run(poller, motion, 2.0, lambda v: not motion.moves)
    m = brick.ports["B"]
    stop = min(t for t in m.stop_times if t >= m.stalled_at)
    assert stop - m.stalled_at <= 0.5, stop - m.stalled_at      # the stall stopped it (200 ms: bench/follow.py)
    assert m.state == "free" and abs(_true(brick, "B", script) - 30) <= 1
    assert [s[0] for s in motion.stalls] == ["large2"] and any("large2 stalled" in r for r in motion.reports)
    assert abs(_true(brick, "A", script) - 90) <= 1.0            # the other motor went on


def test_a_joint_limit_brakes_and_turning_back_releases(rig):
    script, brick, poller, motion, _ = rig
    brick.ports["A"].give_deg = 1.25                              # a braked motor yields a little to the hand
    motion.set_limits({"large1": (-30.0, 45.0)})
    hand = {"v": 0.0}

    def turn(to, step):
        def during(values):
            if abs(hand["v"] - to) > 1e-9:
                hand["v"] += max(-step, min(step, to - hand["v"]))
                script.set("A", hand["v"])
            return False
        return during
    _run(poller, motion, 1.6, turn(80.0, 4.0))                    # the hand turns on to 80°, ~240°/s
    assert brick.ports["A"].state == "hold" and motion.braked == {"large1": 45.0}
    assert abs(_true(brick, "A", script) - 45.0) <= 2.0           # held at the limit, pushed forward
    _run(poller, motion, 1.6, turn(20.0, 2.0))                    # and back
    assert brick.ports["A"].state == "free" and not motion.braked
    assert _true(brick, "A", script) < 30.0                       # follows the hand back down


def test_stop_all_releases_a_move(rig):
    script, brick, poller, motion, _ = rig
    now = _run(poller, motion, 0.05)
    motion.go({"large1": 300, "medium1": -300}, now, 200)
    _run(poller, motion, 0.2)
    assert motion.stop_all("test")
    at = {p: _true(brick, p, script) for p in ("A", "D")}
    time.sleep(0.1)
    for p in ("A", "D"):
        assert brick.ports[p].state == "free" and _true(brick, p, script) == pytest.approx(at[p], abs=0.5)
        assert 10 < abs(at[p]) < 200                              # stopped on the way


def test_a_lost_brick_link_stops_each_motor_within_one_step(rig):
    script, brick, poller, motion, server = rig
    poller.backoff_s = (0.05, 0.1)
    now = _run(poller, motion, 0.05)
    speed = 100.0
    motion.go({"large1": 300, "medium1": -300}, now, speed)
    _run(poller, motion, 0.5)
    server.stop()                                                 # the brick's link drops; the brick runs on
    at = {p: _true(brick, p, script) for p in ("A", "D")}
    time.sleep(motion.chunk_s + 0.15)
    for p in ("A", "D"):
        assert abs(_true(brick, p, script) - at[p]) <= speed * motion.chunk_s + 1, p
        assert brick.ports[p].state == "hold", p                  # its step ended: it stopped by itself
    server.start()                                                # back: the moves are not resumed
    _run(poller, motion, 0.6)
    assert not motion.moves and any("brick link" in r for r in motion.reports)
    for p in ("A", "D"):
        assert brick.ports[p].state == "free" and abs(_true(brick, p, script)) < 150, p


def test_waldo_live_turns_motion_off_when_asked_or_too_slow_to_stop_a_stall(rig, capsys):
    from types import SimpleNamespace

    from waldo.assist.follow import start_follow
    script, brick, poller, motion, _ = rig
    session = SimpleNamespace(offsets={}, latest={})
    client = SimpleNamespace(pushes=[])
    args = SimpleNamespace(no_motion=False, rate=60.0, max_speed=200.0, max_travel=90.0, register_now=False)
    f = start_follow(args, poller, session, client)
    assert f.motion.motors == MOTORS and f.motion.max_speed_deg_s == 200.0 and f.motion.max_travel_deg == 90.0
    assert start_follow(SimpleNamespace(**dict(vars(args), rate=20.0)), poller, session, client) is None
    assert "motion off" in capsys.readouterr().err
    assert start_follow(SimpleNamespace(**dict(vars(args), no_motion=True)), poller, session, client) is None
    assert "motion off (--no-motion)" in capsys.readouterr().out
