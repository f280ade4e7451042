"""Prop tracking on rendered scenes with ground truth (Kinect v1 depth noise on)."""
import cv2
import numpy as np
import pytest

from waldo.capture.rgbd.frames import Intrinsics, RGBDFrame
from waldo.capture.tags import PropTracker, layout_from_dict, make_detector
from waldo.capture.tags.smooth import PoseSmoother
from waldo.render.layout import layout_dict
from waldo.render.random_scene import random_scene
from waldo.render.renderer import SceneRenderer
from waldo.render.scene import scene_from_dict

INTR = Intrinsics(525.0, 525.0, 319.5, 239.5, 640, 480)


def _rot_err(A, B):
    return np.degrees(np.arccos(np.clip((np.trace(A[:3, :3].T @ B[:3, :3]) - 1) / 2, -1, 1)))


def _render(doc, k=0):
    sc = scene_from_dict(doc)
    with SceneRenderer(sc) as r:
        f = r.frame(k)
    return sc, f, RGBDFrame(f.color, f.depth, f.timestamp, f.index, INTR)


@pytest.fixture(scope="module")
def sweep():
    """20 single-brick frames, 0.5-1.5 m, tilt 0-60 deg, noisy colour and depth."""
    rng = np.random.default_rng(11)
    out = []
    for i in range(20):
        d = 0.5 + 0.25 * (i % 5)
        tilt = float(rng.uniform(0, 60))
        sc, f, fr = _render(random_scene(rng, d, tilt, seed=100 + i))
        out.append((d, tilt, sc, f, fr))
    return out


def test_pose_error_median_within_2mm_and_1deg(sweep):
    et, er, lost = [], [], 0
    for d, tilt, sc, f, fr in sweep:
        res = PropTracker(layout_from_dict(layout_dict(sc))).track(fr)["large1"]
        gt = np.array(f.truth["bricks"]["large1"]["T_cam_brick"])
        if res.status != "tracked":
            lost += 1
            continue
        et.append(1000 * np.linalg.norm(res.T_cam_brick[:3, 3] - gt[:3, 3]))
        er.append(_rot_err(res.T_cam_brick, gt))
    print(f"\ntracked {len(et)}/{len(sweep)}: t median {np.median(et):.2f} mm p90 {np.percentile(et, 90):.2f} mm; "
          f"R median {np.median(er):.2f} deg p90 {np.percentile(er, 90):.2f} deg")
    assert len(et) >= 0.8 * len(sweep)
    assert np.median(et) <= 2.0
    assert np.median(er) <= 1.0


def test_pose_flip_never_survives_depth_disambiguation(sweep):
    K = INTR.matrix()
    s = 0.0448 / 2
    obj = np.array([[-s, s, 0], [s, s, 0], [s, -s, 0], [-s, -s, 0]])
    distinguishable = survived = 0
    det = make_detector("pupil")
    for d, tilt, sc, f, fr in sweep:
        dets = det.detect(fr.color)
        if not dets:
            continue
        # the two IPPE poses of the single tag, computed here with OpenCV directly
        n, rv, tv, _ = cv2.solvePnPGeneric(obj, dets[0].corners, K, None, flags=cv2.SOLVEPNP_IPPE_SQUARE)
        gt_tag = np.array(f.truth["bricks"]["large1"]["tags"]["0"]["T_cam_tag"])
        errs = [np.degrees(np.arccos(np.clip((np.trace(cv2.Rodrigues(r)[0].T @ gt_tag[:3, :3]) - 1) / 2, -1, 1)))
                for r in rv[:n]]
        if n < 2 or abs(errs[0] - errs[1]) < 4.0:
            continue
        distinguishable += 1
        res = PropTracker(layout_from_dict(layout_dict(sc))).track(fr, detections=dets)["large1"]
        gt = np.array(f.truth["bricks"]["large1"]["T_cam_brick"])
        e = _rot_err(res.T_cam_brick, gt)
        if abs(e - max(errs)) < abs(e - min(errs)):
            survived += 1
    assert distinguishable >= 5
    assert survived == 0


