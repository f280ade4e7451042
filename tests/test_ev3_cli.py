"""``waldo ev3 ...`` and ``waldo ev3-sim`` end to end against the simulated brick."""
import json
import os
import re
import socket
import subprocess
import sys
import threading
from pathlib import Path

import pytest

from waldo.assist.cli import main
from waldo.capture.ev3.sim import FaultPlan, SimBrick, SimServer, StaticScript
from waldo.capture.take import read_take

ROOT = Path(__file__).resolve().parents[1]


def _udp_port():
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


@pytest.fixture
def sim():
    brick = SimBrick({"A": "large", "B": "medium", "1": "gyro", "4": "touch"},
                     StaticScript({"A": 30, "B": -4, "1": 12, "4": 1}), FaultPlan(latency_s=0.002))
    server = SimServer(brick, port=0, beacon_port=None).start()
    yield brick, server, f"wifi:127.0.0.1:{server.port}:{brick.serial}"
    server.stop()


def test_ports_lists_every_port(sim, capsys):
    brick, server, spec = sim
    assert main(["ev3", "ports", "--brick", spec, "--json"]) == 0
    rows = {r["port"]: (r["type_id"], r["element"]) for r in json.loads(capsys.readouterr().out)}
    assert rows == {"A": (7, "large1"), "B": (8, "medium1"), "C": (126, None), "D": (126, None),
                    "1": (32, "gyro1"), "2": (126, None), "3": (126, None), "4": (16, "touch1")}


def test_record_writes_a_take_and_keeps_the_old_one(sim, tmp_path, capsys):
    brick, server, spec = sim
    out = tmp_path / "take.jsonl"
    out.write_text("older take\n", encoding="utf-8")
    assert main(["ev3", "record", "--brick", spec, "-o", str(out), "--duration", "0.4", "--rate", "50"]) == 0
    take = read_take(out)
    assert [e["id"] for e in take.elements] == ["large1", "medium1", "gyro1", "touch1"]
    assert [e["port"] for e in take.elements] == ["A", "B", "1", "4"]
    assert len(take.samples) >= 5 and take.malformed == 0
    assert all(s["values"] == {"large1": 30, "medium1": -4, "gyro1": 12, "touch1": 1} for s in take.samples)
    assert (tmp_path / "take.jsonl.bak").read_text(encoding="utf-8") == "older take\n"


def test_no_brick_is_one_line_and_exit_2(capsys):
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    assert main(["ev3", "ports", "--brick", f"wifi:127.0.0.1:{port}:0016535f1234"]) == 2
    err = capsys.readouterr().err
    assert err.startswith("waldo: no EV3 brick answers") and err.count("\n") == 1
    assert main(["ev3", "scan", "--listen", "127.0.0.1", "--beacon-port", str(_udp_port()), "--timeout", "0.3"]) == 2
    err = capsys.readouterr().err
    assert err.startswith("waldo: no EV3 brick found") and err.count("\n") == 1


def test_scan_finds_the_simulator(capsys):
    bport = _udp_port()
    brick = SimBrick(name="SCANME")
    with SimServer(brick, port=0, beacon_port=bport, beacon_interval_s=0.05) as server:
        assert main(["ev3", "scan", "--listen", "127.0.0.1", "--beacon-port", str(bport), "--timeout", "0.5"]) == 0
    out = capsys.readouterr().out
    assert f"wifi:127.0.0.1:{server.port}:{brick.serial}" in out and "SCANME" in out


def test_brick_that_stops_answering_ends_the_recording_cleanly(sim, tmp_path, capsys):
    brick, server, spec = sim
    out = tmp_path / "cut.jsonl"
    threading.Timer(0.5, server.stop).start()
    rc = main(["ev3", "record", "--brick", spec, "-o", str(out), "--duration", "20", "--give-up", "0.6"])
    err = capsys.readouterr().err
    assert rc == 2 and "stopped answering" in err and str(out) in err and err.count("\n") == 1
    take = read_take(out)
    assert not take.partial and take.malformed == 0
    good = [s for s in take.samples if not s.get("stale")]
    assert len(good) >= 5 and take.samples[-1].get("stale")


def test_ev3_sim_command_serves_the_protocol(capsys):
    bport = _udp_port()
    env = dict(os.environ, PYTHONPATH=str(ROOT))
    p = subprocess.Popen([sys.executable, "-m", "waldo.assist.cli", "ev3-sim", "--port", "0", "--beacon-port", str(bport),
                          "--devices", "A=large,2=ultrasonic", "--duration", "20"],
                         stdout=subprocess.PIPE, stderr=subprocess.PIPE, env=env, cwd=ROOT, text=True)
    try:
        line = p.stdout.readline()
        spec = re.search(r"--brick (\S+)", line).group(1)
        assert main(["ev3", "ports", "--brick", spec, "--json"]) == 0
        rows = {r["port"]: r["type_id"] for r in json.loads(capsys.readouterr().out)}
        assert rows["A"] == 7 and rows["2"] == 30 and rows["1"] == 126
        assert main(["ev3", "watch", "--brick", "wifi", "--listen", "127.0.0.1", "--beacon-port", str(bport),
                     "--duration", "0.3"]) == 0
        assert "large1=" in capsys.readouterr().out
    finally:
        p.terminate()
        p.wait(10)
    assert p.returncode == 0


def test_bad_sim_options_are_user_errors(capsys):
    assert main(["ev3-sim", "--devices", "A=gyro", "--duration", "0"]) == 2
    assert "motor port" in capsys.readouterr().err
