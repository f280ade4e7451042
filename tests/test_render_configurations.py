"""The rig-map pictures: labels on free space, a legend, turning arrows, every configuration of a big rig.

Facts from outside the renderer: label boxes and bone segments are intersected here by sampling the
segments (no code of the placer); a bone's rest axes come from assist.registration.geometry's
independent port of Blender's vec_roll_to_mat3; which way Blender's front, side and top views look is
Blender's (front from -y, right side from +x, top from +z); which elements are motors is read from
the catalog file itself.
"""
import json
import os
from itertools import combinations
from pathlib import Path

import cv2
import numpy as np
import pytest

from waldo.assist.cli import main
from waldo.assist.registration.geometry import bone_rest_matrix
from waldo.mapping.armature import load_armature
from waldo.render.configurations import contact_sheet, draw_configurations, draw_page

ROOT = Path(__file__).resolve().parents[1]
EX = ROOT / "examples"
TOWARD_VIEWER = {"front": np.array([0.0, -1.0, 0.0]), "side": np.array([1.0, 0.0, 0.0]),
                 "top": np.array([0.0, 0.0, 1.0])}
SCREEN_AXES = {"front": (0, 2), "side": (1, 2), "top": (0, 1)}     # (right, up) armature axes
EDGE = 3                                                            # px every text keeps from the edges
MOTORS = {t for t, d in json.loads((ROOT / "mapping/data/elements.json").read_text())["types"].items()
          if d.get("family") == "motor"}


def _rigmap(tmp, arm, elements, *extra):
    out = tmp / f"{Path(arm).stem}.rigmap.json"
    assert main(["map", str(arm), "--elements", elements, "-o", str(out), *extra]) == 0
    return json.loads(out.read_text())


