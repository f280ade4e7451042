"""Progress bars and Ctrl-C for the long commands (issue 12 item 5).

The bar itself with a fake clock (figures computed here, not by the module);
the terminal bar through a real pseudo-terminal (python's pty); Ctrl-C as a real
SIGINT to a child process: an interrupted render leaves a whole folder (the
frames it kept, a truth.json listing exactly them, no stale frames of an
earlier render mixed in, the user's own files untouched), an interrupted
recording is a whole .oni file that libOpenNI2 plays.
"""
import io
import json
import os
import pty
import re
import select
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from waldo.mapping.progress import Progress, clock

ROOT = Path(__file__).resolve().parents[1]


class FakeClock:
    def __init__(self):
        self.t = 100.0

    def __call__(self):
        return self.t


def test_not_a_terminal_one_summary_line_at_the_end():
    t, s = FakeClock(), io.StringIO()
    bar = Progress("render scene", total=40, unit="frames", stream=s, tty=False, timer=t)
    for _ in range(40):
        t.t += 0.1
        bar.update()
    assert s.getvalue() == ""                                  # quiet while working
    bar.close()
    assert s.getvalue() == f"render scene: 40 frames in 4.0 s ({40 / 4.0:.1f} frames/s)\n"
    bar.close()                                                # closing twice writes nothing more
    assert s.getvalue().count("\n") == 1


def test_terminal_bar_counts_elapsed_rate_and_time_left_at_most_ten_redraws_a_second():
    t, s = FakeClock(), io.StringIO()
    with Progress("camera record", total=200, unit="frames", stream=s, tty=True, timer=t) as bar:
        for k in range(100):                                   # 100 frames in 1 s
            t.t += 0.01
            bar.update()
        line = bar.line()
    draws = s.getvalue().split("\r\x1b[K")
    assert 2 <= len([d for d in draws if d]) <= 1 + 11          # at most every 0.1 s (plus the first and the end)
    # after 100 of 200 frames in 1 s: 100 frames/s, 1 s left; the bar is half full
    assert "[" + "#" * 12 + "." * 12 + "]" in line and "100/200 frames" in line
    assert "0:01" in line and "100.0 frames/s" in line and "0:01 left" in line
    assert s.getvalue().endswith("camera record: 100 frames in 1.0 s (100.0 frames/s)\n")


def test_a_quick_job_shows_nothing_and_says_keep_the_bar_whole():
    t, s = FakeClock(), io.StringIO()
    with Progress("map drone", quiet_under_s=1.0, stream=s, tty=True, timer=t) as bar:
        t.t += 0.3
    assert s.getvalue() == "" and bar.done == 0
    out = io.StringIO()
    with Progress("ev3 record", unit="samples", stream=s, tty=True, timer=t) as bar:
        t.t += 0.5
        bar.update(7)
        bar.say("waldo: port 1: its readings are left out (null)")
        bar.say("a line for stdout", out)
    text = s.getvalue()
    assert "waldo: port 1: its readings are left out (null)\n" in text
    assert out.getvalue() == "a line for stdout\n"
    # each message starts on a cleared line, and the bar is drawn again after it
    assert text.index("\r\x1b[Kwaldo: port 1") < text.rindex("ev3 record:  7 samples")


def test_interrupted_summary_and_clock():
    t, s = FakeClock(), io.StringIO()
    with pytest.raises(KeyboardInterrupt):
        with Progress("render scene", total=40, unit="frames", stream=s, tty=False, timer=t) as bar:
            for _ in range(19):
                t.t += 0.2
                bar.update()
            raise KeyboardInterrupt
    assert s.getvalue() == "render scene: interrupted after 19 of 40 frames (3.8 s)\n"
    assert (clock(0), clock(61.9), clock(3600 + 62)) == ("0:00", "1:01", "1:01:02")


# ---------------------------------------------------------------- through the real command

def _tiny_scene(tmp_path, frames):
    """The example prop scene at 80x60 pixels (fast to render), ``frames`` long."""
    doc = json.loads((ROOT / "examples" / "scenes" / "prop.json").read_text())
    doc["frames"] = frames
    doc["armature"]["file"] = str(ROOT / "examples" / "scenes" / doc["armature"]["file"])
    doc["camera"]["intrinsics"] = {"fx": 65.6, "fy": 65.6, "cx": 39.5, "cy": 29.5, "width": 80, "height": 60}
    p = tmp_path / "tiny.json"
    p.write_text(json.dumps(doc))
    return p


