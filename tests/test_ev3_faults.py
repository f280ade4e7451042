"""The EV3 client against a hostile brick (issue 10): foreign replies that never end, replugged ports."""
import os
import signal
import socket
import struct
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest

from waldo.assist.cli import main
from waldo.capture.ev3 import wifi, wire
from waldo.capture.ev3.client import Client
from waldo.capture.ev3.sim import SimBrick, SimServer, StaticScript
from waldo.capture.ev3.sim.server import UNLOCK_REPLY, parse_unlock
from waldo.capture.ev3.stream import Event, Poller, Sample
from waldo.capture.ev3.transport import BrickLost, StreamTransport
from waldo.capture.take import read_take

ROOT = Path(__file__).resolve().parents[1]


class ForeignReplyBrick:
    """A Wi-Fi brick (real unlock, real replies from a SimBrick) that, once the first reading command
    arrives, never answers one again but sends a reply with a wrong counter every ``every_s``."""

    def __init__(self, ports=None, every_s=0.05):
        self.brick = SimBrick(ports or {"A": "large", "4": "touch"}, StaticScript({"A": 10, "4": 0}))
        self.every_s = every_s
        self.listener = socket.socket()
        self.listener.bind(("127.0.0.1", 0))
        self.listener.listen(4)
        self.port = self.listener.getsockname()[1]
        self.spec = f"wifi:127.0.0.1:{self.port}:{self.brick.serial}"
        self.stop = threading.Event()
        self.sent = 0
        self.threads = [threading.Thread(target=self._serve, daemon=True)]
        self.threads[0].start()

    def _serve(self):
        while not self.stop.is_set():
            try:
                conn, _ = self.listener.accept()
            except OSError:
                return
            threading.Thread(target=self._conn, args=(conn,), daemon=True).start()

    def _conn(self, conn):
        flooding = threading.Event()
        try:
            if parse_unlock(conn.recv(1024).decode("ascii", "replace")) != self.brick.serial:
                return
            conn.sendall(UNLOCK_REPLY)
            threading.Thread(target=self._flood, args=(conn, flooding), daemon=True).start()
            while not self.stop.is_set():
                head = conn.recv(2, socket.MSG_WAITALL)
                if len(head) < 2:
                    return
                data = head + conn.recv(struct.unpack("<H", head)[0], socket.MSG_WAITALL)
                reply, rec = self.brick.handle(data)
                if rec["index"] is None and not flooding.is_set():
                    if reply:
                        conn.sendall(reply)
                else:
                    flooding.set()
        except OSError:
            pass
        finally:
            self.stop.wait(5)
            conn.close()

    def _flood(self, conn, flooding, for_s=4.0):
        flooding.wait()
        counter, end = 1, time.monotonic() + for_s      # long enough to hold a poll a long while
        while not self.stop.is_set() and time.monotonic() < end:
            try:
                conn.sendall(wire.build_reply(counter, b"\x00" * 8))
            except OSError:
                return
            self.sent += 1
            counter = counter % 30000 + 1            # never the counters the client uses (from 42 up)
            time.sleep(self.every_s)

    def close(self):
        self.stop.set()
        self.listener.close()


@pytest.fixture()
def hostile():
    b = ForeignReplyBrick()
    yield b
    b.close()


def test_reply_deadline_is_per_call_not_per_frame():
    """A foreign reply every 50 ms held one call for as long as they came (10 s seen)."""
    a, b = socket.socketpair()
    stop = threading.Event()

    def flood():
        end = time.monotonic() + 3
        while not stop.is_set() and time.monotonic() < end:
            b.sendall(wire.build_reply(7, b"\x00" * 4))
            time.sleep(0.05)
    th = threading.Thread(target=flood, daemon=True)
    th.start()
    try:
        client = Client(StreamTransport(a, "pair"), reply_timeout_s=0.25)
        t0 = time.perf_counter()
        with pytest.raises(TimeoutError):
            client.call(b"\x01", 4)
        took = time.perf_counter() - t0
        assert 0.24 <= took < 0.6 and client.rejected["wrong_counter"] >= 3 and client.timeouts == 1
    finally:
        stop.set()
        th.join(2)
        a.close()
        b.close()


def test_poller_gives_up_on_time_under_foreign_replies(hostile):
    t = wifi.connect("127.0.0.1", hostile.port, hostile.brick.serial)
    poller = Poller(lambda: Client(t, reply_timeout_s=0.1), rate_hz=100, give_up_after_s=0.6)
    poller.open()
    t0 = time.perf_counter()
    with pytest.raises(BrickLost, match="stopped answering"):
        for _ in poller.records(duration_s=15):
            pass
    took = time.perf_counter() - t0
    assert 0.55 <= took < 0.9 and hostile.sent >= 5
    poller.close()


