"""Our direct-command client and poller against the simulated brick, over Wi-Fi (TCP) and fake USB."""
import socket
import time

import numpy as np
import pytest

from waldo.capture.ev3 import bluetooth, usb as ev3usb, wifi
from waldo.capture.ev3.client import Client
from waldo.capture.ev3.connect import open_brick
from waldo.capture.ev3.sim import FaultPlan, FrameScript, SimBrick, SimServer, StaticScript
from waldo.capture.ev3.sim.fakeusb import FakeUsbBus
from waldo.capture.ev3.stream import Event, Poller, Sample
from waldo.capture.ev3.transport import NoBrick

PORTS = {"A": "large", "B": "large", "C": "medium", "D": "large",
         "1": "gyro", "2": "ultrasonic", "3": "infrared", "4": "touch"}


def frames(n):
    """Frame k: every value a different, exactly checkable function of k."""
    out = []
    for k in range(n):
        out.append({"A": k, "B": -3 * k, "C": 1000 + k, "D": (-1) ** k * k * 7,
                     "1": {"angle": k - 50, "rate": 2 * k}, "2": 0.01 * (k % 250 + 1),
                     "3": 0.007 * (k % 100), "4": 1 if k % 10 >= 5 else 0})
    return out


def expected(frame):
    """Element values our client must report for one frame, computed from the script
    with the units of docs/ev3.md (float32 on the wire, cm -> m, percent x 0.007 m)."""
    f32 = lambda v: float(np.float32(v))
    return {"large1": frame["A"], "large2": frame["B"], "medium1": frame["C"], "large3": frame["D"],
            "gyro1": f32(frame["1"]["angle"]), "ultrasonic1": f32(round(frame["2"] * 100, 1)) * 0.01,
            "infrared1": f32(round(frame["3"] / 0.007)) * 0.007, "touch1": frame["4"]}


class WifiLink:
    def __init__(self, brick):
        self.brick = brick
        self.server = SimServer(brick, port=0, beacon_port=None).start()

    def connect(self):
        return Client(wifi.connect("127.0.0.1", self.server.port, self.brick.serial), reply_timeout_s=0.15)

    def kill(self):
        self.server.stop()

    def restart(self):
        self.server.start()

    def close(self):
        self.server.stop()


class UsbLink:
    def __init__(self, brick):
        self.brick = brick
        self.bus = FakeUsbBus()
        self.bus.plug(brick)

    def connect(self):
        return Client(ev3usb.connect(finder=self.bus.find), reply_timeout_s=0.15)

    def kill(self):
        self.bus.unplug()

    def restart(self):
        self.bus.plug(self.brick)

    def close(self):
        pass


@pytest.fixture(params=["wifi", "usb"])
def make_link(request):
    links = []

    def make(brick):
        link = (WifiLink if request.param == "wifi" else UsbLink)(brick)
        links.append(link)
        return link
    yield make
    for link in links:
        link.close()


def test_inventory_matches_configured_devices(make_link):
    ports = {"A": "large", "C": "medium", "2": "ultrasonic", "4": "touch"}
    link = make_link(SimBrick(ports))
    c = link.connect()
    inv = {i.port: (i.type_id, i.connected) for i in c.inventory()}
    # EV3 type numbers: 7 large, 8 medium, 30 ultrasonic, 16 touch, 126 nothing (platform-notes section 7)
    assert inv == {"A": (7, True), "B": (126, False), "C": (8, True), "D": (126, False),
                   "1": (126, False), "2": (30, True), "3": (126, False), "4": (16, True)}


def test_values_and_ordering_exact(make_link):
    script = FrameScript(frames(60))
    link = make_link(SimBrick(PORTS, script))
    c = link.connect()
    plan = c.plan(c.inventory())
    from waldo.capture.ev3.stream import elements_for
    ids = {e.port: e.id for e in elements_for(c.inventory())}
    for k in range(60):
        got = {ids[p]: v for p, v in c.read(plan).items()}
        assert got == pytest.approx(expected(script.expected(k)), abs=1e-12)


def test_malformed_replies_counted_and_skipped(make_link):
    faults = {3: "wrong_length", 5: "wrong_counter", 7: "error_status", 9: "truncate", 11: "garbage",
              13: "drop", 15: "garbage"}
    script = FrameScript(frames(30))
    brick = SimBrick(PORTS, script, FaultPlan(at=faults, seed=7))
    link = make_link(brick)
    poller = Poller(link.connect, rate_hz=None)
    recs = list(_take(poller, 30))
    samples = [r for r in recs if isinstance(r, Sample)]
    assert [s.seq for s in samples] == list(range(30))
    good = [s for s in samples if not s.stale]
    assert len(good) == 30 - len(faults)
    # the good samples carry exactly the frames the brick served intact, in order
    served = [r["index"] for r in brick.log if r["index"] is not None and r["fault"] is None]
    assert [s.values for s in good] == [pytest.approx(expected(script.expected(i)), abs=1e-12) for i in served]
    assert served == [i for i in range(30) if i not in faults]
    rejected, timeouts = poller.totals()
    # wrong_counter and drop also end in a timeout; garbage may look truncated on a stream
    assert rejected["wrong_length"] == 1 and rejected["wrong_counter"] == 1 and rejected["error_status"] == 1
    assert rejected.get("truncated", 0) + rejected.get("garbage", 0) == 3
    assert timeouts >= 2
    assert poller.stats.reconnects == 0


