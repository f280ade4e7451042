"""LeoCAD 21.06 as an independent reader of what Waldo writes and places.

A small MPD (two Technic beams 7 joined by a pin 2780 through their end holes; a large
motor sub-model with an axle 6 through its hub) written by render.ldraw.write; LeoCAD
renders a step and exports Wavefront; every piece's box in LeoCAD's export must match
Waldo's own flattened mesh placed by Waldo's MPD reader within 0.5 LDU.
"""
import cv2
import numpy as np
import pytest

from ldraw_fixtures import lib  # noqa: F401  (fixture)
from waldo.render.ldraw.leocad import leocad_available, leocad_export_obj, leocad_render
from waldo.render.ldraw.write import mpd_text


def at(x, y, z, R=np.eye(3)):
    M = np.eye(4)
    M[:3, :3], M[:3, 3] = R, (x, y, z)
    return M


X_TO_Y = np.array([[0, -1, 0], [1, 0, 0], [0, 0, 1.0]])      # the pin's own x axis along the holes' y
ABOUT_Y = np.array([[0, 0, 1], [0, 1, 0], [-1, 0, 0.0]])


@pytest.fixture(scope="module")
def leocad_lib(lib):
    if not leocad_available():
        pytest.skip("LeoCAD or xvfb-run is not installed (tools/install-apt.sh installs them)")
    return lib


def test_leocad_reads_what_waldo_places(leocad_lib, tmp_path):
    lib = leocad_lib
    # beam B one beam-thickness (20 LDU) above A and 2 holes along: A's hole z=60 over B's z=20;
    # the pin (40 long, centred at y=-10) spans both beams (y from -30 to 10)
    main = [[("32524.dat", 15, at(0, 0, 0))],
            [("32524.dat", 0, at(0, -20, 40)), ("2780.dat", 0, at(0, -10, 60, X_TO_Y))],
            [("motor.ldr", 16, at(200, 0, 0, ABOUT_Y))]]
    motor = [[("95658.dat", 71, at(0, 0, 0))], [("3706.dat", 72, at(0, 0, 0))]]
    path = tmp_path / "pinned.mpd"
    path.write_text(mpd_text([("pinned.ldr", main, "two beams and a motor"), ("motor.ldr", motor, "motor")]))
    model = lib.read_model(path)
    assert model.missing == set() and model.steps == 3
    assert [(p.part, p.step) for p in model.placements] == [
        ("32524.dat", 0), ("32524.dat", 1), ("2780.dat", 1), ("95658.dat", 2), ("3706.dat", 2)]
    png = tmp_path / "step.png"
    boxes = leocad_export_obj(path, tmp_path / "pinned.obj", png=png, step=2, width=320, height=240)
    assert len(boxes) == len(model.placements)
    for p, (_group, _material, lo, hi) in zip(model.placements, boxes):
        v = lib.part(p.part).triangles.reshape(-1, 3).astype(float)
        w = v @ p.matrix[:3, :3].T + p.matrix[:3, 3]
        assert np.abs(w.min(axis=0) - lo).max() < 0.5, p.part
        assert np.abs(w.max(axis=0) - hi).max() < 0.5, p.part
    img = cv2.imread(str(png))
    assert img is not None and img.shape == (240, 320, 3)
    assert (img.min(axis=2) < 128).sum() > 200           # the black beam is drawn on the light background


def test_leocad_render_one_step(leocad_lib, tmp_path):
    path = tmp_path / "one.ldr"
    path.write_text("0 one\n1 4 0 0 0 1 0 0 0 1 0 0 0 1 3001.dat\n0 STEP\n1 1 0 -24 0 1 0 0 0 1 0 0 0 1 3001.dat\n")
    out = leocad_render(path, tmp_path / "one.png", step=1, width=160, height=120, lib=leocad_lib)
    img = cv2.imread(str(out))[..., ::-1].astype(int)
    red = (img[..., 0] > 120) & (img[..., 1] < 60) & (img[..., 2] < 60)
    blue = (img[..., 2] > 120) & (img[..., 0] < 80)
    assert red.sum() > 100 and blue.sum() == 0          # step 1 holds the red brick only
