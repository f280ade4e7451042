"""The waldo-take v1 format: writer, reader, replay, and a recording killed with SIGKILL."""
import json
import os
import signal
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import pytest

from waldo.capture.take import Take, TakeError, TakeWriter, read_take, replay

ELEMENTS = [{"id": "large1", "type": "large", "unit": "deg", "port": "A"},
            {"id": "touch1", "type": "touch", "unit": "state", "port": "4"}]
ROOT = Path(__file__).resolve().parents[1]


def test_roundtrip_follows_the_shared_format(tmp_path):
    p = tmp_path / "a.jsonl"
    with TakeWriter(p, ELEMENTS, rate_hz=100) as w:
        w.sample(0.0, 0, {"large1": 12.0, "touch1": 0})
        w.sample(0.01, 1, {"large1": float("nan"), "touch1": 1}, stale=True)
        w.event(0.01, 1, "touch1", "pressed")
    lines = p.read_text(encoding="utf-8").splitlines()
    head = json.loads(lines[0])       # checked against docs/formats.md by hand, not via our reader
    assert head["format"] == "waldo-take" and head["version"] == 1 and head["rate_hz"] == 100.0
    assert head["elements"] == ELEMENTS and "T" in head["created"]
    assert json.loads(lines[1]) == {"t": 0.0, "seq": 0, "values": {"large1": 12.0, "touch1": 0}}
    assert json.loads(lines[2]) == {"t": 0.01, "seq": 1, "values": {"large1": None, "touch1": 1}, "stale": True}
    assert json.loads(lines[3]) == {"t": 0.01, "seq": 1, "event": "touch", "element": "touch1", "state": "pressed"}
    take = read_take(p)
    assert len(take.samples) == 2 and len(take.events) == 1 and take.malformed == 0 and not take.partial


def test_malformed_lines_counted_and_partial_tail_ignored(tmp_path):
    p = tmp_path / "b.jsonl"
    head = json.dumps({"format": "waldo-take", "version": 1, "created": "2026-01-01T00:00:00",
                       "rate_hz": None, "elements": ELEMENTS})
    body = [json.dumps({"t": 0.0, "seq": 0, "values": {"large1": 1}}),
            "this is not json",
            json.dumps({"t": "soon", "seq": 1, "values": {}}),
            json.dumps({"t": 0.1, "seq": 2, "values": {"large1": "x"}}),
            json.dumps({"t": 0.2, "seq": 3, "event": "touch", "element": "touch1", "state": "squeezed"}),
            "",
            json.dumps({"t": 0.3, "seq": 4, "values": {"large1": 4}})]
    p.write_text(head + "\n" + "\n".join(body) + "\n" + '{"t": 0.4, "seq": 5, "val', encoding="utf-8")
    take = read_take(p)
    assert [r["seq"] for r in take.records] == [0, 4]
    assert take.malformed == 4 and take.partial


def test_bad_header_is_one_clear_error(tmp_path):
    p = tmp_path / "c.jsonl"
    p.write_text('{"format": "something-else"}\n', encoding="utf-8")
    with pytest.raises(TakeError, match="not a waldo take"):
        read_take(p)
    p.write_text('{"format": "waldo-take", "version": 9, "elements": []}\n', encoding="utf-8")
    with pytest.raises(TakeError, match="version 9"):
        read_take(p)
    p.write_text("", encoding="utf-8")
    with pytest.raises(TakeError, match="empty"):
        read_take(p)


def test_existing_take_is_kept_as_backup(tmp_path):
    p = tmp_path / "d.jsonl"
    p.write_text("precious\n", encoding="utf-8")
    w = TakeWriter(p, ELEMENTS)
    w.close()
    assert (tmp_path / "d.jsonl.bak").read_text(encoding="utf-8") == "precious\n"
    w2 = TakeWriter(p, ELEMENTS)
    w2.close()
    assert w2.backup.endswith("d.jsonl.bak.1") and os.path.exists(w2.backup)


def test_replay_real_time_and_as_fast_as_possible():
    take = Take({"format": "waldo-take", "version": 1, "elements": ELEMENTS},
                [{"t": 10.0 + 0.5 * i, "seq": i, "values": {"large1": i}} for i in range(5)])
    clock = [0.0]
    slept = []

    def sleep(d):
        slept.append(d)
        clock[0] += d
    out = list(replay(take, 1.0, clock=lambda: clock[0], sleep=sleep))
    assert [r["seq"] for r in out] == [0, 1, 2, 3, 4]
    assert slept == pytest.approx([0.5] * 4) and clock[0] == pytest.approx(2.0)
    slept.clear()
    assert [r["seq"] for r in replay(take, None, clock=lambda: clock[0], sleep=sleep)] == [0, 1, 2, 3, 4]
    assert slept == []
    list(replay(take, 4.0, clock=lambda: clock[0], sleep=sleep))
    assert sum(slept) == pytest.approx(0.5)


CHILD = textwrap.dedent("""
    import sys
    from waldo.capture.ev3 import wifi
    from waldo.capture.ev3.client import Client
    from waldo.capture.ev3.stream import Poller, record
    from waldo.capture.take import TakeWriter
    port, serial, path = int(sys.argv[1]), sys.argv[2], sys.argv[3]
    poller = Poller(lambda: Client(wifi.connect("127.0.0.1", port, serial)), rate_hz=100).open()
    writer = TakeWriter(path, [e.header() for e in poller.elements], 100)
    print("recording", flush=True)
    record(poller, writer)
""")


def test_take_killed_with_sigkill_replays_all_but_the_last_100_ms(tmp_path):
    from waldo.capture.ev3.sim import FrameScript, SimBrick, SimServer
    script = FrameScript([{"A": k, "2": 0.01 * (k % 200 + 1)} for k in range(100000)])
    brick = SimBrick({"A": "large", "2": "ultrasonic"}, script)
    path = tmp_path / "killed.jsonl"
    with SimServer(brick, port=0, beacon_port=None) as server:
        env = dict(os.environ, PYTHONPATH=str(ROOT))
        child = subprocess.Popen([sys.executable, "-c", CHILD, str(server.port), brick.serial, str(path)],
                                 stdout=subprocess.PIPE, env=env, cwd=ROOT)
        try:
            assert child.stdout.readline().strip() == b"recording"
            time.sleep(1.0)
            kill_time = time.time()
            child.send_signal(signal.SIGKILL)
            child.wait(10)
        finally:
            if child.poll() is None:
                child.kill()
    assert child.returncode == -signal.SIGKILL
    take = read_take(path)
    assert take.malformed == 0
    got = [(s["seq"], s["values"]["large1"]) for s in take.samples]
    # every reply the brick sent until 100 ms before the kill is in the take, in order, exact
    due = [r["index"] for r in brick.log if r["index"] is not None and r.get("sent", kill_time) < kill_time - 0.1]
    assert len(due) > 50
    assert [v for _, v in got[:len(due)]] == due
    assert [s for s, _ in got] == list(range(len(got)))
    assert all(abs(s["values"]["ultrasonic1"] - 0.01 * (s["values"]["large1"] % 200 + 1)) < 1e-6
               for s in take.samples)
