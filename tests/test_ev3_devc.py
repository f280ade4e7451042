"""The independent client ev3-dc (PyPI) against the simulated brick over Wi-Fi.

ev3-dc binds UDP :3015 for discovery, so these tests run serially (xdist group).
"""
import random
import socket
import struct
import time

import pytest

ev3 = pytest.importorskip("ev3_dc")

from waldo.capture.ev3.sim import FaultPlan, SimBrick, SimServer, StaticScript  # noqa: E402

pytestmark = pytest.mark.xdist_group("ev3-udp")

PORTS = {"A": "large", "B": "medium", "D": "large", "1": "gyro", "2": "ultrasonic", "3": "infrared", "4": "touch"}


def _free_four_digit_port():
    # ev3-dc's beacon regex accepts exactly four port digits
    for p in random.Random().sample(range(5000, 9999), 200):
        s = socket.socket()
        try:
            s.bind(("127.0.0.1", p))
            return p
        except OSError:
            continue
        finally:
            s.close()
    pytest.skip("no free four-digit TCP port")


@pytest.fixture(scope="module")
def rig():
    script = StaticScript({"A": 0, "B": 0, "D": 0, "1": {"angle": 0, "rate": 0}, "2": 0.5, "3": 0.35, "4": 0})
    brick = SimBrick(PORTS, script, FaultPlan(), serial="0016535f1234", name="WALDO")
    server = SimServer(brick, port=_free_four_digit_port(), beacon_port=3015, beacon_interval_s=0.05).start()
    dev = ev3.EV3(protocol=ev3.WIFI)
    yield dev, brick, script, server
    del dev
    server.stop()


def test_connection_and_inventory(rig):
    dev, brick, script, server = rig
    assert dev.host == "00:16:53:5F:12:34"
    assert server.connections == 1
    # ev3-dc sends its UDP hello before it connects over TCP; the datagram is then in the
    # simulator's socket, but the thread that counts it may not have run yet on a loaded machine
    deadline = time.monotonic() + 2.0
    while server.udp_hellos < 1 and time.monotonic() < deadline:
        time.sleep(0.01)
    assert server.udp_hellos >= 1
    s = dev.sensors
    # EV3 type numbers from ev3-dc's own constants
    assert (s.Port_A, s.Port_B, s.Port_C, s.Port_D) == (ev3.EV3_LARGE_MOTOR, ev3.EV3_MEDIUM_MOTOR, None, ev3.EV3_LARGE_MOTOR)
    assert (s.Port_1, s.Port_2, s.Port_3, s.Port_4) == (ev3.EV3_GYRO, ev3.EV3_ULTRASONIC, ev3.EV3_IR, ev3.EV3_TOUCH)
    assert dev.name == "WALDO"
    assert dev.battery.percentage == brick.info["lbatt"]


def test_sensor_values_agree_with_script(rig):
    dev, brick, script, server = rig
    us = ev3.Ultrasonic(ev3.PORT_2, ev3_obj=dev)
    ir = ev3.Infrared(ev3.PORT_3, ev3_obj=dev)
    touch = ev3.Touch(ev3.PORT_4, ev3_obj=dev)
    gyro = ev3.Gyro(ev3.PORT_1, ev3_obj=dev)          # zeroes its angle at construction
    for dist, ir_m, pressed, angle, rate in ((0.5, 0.35, 0, 10, 5), (1.27, 0.07, 1, -33, -20)):
        script.set("2", dist)
        script.set("3", ir_m)
        script.set("4", pressed)
        script.set("1", {"angle": angle, "rate": rate})
        assert us.distance == pytest.approx(dist)                 # ev3-dc: raw cm / 100
        assert ir.distance * 100 == round(ir_m / 0.007)           # ev3-dc: raw percent / 100
        assert touch.touched is bool(pressed)
        assert gyro.state.angle == angle and gyro.state.rate == rate


def test_tacho_counts_agree_with_script(rig):
    dev, brick, script, server = rig
    motor = ev3.Motor(ev3.PORT_D, ev3_obj=dev)    # sends Reset + Clr_Count with no reply
    assert motor.position == 0                    # a synchronous call: the clear has happened
    for deg in (17, -250, 3600):
        script.set("D", deg)
        assert motor.position == deg
        raw = dev.send_direct_cmd(b"\xB3\x00\x03\x60", global_mem=4)   # opOutput_Get_Count port D
        assert struct.unpack("<i", raw)[0] == deg
    script.set("D", 0)


def test_motor_move_to_runs_the_on_brick_program(rig):
    """ev3-dc's move_to is a small VM program (opMove32_F, opSubF, opMath ABS, opJr_Gteq32, ...)."""
    dev, brick, script, server = rig
    script.set("A", 40)
    motor = ev3.Motor(ev3.PORT_A, ev3_obj=dev, speed=100)
    assert motor.position == 0
    motor.start_move_to(-300, brake=True)
    deadline = time.monotonic() + 5
    while motor.busy and time.monotonic() < deadline:
        time.sleep(0.02)
    assert motor.position == -300
    script.set("A", 140)               # braked: turning it "by hand" does not move it
    assert motor.position == -300
    motor.stop(brake=False)            # sent without reply: one synchronous call before the next change
    assert motor.position == -300
    script.set("A", 150)               # released: it follows the hand again, from where it was
    assert motor.position == -290
