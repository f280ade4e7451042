"""Assembly pictures, the booklet, and tag-pose checks on rendered RGB-D scenes (EGL offscreen, no GPU needed).

Facts used, none from the code under test: where a brick's ground-truth pose
projects (its catalogue boxes at the plan's rest pose, projected here with
OpenCV), the HTML the booklet holds (parsed with the standard library), and
scenes rendered from a *changed* prop model (a brick mounted turned or moved)
tracked by the real tag tracker, with the renderer's own ground truth.
"""
import json
import re
import time
from html.parser import HTMLParser
from pathlib import Path

import cv2
import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from waldo.assist.assembly import make_plan
from waldo.assist.assembly.booklet import write_booklet
from waldo.assist.assembly.verify import check_poses
from waldo.assist.cli import main
from waldo.assist.registration.synthetic import SyntheticProp, TagPlan, prop_scene, viewing_pose
from waldo.capture.rgbd.frames import Intrinsics, RGBDFrame
from waldo.capture.tags import PropTracker, layout_from_dict
from waldo.render.bricks import brick_type
from waldo.render.instructions import InstructionRenderer, overlay_step
from waldo.render.layout import layout_dict
from waldo.render.output import render_to_folder
from waldo.render.renderer import SceneRenderer
from waldo.render.scene import scene_from_dict

ROOT = Path(__file__).resolve().parents[1]
INTR = Intrinsics(525.0, 525.0, 319.5, 239.5, 640, 480)
TAGS = TagPlan(large_faces=1, medium_faces=1, studs=5, back_first=())
ANGLES = {"medium1": 6.0, "large2": -10.0, "large3": 15.0, "large1": 40.0}   # joints off zero: allowed


@pytest.fixture(scope="module")
def lamp(tmp_path_factory):
    path = tmp_path_factory.mktemp("asm") / "lamp.rigmap.json"
    assert main(["map", str(ROOT / "examples" / "lamp.json"), "-o", str(path)]) == 0
    rm = json.loads(path.read_text())
    return path, make_plan(rm)


def _bt(step):
    s = step["shape"]
    return brick_type(s["type"], length=s.get("length"), size=s.get("size"))


def _hull_mask(step, T_cam_brick, K, shape):
    """Silhouette of the brick's boxes at ``T_cam_brick``, projected with OpenCV."""
    mask = np.zeros(shape, np.uint8)
    signs = np.array([[x, y, z] for x in (-1, 1) for y in (-1, 1) for z in (-1, 1)], float)
    rv, _ = cv2.Rodrigues(T_cam_brick[:3, :3])
    for p in _bt(step).parts:
        px, _ = cv2.projectPoints(np.asarray(p.center) + signs * np.asarray(p.size) / 2, rv, T_cam_brick[:3, 3], K, None)
        cv2.fillConvexPoly(mask, cv2.convexHull(px.reshape(-1, 2).astype(np.float32)).astype(np.int32), 1)
    return mask.astype(bool)


def _amber(img):
    r, g, b = (img[..., i].astype(float) for i in range(3))
    return (r > 80) & (b < 0.2 * r) & (np.abs(g / np.maximum(r, 1) - 0.72) < 0.1)


def test_step_pictures_highlight_the_new_brick_where_its_pose_projects(lamp):
    _, plan = lamp
    mounted = [s for s in plan["steps"] if s["T_prop_brick"] is not None]
    with InstructionRenderer(plan) as r:
        K, T = r.K, r.T_cam_prop
        hulls = {s["index"]: _hull_mask(s, T @ np.array(s["T_prop_brick"]), K, (480, 640)) for s in mounted}
        t0 = time.perf_counter()
        images = {s["index"]: r.step_image(s["index"], annotate=False) for s in mounted}
        ms = 1000 * (time.perf_counter() - t0) / len(mounted)
        annotated = r.step_image(mounted[-1]["index"])
    print(f"\n{ms:.0f} ms per step picture (640x480, 2x supersampling)")
    for s in mounted:
        k = s["index"]
        img = images[k]
        assert img.shape == (480, 640, 3) and img.std() > 10
        amber, hull = _amber(img), hulls[k]
        near = cv2.dilate(hull.astype(np.uint8), np.ones((5, 5), np.uint8)).astype(bool)
        assert amber.sum() > 300, k
        assert (amber & near).sum() / amber.sum() > 0.98, k              # the highlight is that brick, nowhere else
        assert (amber & hull).sum() / hull.sum() > 0.3, k                # and much of that brick is highlighted
        earlier = np.any([hulls[j] for j in hulls if j <= k], axis=0)
        for j in hulls:                                                  # later bricks are not drawn yet
            if j > k:
                free = hulls[j] & ~earlier
                if free.sum() > 50:
                    px = img[free].astype(int)
                    assert np.mean((px.min(1) > 170) & (px.max(1) - px.min(1) < 25)) > 0.95, (k, j)
    assert (annotated != images[mounted[-1]["index"]]).any(axis=2)[:30].sum() > 100    # the title band