def _take(poller, n):
    for rec in poller.records():
        yield rec
        if isinstance(rec, Sample) and rec.seq >= n - 1:
            poller.stop()


def test_brick_killed_and_restarted_gives_gap_and_reconnect(make_link):
    script = StaticScript({"A": 5, "2": 0.3})
    brick = SimBrick(PORTS, script)
    link = make_link(brick)
    poller = Poller(link.connect, rate_hz=200, backoff_s=(0.02, 0.1))
    samples, phase, t_kill = [], 0, None
    for rec in poller.records(duration_s=10):
        if not isinstance(rec, Sample):
            continue
        samples.append(rec)
        good = [s for s in samples if not s.stale]
        if phase == 0 and len(good) >= 20:
            link.kill()
            phase, t_kill = 1, time.monotonic()
        elif phase == 1 and time.monotonic() - t_kill > 0.3:
            script.set("A", 77)                   # the prop moved while the brick was off
            link.restart()
            phase = 2
        elif phase == 2 and rec.values["large1"] == 77 and not rec.stale:
            n_after = sum(1 for s in samples if not s.stale and s.values["large1"] == 77)
            if n_after >= 10:
                break
    assert phase == 2
    assert [s.seq for s in samples] == list(range(len(samples)))
    flags = [s.stale for s in samples]
    first_stale = flags.index(True)
    last_stale = len(flags) - 1 - flags[::-1].index(True)
    assert all(not f for f in flags[:first_stale]) and all(not f for f in flags[last_stale + 1:])
    assert all(flags[first_stale:last_stale + 1])             # one contiguous, marked gap
    assert all(s.values["large1"] == 5 for s in samples[:last_stale + 1])   # last known values
    assert poller.stats.reconnects == 1 and len(poller.stats.gaps) == 1
    g0, g1 = poller.stats.gaps[0]
    assert g1 - g0 >= 0.3
    poller.close()


def test_touch_presses_become_events(make_link):
    seq = [0, 0, 1, 1, 1, 0, 0, 1, 0]
    script = FrameScript([{"4": v} for v in seq])
    link = make_link(SimBrick({"4": "touch"}, script))
    poller = Poller(link.connect, rate_hz=None)
    events = [r for r in _take(poller, len(seq)) if isinstance(r, Event)]
    assert [(e.seq, e.element, e.state) for e in events] == [
        (2, "touch1", "pressed"), (5, "touch1", "released"), (7, "touch1", "pressed"), (8, "touch1", "released")]


def test_motor_move_hold_and_release(make_link):
    script = StaticScript({"A": 0})
    brick = SimBrick({"A": "large", "B": "medium"}, script)
    link = make_link(brick)
    c = link.connect()
    script.set("A", 25)
    c.move_to("A", 180, speed_pct=80, brake=True)
    deadline = time.monotonic() + 5
    while c.busy(["A"]) and time.monotonic() < deadline:
        time.sleep(0.01)
    assert c.tacho("A") == 180
    script.set("A", -60)                 # someone pushes the prop: the brake holds it
    assert c.tacho("A") == 180
    c.release(["A"])
    script.set("A", -50)                 # free again: follows the hand, +10 degrees
    assert c.tacho("A") == 190
    script.set("B", 0)
    c.hold(["B"])
    script.set("B", 45)
    assert c.tacho("B") == 0


def test_wifi_discovery_hears_the_beacon():
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        beacon_port = s.getsockname()[1]
    brick = SimBrick(name="PROP7", serial="00165301abcd")
    with SimServer(brick, port=0, beacon_port=beacon_port, beacon_interval_s=0.05) as server:
        found = wifi.discover(2.0, beacon_port, "127.0.0.1", first=True)
        assert [(b.serial, b.port, b.name, b.address) for b in found] == [
            ("00165301abcd", server.port, "PROP7", "127.0.0.1")]
        c = open_brick("wifi", 2.0, beacon_port, "127.0.0.1")
        assert len(c.inventory()) == 8
        c.close()


def test_unlock_with_wrong_serial_is_refused():
    with SimServer(SimBrick(), port=0, beacon_port=None) as server:
        with pytest.raises(NoBrick):
            wifi.connect("127.0.0.1", server.port, "001653000000")


def test_usb_errors_are_one_clear_sentence():
    bus = FakeUsbBus()
    with pytest.raises(NoBrick, match="no EV3 brick on USB"):
        ev3usb.connect(finder=bus.find)
    bus.plug(SimBrick())
    bus.deny = True
    with pytest.raises(ev3usb.UsbPermission) as e:
        ev3usb.connect(finder=bus.find)
    assert 'ATTRS{idVendor}=="0694"' in str(e.value) and "\n" not in str(e.value)


def test_bluetooth_without_af_bluetooth_says_so():
    if bluetooth.available():
        pytest.skip("this Python has socket.AF_BLUETOOTH")
    assert not hasattr(socket, "AF_BLUETOOTH")
    with pytest.raises(bluetooth.NoBluetooth, match="AF_BLUETOOTH.*USB or Wi-Fi"):
        bluetooth.connect("00:16:53:01:02:03")