def test_give_up_fires_at_its_time_through_reconnects(capsys, tmp_path):
    """--give-up 2 fired at 3.2 s: the reconnect backoff overshot it.  Now it fires at 2 s (+ one poll)."""
    brick = SimBrick({"A": "large"}, StaticScript({"A": 3}))
    server = SimServer(brick, port=0, beacon_port=None).start()
    spec = f"wifi:127.0.0.1:{server.port}:{brick.serial}"
    stopped, out = [], tmp_path / "t.jsonl"

    def stop_once_recording():
        end = time.monotonic() + 30
        while time.monotonic() < end and (not out.exists() or out.read_text().count("\n") < 10):
            time.sleep(0.01)
        server.stop()
        stopped.append(time.perf_counter())
    threading.Thread(target=stop_once_recording, daemon=True).start()
    rc = main(["ev3", "record", "--brick", spec, "-o", str(out), "--give-up", "2", "--duration", "20"])
    took = time.perf_counter() - stopped[0]
    assert rc == 2 and "stopped answering" in capsys.readouterr().err
    assert 1.9 <= took < 2.4          # the last good reply came right before the stop


def test_sigterm_ends_a_recording_at_once_under_foreign_replies(hostile, tmp_path):
    out = tmp_path / "take.jsonl"
    env = dict(os.environ, PYTHONPATH=str(ROOT))
    p = subprocess.Popen([sys.executable, "-m", "waldo.assist.cli", "ev3", "record", "--brick", hostile.spec, "-o", str(out),
                          "--give-up", "60", "--duration", "60"], env=env, cwd=ROOT,
                         stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        end = time.monotonic() + 20
        while hostile.sent < 10 and time.monotonic() < end:         # the foreign replies are flowing
            time.sleep(0.05)
        assert hostile.sent >= 10
        t0 = time.monotonic()
        p.send_signal(signal.SIGTERM)
        p.wait(5)
        took = time.monotonic() - t0
    finally:
        if p.poll() is None:
            p.kill()
            p.wait()
    assert p.returncode == 0 and took < 0.8, p.stderr.read()
    take = read_take(out)
    assert not take.partial and take.malformed == 0 and take.samples and take.samples[-1].get("stale")


# ------------------------------------------------------------ a replugged port (item 7)

class Replug:
    """A brick whose port 4 holds ``first`` until :meth:`swap`, then ``second`` (a reconnect between)."""

    def __init__(self, first, second, values):
        self.bricks = [SimBrick({"A": "large", "4": first}, StaticScript(values)),
                       SimBrick({"A": "large", "4": second}, StaticScript(values))]
        self.k = 0
        self.server = SimServer(self.bricks[0], port=0, beacon_port=None).start()

    def connect(self):
        return Client(wifi.connect("127.0.0.1", self.server.port, self.bricks[self.k].serial), reply_timeout_s=0.15)

    def swap(self, k=1):
        """Unplug the brick, change port 4, plug it back (same TCP port)."""
        self.server.stop()
        self.k = k
        self.server.brick = self.bricks[k]
        self.server.start()

    def close(self):
        self.server.stop()


@pytest.mark.parametrize("reconnect", [True, False])
def test_a_replugged_port_with_another_device_is_not_recorded_as_the_old_one(reconnect):
    """An ultrasonic plugged into port 4 where an infrared was (after a reconnect, or while connected)
    was recorded as infrared1 = 0.26 m; now its readings are None and a device event says why."""
    link = Replug("infrared", "ultrasonic", {"A": 5, "4": 0.26})
    poller = Poller(link.connect, rate_hz=200, backoff_s=(0.02, 0.1))
    recs, swapped, n_after = [], False, 0
    try:
        for rec in poller.records(duration_s=10):
            recs.append(rec)
            good = [r for r in recs if isinstance(r, Sample) and not r.stale]
            if not swapped and len(good) >= 10:
                if reconnect:
                    link.swap()
                else:                       # swapped under a live connection: the same brick, port 4 changed
                    link.server.brick.ports["4"] = link.bricks[1].ports["4"]
                swapped, mark = True, len(recs)
            elif swapped and isinstance(rec, Sample) and not rec.stale:
                n_after += 1
                if n_after >= 10:
                    break
    finally:
        poller.close()
        link.close()
    before = [r for r in recs[:mark] if isinstance(r, Sample) and not r.stale]
    after = [r for r in recs[mark:] if isinstance(r, Sample) and not r.stale]
    assert all(r.values["infrared1"] == pytest.approx(0.259, abs=0.004) for r in before)
    assert after and all(r.values["infrared1"] is None for r in after)        # never the ultrasonic's 0.26 m
    assert all(r.values["large1"] == 5 for r in after)                        # the other ports still stream
    changes = [r for r in recs if isinstance(r, Event) and r.kind == "device"]
    assert [(e.element, e.state) for e in changes] == [("infrared1", "changed")]
    assert "ultrasonic" in changes[0].device and "port 4" in changes[0].device


def test_the_device_coming_back_restores_its_readings():
    link = Replug("infrared", "ultrasonic", {"A": 5, "4": 0.26})
    poller = Poller(link.connect, rate_hz=200, backoff_s=(0.02, 0.1))
    phase, recs = 0, []
    try:
        for rec in poller.records(duration_s=10):
            recs.append(rec)
            if not isinstance(rec, Sample) or rec.stale:
                continue
            if phase == 0:
                link.swap(1)
                phase = 1
            elif phase == 1 and rec.values["infrared1"] is None:
                link.swap(0)
                phase = 2
            elif phase == 2 and rec.values["infrared1"] is not None:
                phase = 3                   # its events follow this sample
            elif phase == 3:
                break
    finally:
        poller.close()
        link.close()
    assert phase == 3
    changes = [(r.element, r.state) for r in recs if isinstance(r, Event) and r.kind == "device"]
    assert changes == [("infrared1", "changed"), ("infrared1", "restored")]


def test_record_says_so_on_the_console_and_in_the_take(tmp_path, capsys):
    link = Replug("infrared", "ultrasonic", {"A": 5, "4": 0.26})
    spec = f"wifi:127.0.0.1:{link.server.port}:{link.bricks[0].serial}"
    threading.Timer(0.4, lambda: link.server.brick.ports.__setitem__("4", link.bricks[1].ports["4"])).start()
    out = tmp_path / "take.jsonl"
    try:
        assert main(["ev3", "record", "--brick", spec, "-o", str(out), "--duration", "0.8", "--rate", "100"]) == 0
    finally:
        link.close()
    err = capsys.readouterr().err
    assert "port 4" in err and "ultrasonic" in err and "infrared1" in err
    take = read_take(out)
    assert take.malformed == 0
    dev = [e for e in take.events if e["event"] == "device"]
    assert [(e["element"], e["state"]) for e in dev] == [("infrared1", "changed")]
    assert "ultrasonic" in dev[0]["device"]
    after = [s for s in take.samples if s["seq"] >= dev[0]["seq"]]
    assert after and all(s["values"]["infrared1"] is None for s in after)


# ------------------------------------------------------------ ev3-sim --script / --replay (item 8)

@pytest.mark.parametrize("source", ["script", "replay"])
def test_sim_script_and_replay_step_touch_values(tmp_path, source):
    """Touch values were interpolated (0.5 halfway to a press: pressed early); now they step at their
    frame's time while motors still interpolate."""
    import argparse
    import json
    from waldo.assist.commands.ev3 import _load_script
    from waldo.capture.take import TakeWriter
    if source == "script":
        path = tmp_path / "s.json"
        path.write_text(json.dumps([{"t": 0, "A": 0, "4": 0}, {"t": 1, "A": 90, "4": 1}, {"t": 2, "A": 90, "4": 0}]))
        args = argparse.Namespace(script=str(path), replay=None)
    else:
        path = tmp_path / "take.jsonl"
        with TakeWriter(path, [{"id": "large1", "type": "large", "unit": "deg", "port": "A"},
                               {"id": "touch1", "type": "touch", "unit": "state", "port": "4"}]) as w:
            for t, a, touch in ((0, 0, 0), (1, 90, 1), (2, 90, 0)):
                w.sample(t, t, {"large1": a, "touch1": touch})
        args = argparse.Namespace(script=None, replay=str(path))
    script = _load_script(args, {"A": "large", "4": "touch"})
    got = {t: script.frame(t, 0) for t in (0.0, 0.5, 0.99, 1.0, 1.5, 2.0)}     # the first call is t = 0
    assert [got[t]["4"] for t in sorted(got)] == [0, 0, 0, 1, 1, 0]
    assert got[0.5]["A"] == pytest.approx(45.0)                                # motors still interpolate