class _Images(HTMLParser):
    def __init__(self):
        super().__init__()
        self.src = []

    def handle_starttag(self, tag, attrs):
        if tag == "img":
            self.src.append(dict(attrs)["src"])


def test_booklet_references_every_picture_by_a_relative_path(lamp, tmp_path):
    _, plan = lamp
    res = write_booklet(plan, tmp_path / "b")
    page = (tmp_path / "b" / "index.html").read_text(encoding="utf-8")
    p = _Images()
    p.feed(page)
    pngs = sorted(f.name for f in (tmp_path / "b").glob("*.png"))
    assert sorted(p.src) == pngs and len(pngs) == len(plan["steps"]) + 1
    for src in p.src:
        assert "/" not in src and ":" not in src
        img = cv2.imread(str(tmp_path / "b" / src))
        assert img is not None and img.shape == (480, 640, 3)
    for s in plan["steps"]:
        assert f"step_{s['index']:02d}.png" in p.src
    assert "<script" not in page and "http" not in page
    assert res["ms_per_image"] > 0


def _synthetic(plan, change=None, drop=()):
    """The plan's prop as test equipment; ``change`` {brick: 4x4} mounts a brick off the plan."""
    doc = json.loads(json.dumps(plan["prop"]))
    split = lambda i: (i.rstrip("0123456789"), int(i[len(i.rstrip("0123456789")):]))   # noqa: E731
    doc["bricks"] = sorted((b for b in doc["bricks"] if b["id"] not in drop), key=lambda b: split(b["id"]))
    for b in doc["bricks"]:                  # sorted per type: the scene's brick ids are the plan's
        if change and b["id"] in change:
            b["T_parent_brick"] = (np.array(b["T_parent_brick"]) @ change[b["id"]]).tolist()
    steps = [s for s in plan["steps"] if s["brick"] and s["brick"] not in drop]
    return SyntheticProp(doc, {s["brick"]: (s["type"], s["shape"].get("size")) for s in steps},
                         {s["brick"]: np.array(s["T_prop_brick"]) for s in steps}, 1.0)


def _scene(prop, seed=5):
    T_cam_prop = viewing_pose(prop, 0.45, 15, np.random.default_rng(seed))
    doc, _ = prop_scene(prop, T_cam_prop, ANGLES, seed=seed, plan=TAGS)
    sc = scene_from_dict(doc)
    with SceneRenderer(sc) as r:
        f = r.frame(0)
    # as `waldo assemble --check --frames` tracks (depth refines rotation too at arm's length)
    res = PropTracker(layout_from_dict(layout_dict(sc)), fuse_depth="rotate").track(RGBDFrame(f.color, f.depth, 0.0, 0, INTR))
    return sc, f, res


def _T(rot_axis, deg, t=(0, 0, 0)):
    T = np.eye(4)
    T[:3, :3] = Rotation.from_euler(rot_axis, deg, degrees=True).as_matrix()
    T[:3, 3] = t
    return T


TURNED = {"large1": _T("z", 25), "ultrasonic1": _T("x", 30, (0, 0.015, 0))}