def test_render_on_a_terminal_draws_the_bar(tmp_path):
    scene = _tiny_scene(tmp_path, 3)
    master, slave = pty.openpty()
    proc = subprocess.Popen([sys.executable, "-m", "waldo.assist.cli", "render", "scene", str(scene), "-o",
                             str(tmp_path / "out")], cwd=ROOT, stdout=subprocess.PIPE, stderr=slave)
    os.close(slave)
    got = b""
    while True:
        r, _, _ = select.select([master], [], [], 120)
        if not r:
            break
        try:
            chunk = os.read(master, 4096)
        except OSError:                         # the child closed the terminal
            break
        if not chunk:
            break
        got += chunk
    proc.wait(60)
    os.close(master)
    text = got.decode()
    assert proc.returncode == 0, text
    assert re.search(r"\r\x1b\[Krender scene:  \[[#.]{24}\]  [0-3]/3 frames  \d+:\d\d", text), text
    assert text.rstrip().endswith("frames/s)") and "render scene: 3 frames in " in text


def _wait_for(pred, timeout):
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        if pred():
            return True
        time.sleep(0.05)
    return False


def test_ctrl_c_during_a_render_keeps_a_whole_folder(tmp_path):
    scene = _tiny_scene(tmp_path, 2000)
    out = tmp_path / "out"
    out.mkdir()
    (out / "notes.txt").write_text("mine")
    (out / "color_001999.png").write_bytes(b"a stale frame of an earlier render")
    proc = subprocess.Popen([sys.executable, "-m", "waldo.assist.cli", "render", "scene", str(scene), "-o",
                             str(out)], cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    staged = lambda: [p for d in out.glob(".rendering-*") for p in d.glob("depth_*.png")]  # noqa: E731
    assert _wait_for(lambda: len(staged()) >= 3, 120), proc.kill() or proc.communicate()
    assert not list(out.glob("depth_*.png"))                  # nothing mixed in while it renders
    proc.send_signal(signal.SIGINT)
    stdout, stderr = proc.communicate(timeout=60)
    assert proc.returncode == 130, stderr
    truth = json.loads((out / "truth.json").read_text())
    kept = [int(f["color"][6:12]) for f in truth["frames"]]
    colors = sorted(int(p.name[6:12]) for p in out.glob("color_*.png"))
    depths = sorted(int(p.name[6:12]) for p in out.glob("depth_*.png"))
    assert len(kept) >= 3 and colors == depths == kept == list(range(len(kept)))
    m = re.search(r"waldo: render interrupted: kept frames 0-(\d+) \((\d+) of 2000\)", stderr)
    assert m and int(m[1]) == len(kept) - 1 and int(m[2]) == len(kept), stderr
    assert "interrupted after" in stderr and "Traceback" not in stderr
    assert (out / "layout.json").exists() and not list(out.glob(".rendering-*"))
    assert (out / "notes.txt").read_text() == "mine"
    assert (out / "color_001999.png.bak").read_bytes() == b"a stale frame of an earlier render"


def test_ctrl_c_during_a_recording_keeps_a_file_libopenni2_plays(tmp_path):
    from waldo.capture.rgbd.openni_runtime import candidate_dirs
    if not candidate_dirs():
        pytest.skip("libOpenNI2 (libopenni2-dev) not installed")
    out = tmp_path / "take.oni"
    proc = subprocess.Popen([sys.executable, "-m", "waldo.assist.cli", "camera", "record", "--device", "dummy",
                             "--frames", "100000", "-o", str(out)], cwd=ROOT, stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True)
    # a 320x240 frame is ~0.38 MB (16-bit depth + RGB): wait for three, so that two are whole when it stops
    assert _wait_for(lambda: out.exists() and out.stat().st_size > 1_200_000, 120), proc.kill() or proc.communicate()
    proc.send_signal(signal.SIGINT)
    stdout, stderr = proc.communicate(timeout=60)
    assert proc.returncode == 130, stderr
    m = re.search(r"kept the (\d+) frames recorded in", stderr)
    assert m and int(m[1]) >= 2 and "Traceback" not in stderr, stderr
    assert "camera record: interrupted after" in stderr
    r = subprocess.run([sys.executable, "-m", "waldo.assist.cli", "camera", "play", "--openni", "--quiet", str(out)],
                       cwd=ROOT, capture_output=True, text=True, timeout=120)
    assert r.returncode == 0 and f": {m[1]} frames, 320x240" in r.stdout, r.stdout + r.stderr


def test_ev3_record_summary_counts_the_samples_in_the_take(tmp_path, capsys):
    """Not a terminal: one summary line, and its count is the take's (read back with the take reader)."""
    from waldo.assist.cli import main
    from waldo.capture.ev3.sim import FaultPlan, SimBrick, SimServer, StaticScript
    from waldo.capture.take import read_take
    brick = SimBrick({"A": "large"}, StaticScript({"A": 30}), FaultPlan(latency_s=0.002))
    server = SimServer(brick, port=0, beacon_port=None).start()
    try:
        out = tmp_path / "take.jsonl"
        assert main(["ev3", "record", "--brick", f"wifi:127.0.0.1:{server.port}:{brick.serial}", "-o", str(out),
                     "--duration", "0.4", "--rate", "50"]) == 0
    finally:
        server.stop()
    err = capsys.readouterr().err.strip().splitlines()
    n = len(read_take(out).samples)
    assert len(err) == 1 and re.fullmatch(rf"ev3 record: {n} samples in \d+\.\d s \(\d+\.\d samples/s\)", err[0]), err
    assert n >= 5


def test_the_bar_fits_a_narrow_terminal():
    import fcntl
    import struct
    import termios
    master, slave = pty.openpty()
    fcntl.ioctl(slave, termios.TIOCSWINSZ, struct.pack("HHHH", 24, 30, 0, 0))     # 24 rows, 30 columns
    tty = os.fdopen(slave, "w")
    t = FakeClock()
    with Progress("render scene", total=40, unit="frames", stream=tty, timer=t) as bar:
        for _ in range(5):
            t.t += 0.2
            bar.update()
    got = b""
    while select.select([master], [], [], 0.5)[0]:           # the terminal hands it over in pieces
        got += os.read(master, 65536)
    tty.close()
    os.close(master)
    text = got.decode()
    draws = [d.rstrip("\r\n") for d in text.split("\r\x1b[K") if d.strip()]
    assert len(draws) >= 5 and all(len(d) <= 29 for d in draws[:-1]), draws      # a wrapped bar cannot be redrawn
    assert draws[-1] == "render scene: 5 frames in 1.0 s (5.0 frames/s)"          # the summary is never cut


def test_ctrl_c_during_assemble_says_what_is_there_and_every_file_is_whole(tmp_path):
    import cv2
    rigmap = tmp_path / "lamp.rigmap.json"
    r = subprocess.run([sys.executable, "-m", "waldo.assist.cli", "map", str(ROOT / "examples" / "lamp.json"),
                        "--elements", "3xlarge,1xmedium,hip", "-o", str(rigmap)], cwd=ROOT, capture_output=True,
                       text=True, timeout=120)
    assert r.returncode == 0, r.stderr
    out = tmp_path / "booklet"
    proc = subprocess.Popen([sys.executable, "-m", "waldo.assist.cli", "assemble", str(rigmap), "-o", str(out)],
                            cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    assert _wait_for(lambda: (out / "step_01.png").exists(), 120), proc.kill() or proc.communicate()
    proc.send_signal(signal.SIGINT)
    stdout, stderr = proc.communicate(timeout=120)
    if proc.returncode == 0:
        pytest.skip("assemble finished before Ctrl-C reached it")
    assert proc.returncode == 130 and "Traceback" not in stderr, stderr
    assert re.search(rf"waldo: assemble interrupted while writing (the booklet|the LEGO model and its pictures): "
                     rf".*in {re.escape(str(out))}", stderr), stderr
    pngs = list(out.glob("*.png"))
    assert pngs and all(cv2.imread(str(p)) is not None for p in pngs)       # each file there is whole
    assert not list(out.glob(".*tmp*"))                                      # no temporary file left
