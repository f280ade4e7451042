"""`waldo camera record` / `play` end to end, in subprocesses like a user runs them."""
import subprocess
import sys

import cv2
import numpy as np
import pytest

from waldo.capture.rgbd.openni_runtime import candidate_dirs
from waldo.capture.rgbd.pattern import DEFAULT_INTRINSICS as K, pattern_color, pattern_depth

needs_openni = pytest.mark.skipif(not candidate_dirs(), reason="libOpenNI2 (libopenni2-dev) not installed")


def waldo(*args, timeout=120):
    return subprocess.run([sys.executable, "-m", "waldo.assist.cli", "camera", *args],
                          capture_output=True, text=True, timeout=timeout)


def test_record_pattern_play_pngs_and_backup(tmp_path):
    out = tmp_path / "take.oni"
    r = waldo("record", "--device", "pattern", "-o", str(out), "--frames", "4")
    assert r.returncode == 0, r.stderr
    first = out.read_bytes()
    r = waldo("record", "--device", "pattern:3", "-o", str(out))
    assert r.returncode == 0 and "take.oni.bak" in r.stdout
    assert (tmp_path / "take.oni.bak").read_bytes() == first       # the old take is kept, byte for byte
    r = waldo("play", str(out), "--png", str(tmp_path / "png"))
    assert r.returncode == 0, r.stderr
    lines = r.stdout.splitlines()
    assert len(lines) == 4 and lines[0].startswith("frame     0") and "3 frames" in lines[-1]
    for k in range(3):
        depth = cv2.imread(str(tmp_path / "png" / f"depth_{k:05d}.png"), cv2.IMREAD_UNCHANGED)
        color = cv2.imread(str(tmp_path / "png" / f"color_{k:05d}.png"), cv2.IMREAD_COLOR)
        assert depth.dtype == np.uint16 and np.array_equal(depth, pattern_depth(k, K.width, K.height))
        assert np.array_equal(color[:, :, ::-1], pattern_color(k, K.width, K.height))


def test_play_damaged_file_one_line_nonzero(tmp_path):
    out = tmp_path / "take.oni"
    assert waldo("record", "--device", "pattern:5", "-o", str(out)).returncode == 0
    data = out.read_bytes()
    out.write_bytes(data[: len(data) // 2])
    r = waldo("play", str(out))
    assert r.returncode == 2
    err = r.stderr.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("waldo: ") and "damaged at byte" in err[0]
    assert "Traceback" not in r.stderr
    n_ok = int(err[0].split("; ")[-1].split()[0])
    assert n_ok >= 1 and len(r.stdout.splitlines()) == n_ok        # the frames before it did play


def test_bad_input_messages(tmp_path):
    r = waldo("play", str(tmp_path / "missing.oni"))
    assert r.returncode == 2 and r.stderr.startswith("waldo: no such recording")
    r = waldo("record", "--device", "bogus", "-o", str(tmp_path / "x.oni"), "--frames", "1")
    assert r.returncode == 2 and "unknown device" in r.stderr and len(r.stderr.splitlines()) == 1


@needs_openni
def test_record_dummy_device_then_libopenni2_plays_it(tmp_path):
    out = tmp_path / "dummy.oni"
    r = waldo("record", "--device", "dummy", "-o", str(out), "--frames", "5")
    assert r.returncode == 0, r.stderr
    assert "wrote 5 frames (320x240)" in r.stdout
    r = waldo("play", "--openni", str(out))
    assert r.returncode == 0, r.stderr
    stats = [ln for ln in r.stdout.splitlines() if ln.startswith("frame")]
    assert len(stats) == 5
    # DummyDevice's test pattern: a few hundred valid depth pixels at 967-2000 mm (platform-notes 6)
    assert all("min 9" in ln and "max 2000 mm" in ln for ln in stats)
    r2 = waldo("play", str(out))            # Waldo's reader gives the same per-frame stats
    assert r2.stdout.splitlines()[:5] == stats