def test_tag_poses_pass_in_place_whatever_the_joint_angles_and_name_turned_bricks(lamp):
    _, plan = lamp
    _, f, res = _scene(_synthetic(plan))
    checks = check_poses(plan, res)
    seen = [c for c in checks if c.status != "unseen" and plan["steps"][c.index - 1]["parent"]]
    assert len(seen) >= 4 and all(c.status == "ok" for c in seen), [(c.brick, c.problems) for c in checks]
    for c in seen:
        if c.twist_deg is not None:
            assert abs(c.twist_deg - ANGLES[c.brick]) < 3.0                # the joint angle, measured, is no fault
    _, f, res = _scene(_synthetic(plan, TURNED))
    checks = {c.brick: c for c in check_poses(plan, res)}
    truth = f.truth["bricks"]
    Tp = np.linalg.inv(np.array(truth["large3"]["T_cam_brick"])) @ np.array(truth["large1"]["T_cam_brick"])
    assert checks["large1"].status == "off" and abs(checks["large1"].rotation_deg - 25) < 3
    assert checks["large1"].problems == ["large1 is tilted off its axis by 25° on large3: turn it so that its output "
                                         "hub faces the way large3's front face does"]
    assert np.allclose(Tp[:3, 0], [0.906, 0.423, 0.0], atol=0.01)          # it really was turned 25° about z
    u = checks["ultrasonic1"]
    assert u.status == "off" and abs(u.rotation_deg - 30) < 3 and abs(u.position_mm - 15) < 3
    assert u.problems[0].startswith(f"ultrasonic1 is turned from the plan by {u.rotation_deg:.0f}° on box1: turn it "
                                    "so that its eyes face the way box1's bottom face does")
    assert u.problems[1].startswith("ultrasonic1 sits 15 mm from its place on box1: move it 15 mm towards box1's")
    others = [c for b, c in checks.items() if b not in TURNED and c.status != "unseen"]
    assert others and all(c.status == "ok" for c in others)


def test_overlay_outlines_the_next_brick_on_its_tracked_parent(lamp):
    _, plan = lamp
    step = next(s for s in plan["steps"] if s["brick"] == "ultrasonic1")
    sc, f, res = _scene(_synthetic(plan, drop=("ultrasonic1",)))
    assert res["box1"].status == "tracked"
    K = sc.K()
    out = overlay_step(f.color, K, res["box1"].T_cam_brick, step)
    drawn = (out != f.color).any(axis=2)
    T_truth = np.array(f.truth["bricks"]["box1"]["T_cam_brick"]) @ np.array(step["mount"]["T_parent_brick"])
    signs = np.array([[x, y, z] for x in (-1, 1) for y in (-1, 1) for z in (-1, 1)], float)
    ys, xs = np.nonzero(drawn)
    for p in _bt(step).parts:
        P = (np.asarray(p.center) + signs * np.asarray(p.size) / 2) @ T_truth[:3, :3].T + T_truth[:3, 3]
        px, _ = cv2.projectPoints(P, np.zeros(3), np.zeros(3), K, None)
        for u, v in px.reshape(-1, 2):
            assert np.min(np.hypot(xs - u, ys - v)) < 3.0               # every corner of the outline is there
    assert (f.color == overlay_step(f.color, K, res["box1"].T_cam_brick, plan["steps"][0])).all()   # the root: none


def test_cli_check_with_frames(lamp, tmp_path, capsys):
    path, plan = lamp
    for name, change in (("good", None), ("turned", TURNED)):
        prop = _synthetic(plan, change)
        doc, _ = prop_scene(prop, viewing_pose(prop, 0.45, 15, np.random.default_rng(5)), ANGLES, seed=5, plan=TAGS)
        sc = scene_from_dict(doc)
        with SceneRenderer(sc) as r:
            render_to_folder(sc, r, tmp_path / name)
    assert main(["assemble", str(path), "--check", "--no-ports", "--frames", str(tmp_path / "good"), "--step", "2"]) == 0
    assert "built as planned (2 steps checked)" in capsys.readouterr().out
    assert main(["assemble", str(path), "--check", "--no-ports", "--frames", str(tmp_path / "turned")]) == 2
    out = capsys.readouterr().out
    assert "FIX large1 is tilted off its axis by 25° on large3" in out
    assert re.search(r"FIX ultrasonic1 is turned from the plan by (2[89]|3[01])° on box1", out)     # 30° within 2°
