"""`waldo render scene` end to end, through the real CLI."""
import json
import subprocess
import sys
from pathlib import Path

import cv2
import numpy as np

ROOT = Path(__file__).resolve().parents[1]


def _waldo(*args):
    return subprocess.run([sys.executable, "-m", "waldo.assist.cli", *args], cwd=ROOT, capture_output=True, text=True,
                          timeout=120)


def test_render_example_scene_writes_frames_truth_layout_and_overlay(tmp_path):
    out = tmp_path / "frames"
    r = _waldo("render", "scene", "examples/scenes/prop.json", "-o", str(out), "--frames", "1", "--overlay")
    assert r.returncode == 0, r.stderr
    color = cv2.imread(str(out / "color_000000.png"), cv2.IMREAD_UNCHANGED)
    depth = cv2.imread(str(out / "depth_000000.png"), cv2.IMREAD_UNCHANGED)
    assert color.shape == (480, 640, 3) and color.dtype == np.uint8
    assert depth.shape == (480, 640) and depth.dtype == np.uint16
    truth = json.loads((out / "truth.json").read_text())
    assert truth["format"] == "waldo-scene-truth" and len(truth["frames"]) == 1
    assert set(truth["frames"][0]["bricks"]) == {"large1", "medium1", "gyro1", "beam1", "box1"}
    # the large motor is 0.5-0.6 m from the camera: its measured depth agrees with the true pose
    T = np.array(truth["frames"][0]["bricks"]["large1"]["T_cam_brick"])
    u, v = (np.array(truth["frames"][0]["bricks"]["large1"]["tags"]["0"]["corners_px"]).mean(0)).round().astype(int)
    assert abs(depth[v, u] / 1000.0 - T[2, 3]) < 0.03
    layout = json.loads((out / "layout.json").read_text())
    assert layout["format"] == "waldo-tag-layout"
    assert (out / "overlay_000000.png").exists()
    # rendering the same again changes nothing and piles up no .bak; the overlay this render does not write is
    # moved aside (.bak) so the folder never mixes two renders
    r = _waldo("render", "scene", "examples/scenes/prop.json", "-o", str(out), "--frames", "1")
    assert r.returncode == 0, r.stderr
    assert sorted(p.name for p in out.iterdir()) == ["color_000000.png", "depth_000000.png", "layout.json",
                                                     "overlay_000000.png.bak", "truth.json"]


def test_bad_scene_is_one_line_exit_2(tmp_path):
    bad = tmp_path / "bad.json"
    bad.write_text('{"camera": {}, "bricks": [{"type": "large", "tags": [{"id": 1, "face": "left", "size": 0.2}]}]}')
    r = _waldo("render", "scene", str(bad), "-o", str(tmp_path / "o"))
    assert r.returncode == 2
    assert r.stderr.startswith("waldo: ") and "does not fit" in r.stderr and len(r.stderr.strip().splitlines()) == 1
    r = _waldo("render", "scene", str(tmp_path / "missing.json"), "-o", str(tmp_path / "o"))
    assert r.returncode == 2 and "no such file" in r.stderr