@pytest.fixture(scope="module")
def small(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("pictures")
    return {"drone": (load_armature(EX / "drone.json"),
                      _rigmap(tmp, EX / "drone.json", "3xlarge,1xmedium,1xultrasonic,hip")),
            "lamp": (load_armature(EX / "lamp.json"), _rigmap(tmp, EX / "lamp.json", "3xlarge,1xmedium,hip"))}


@pytest.fixture(scope="module")
def wolf(tmp_path_factory):
    """The wolf mapped and drawn by the command, as a user runs it."""
    tmp = tmp_path_factory.mktemp("wolf")
    import contextlib
    import io
    buf = io.StringIO()
    with contextlib.redirect_stdout(buf):
        assert main(["map", str(EX / "rigify/wolf.json"), "--elements", "3xlarge,1xmedium,hip",
                     "-o", str(tmp / "wolf.rigmap.json"), "--png", str(tmp / "wolf.png")]) == 0
    rigmap = json.loads((tmp / "wolf.rigmap.json").read_text())
    return load_armature(EX / "rigify/wolf.json"), rigmap, tmp, buf.getvalue()


def _inside(box, rect, m):
    return box[0] >= rect[0] + m and box[1] >= rect[1] + m and box[2] <= rect[2] - m and box[3] <= rect[3] - m


def _disjoint(a, b):
    return a[2] <= b[0] or b[2] <= a[0] or a[3] <= b[1] or b[3] <= a[1]


def _hits(box, p, q, step=0.25):
    """Does the segment p-q pass through the box (closed, in pixels)?"""
    n = max(2, int(np.hypot(*np.subtract(q, p)) / step) + 2)
    t = np.linspace(0, 1, n)[:, None]
    pts = np.asarray(p, float) * (1 - t) + np.asarray(q, float) * t
    x0, y0, x1, y1 = box
    return bool(np.any((pts[:, 0] >= x0) & (pts[:, 0] <= x1) & (pts[:, 1] >= y0) & (pts[:, 1] <= y1)))


def check_layout(page):
    """Every text box pairwise disjoint, inside the picture's margins (and its panel's), and no label on
    a bone or an arrow of its panel."""
    H, W = page.image.shape[:2]
    boxes = [t.box for t in page.texts]
    assert boxes
    for t in page.texts:
        assert _inside(t.box, (0, 0, W, H), EDGE), (t.kind, t.box, t.lines, (W, H))
        if t.panel is not None:
            assert _inside(t.box, page.panels[t.panel], 1), (t.kind, t.box, t.lines, page.panels[t.panel])
    for a, b in combinations(page.texts, 2):
        assert _disjoint(a.box, b.box), (a.lines, a.box, b.lines, b.box)
    for t in page.texts:
        if t.kind != "label":
            continue
        for name, (p, q) in page.bones[t.panel].items():
            assert not _hits(t.box, p, q), (t.lines, t.box, name, p, q)
        for ar in page.arrows:
            if ar.panel == t.panel:
                for p, q in zip(ar.points[:-1], ar.points[1:]):
                    assert not _hits(t.box, p, q), (t.lines, t.box, "arrow", ar.bone, ar.element)
        x0, y0, x1, y1 = t.box                                    # the text is really there
        assert (page.image[y0:y1, x0:x1] < 160).any(), t.lines
    return len(page.texts)


def test_drone_and_lamp_labels_touch_no_bone_no_label_no_edge(small):
    for name, (arm, rm) in small.items():
        pages = draw_configurations(arm, rm)
        assert len(pages) == 1 and pages[0].kind == "panels"
        assert len(pages[0].panels) == len(rm["configurations"])
        labels = [t for t in pages[0].texts if t.kind == "label"]
        assert {t.lines[0] for t in labels} == {b["bone"] for c in rm["configurations"] for b in c["bindings"]}
        assert check_layout(pages[0]) > len(labels)
        assert not pages[0].left_out
        legend = " ".join(" ".join(t.lines) for t in pages[0].texts if t.kind == "legend")
        assert "turning the motor forward" in legend and "other bones" in legend
        assert "cost" not in " ".join(" ".join(t.lines) for t in pages[0].texts)      # only with --explain
        ex = draw_configurations(arm, rm, explain=True)[0]
        assert "lower is easier" in " ".join(" ".join(t.lines) for t in ex.texts if t.kind == "title")
        check_layout(ex)


def test_wolf_pages_labels_touch_no_bone_no_label_no_edge(wolf):
    arm, rm, _tmp, _out = wolf
    phrases = [c["phrase"] for c in rm["configurations"]]
    face = phrases.index("left upper lid")                   # the crowded face, then a paw's fingers
    paw = phrases.index("left front pinky two")
    for idx in (list(range(face, face + 6)), list(range(paw - 2, paw + 4))):
        page = draw_page(arm, rm, idx, explain=True)
        check_layout(page)
        assert not page.left_out
        assert [t for t in page.texts if t.kind == "inset"]               # zoomed in: the whole wolf beside
    check_layout(contact_sheet(arm, rm))


def _area(pts):
    x, y = pts[:, 0], -pts[:, 1]                                  # y up, as the armature's view axes
    return 0.5 * float(np.sum(x * np.roll(y, -1) - np.roll(x, -1) * y))


def _expected(arm, bd, view):
    """(orientation, chord direction) of the turn a positive motor step gives, computed here."""
    b = arm[bd["bone"]]
    R = bone_rest_matrix(b.head, b.tail, b.roll)
    n = R[:, "xyz".index(bd["axis"])] * np.sign(bd["sign"] * bd["scale"])
    w = TOWARD_VIEWER[view]
    v = np.cross(n, w)                                            # where the side nearest the viewer goes
    i, j = SCREEN_AXES[view]
    return float(n @ w), np.array([v[i], v[j]])


def check_arrows(arm, rm, page):
    by = {(c_i, bd["bone"], bd["element"], bd["axis"]): bd for c_i, c in enumerate(rm["configurations"])
          for bd in c["bindings"]}
    types = {ch: e["type"] for e in rm["elements"] for ch in e.get("channels") or [e["id"]]}
    want = sorted((page.configurations.index(c_i), bone, el, ax) for (c_i, bone, el, ax), bd in by.items()
                  if c_i in page.configurations and bd["channel"] == "rot" and types[el] in MOTORS)
    assert sorted((a.panel, a.bone, a.element, a.axis) for a in page.arrows) == want
    checked = 0
    for a in page.arrows:
        bd = by[(page.configurations[a.panel], a.bone, a.element, a.axis)]
        facing, chord = _expected(arm, bd, page.view)
        if abs(facing) > 0.35:                                    # seen face on: turning CCW or CW
            assert np.sign(_area(a.points)) == np.sign(facing), (a.bone, a.element, facing)
            checked += 1
        d = a.points[-1] - a.points[0]
        if np.linalg.norm(chord) > 0.3:                           # its near side goes this way
            assert float(np.array([d[0], -d[1]]) @ chord) > 0, (a.bone, a.element, chord, d)
            checked += 1
    return checked


def test_arrows_turn_the_way_the_binding_signs_say(small, wolf):
    total = 0
    arm_w, rm_w = wolf[0], wolf[1]
    cases = list(small.values()) + [(arm_w, rm_w)]
    for arm, rm in cases:
        pages = [draw_page(arm, rm, list(range(min(6, len(rm["configurations"])))))]
        n = check_arrows(arm, rm, pages[0])
        assert n >= len(pages[0].arrows)
        flipped = json.loads(json.dumps(rm))                      # every sign the other way: every arrow too
        for c in flipped["configurations"]:
            for bd in c["bindings"]:
                bd["sign"] = -bd["sign"]
        page = draw_page(arm, flipped, pages[0].configurations)
        check_arrows(arm, flipped, page)
        for a, b in zip(pages[0].arrows, page.arrows):
            assert np.sign(_area(a.points)) == -np.sign(_area(b.points)) or \
                np.dot(a.points[-1] - a.points[0], b.points[-1] - b.points[0]) < 0
        total += n
    assert total >= 20


def test_wolf_every_configuration_is_drawn(wolf):
    arm, rm, tmp, out = wolf
    n = len(rm["configurations"])
    assert n > 100
    files = {p.name for p in tmp.glob("wolf*.png")}
    pages = -(-n // 6)
    assert files == {"wolf.png"} | {f"wolf-p{k:02d}.png" for k in range(1, pages + 1)}
    assert f"all {n} on one contact sheet" in out and f"{pages} pages" in out
    sheet = cv2.imread(str(tmp / "wolf.png"))
    again = contact_sheet(arm, rm)
    assert sheet.shape == again.image.shape
    thumbs = [t for t in again.texts if t.kind == "thumb"]
    assert [t.panel for t in thumbs] == list(range(n))
    for k, (x0, y0, x1, y1) in enumerate(again.panels):                # each tile shows its bones in colour
        tile = sheet[y0:y1, x0:x1].astype(int)
        coloured = (np.abs(tile[..., 0] - tile[..., 2]) > 60).sum()
        assert coloured > 5, (k, rm["configurations"][k]["phrase"])
    for k in range(1, pages + 1):                                     # full pages of labelled panels
        img = cv2.imread(str(tmp / f"wolf-p{k:02d}.png"))
        assert img is not None and img.shape[0] > 400 and img.shape[1] >= 3 * 480 if k < pages else True


def test_png_to_a_directory_is_a_clear_error(tmp_path, capsys):
    assert main(["map", os.path.join(EX, "drone.json"), "--png", str(tmp_path)]) == 2
    assert capsys.readouterr().err.startswith("waldo: ")