def test_brick_with_no_visible_tag_is_lost_not_guessed():
    rng = np.random.default_rng(5)
    doc = random_scene(rng, 0.8, 10.0, seed=1, lateral_m=0.0)
    # a box between camera and tag, covering it but not the whole brick
    doc["bricks"].append({"type": "box", "size": [0.07, 0.07, 0.005], "position": [0.0, 0.0, 0.6]})
    sc, f, fr = _render(doc)
    assert f.truth["bricks"]["large1"]["tags"]["0"]["visible_fraction"] < 0.5
    res = PropTracker(layout_from_dict(layout_dict(sc))).track(fr)
    assert res["large1"].status == "lost" and res["large1"].T_cam_brick is None
    assert res["box1"].status == "lost"          # no tags at all


def test_bad_frames_report_every_brick_lost():
    rng = np.random.default_rng(6)
    sc, f, fr = _render(random_scene(rng, 0.8, 20.0, seed=2))
    tracker = PropTracker(layout_from_dict(layout_dict(sc)), smoother=PoseSmoother(alpha=0.5))
    assert tracker.track(fr)["large1"].status == "tracked"
    black = RGBDFrame(np.zeros_like(fr.color), np.zeros_like(fr.depth), 1.0, 1, INTR)
    r = tracker.track(black)["large1"]
    assert r.status == "lost" and r.T_cam_brick is None      # the smoother does not coast
    # a tag of someone else's brick is ignored
    other = layout_from_dict(layout_dict(scene_from_dict(random_scene(rng, 1.0, 0.0, brick={
        "type": "large", "mounts": [{"face": "left", "studs": [7, 7]}],
        "tags": [{"id": 9, "face": "left", "size": 0.0448}]}))))
    assert PropTracker(other).track(fr)["large1"].status == "lost"


def test_tag_bundle_on_two_faces_gives_one_accurate_pose():
    from waldo.render.bricks import add_mount, brick_type
    from waldo.render.random_scene import facing_rotation, rotation_to_quaternion_wxyz
    brick = {"type": "medium", "mounts": [{"face": "left", "studs": [6, 5]}, {"face": "back", "studs": [4, 4]}],
             "tags": [{"id": 5, "face": "left", "size": 0.032}, {"id": 6, "face": "back", "size": 0.0256}]}
    bt = add_mount(add_mount(brick_type("medium"), "left", (6, 5)), "back", (4, 4))
    rng = np.random.default_rng(8)
    ok = 0
    for i, (dist, turn) in enumerate([(0.55, -35.0), (0.7, -45.0), (0.6, -40.0)]):
        doc = random_scene(rng, dist, 0.0, brick=brick, seed=i)
        # left face towards the camera, then turned about the image's vertical so the back face shows too
        doc["bricks"][0]["quaternion_wxyz"] = rotation_to_quaternion_wxyz(facing_rotation(bt.faces["left"], turn, 90, 0))
        sc, f, fr = _render(doc)
        res = PropTracker(layout_from_dict(layout_dict(sc))).track(fr)["medium1"]
        gt = np.array(f.truth["bricks"]["medium1"]["T_cam_brick"])
        if res.status == "tracked" and len(res.tags) == 2:
            ok += 1
            assert 1000 * np.linalg.norm(res.T_cam_brick[:3, 3] - gt[:3, 3]) < 2.0
            assert _rot_err(res.T_cam_brick, gt) < 1.5
    assert ok >= 2


def test_smoother_latency_is_what_it_states():
    for alpha in (1.0, 0.5, 0.25):
        sm = PoseSmoother(alpha=alpha, fps=30.0, reset_m=1.0)
        v = 0.002                                   # m per frame along x
        for k in range(80):
            T = np.eye(4)
            T[0, 3] = v * k
            out = sm.update("b", T)
        lag_frames = (T[0, 3] - out[0, 3]) / v
        assert lag_frames == pytest.approx(sm.latency_frames, abs=1e-6)
        assert sm.latency_s == pytest.approx((1 - alpha) / alpha / 30.0)
    assert sm.update("b", None) is None
