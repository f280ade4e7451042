"""Depth fusion under the sensor's correlated depth noise: the corners' rotation is kept, depth fixes the
range, what stands in front of a tag is dropped; a hidden brick costs one band of the frame per frame."""
import cv2
import numpy as np
import pytest

from waldo.capture.rgbd.frames import Intrinsics, RGBDFrame
from waldo.capture.tags import PropTracker, layout_from_dict, make_detector
from waldo.render.layout import layout_dict
from waldo.render.random_scene import random_scene
from waldo.render.renderer import SceneRenderer
from waldo.render.scene import scene_from_dict

INTR = Intrinsics(525.0, 525.0, 319.5, 239.5, 640, 480)
K = INTR.matrix()


def _rot_err(A, B):
    return np.degrees(np.arccos(np.clip((np.trace(A[:3, :3].T @ B[:3, :3]) - 1) / 2, -1, 1)))


@pytest.fixture(scope="module")
def views():
    rng = np.random.default_rng(41)
    out = []
    for i, (d, tilt) in enumerate([(0.6, 15.0), (0.9, 35.0), (1.2, 5.0), (1.4, 45.0)]):
        sc = scene_from_dict(random_scene(rng, d, tilt, seed=300 + i))
        with SceneRenderer(sc) as r:
            f = r.frame(0)
        out.append((sc, f, RGBDFrame(f.color, f.depth, 0.0, 0, INTR)))
    return out


def test_rotation_is_one_of_the_corners_own_poses_and_range_comes_from_depth(views):
    det = make_detector("pupil")
    s = 0.0448 / 2
    obj = np.array([[-s, s, 0], [s, s, 0], [s, -s, 0], [-s, -s, 0]])
    for sc, f, fr in views:
        lay = layout_from_dict(layout_dict(sc))
        dets = det.detect(fr.color)
        res = PropTracker(lay, refine=False).track(fr, detections=dets)["large1"]
        assert res.status == "tracked"
        # the two IPPE poses of the tag's corners, computed here with OpenCV
        n, rv, tv, _ = cv2.solvePnPGeneric(obj, dets[0].corners, K, None, flags=cv2.SOLVEPNP_IPPE_SQUARE)
        R_tag = res.T_cam_brick[:3, :3] @ lay["large1"].tags[0].T_brick_tag[:3, :3]
        assert min(np.abs(cv2.Rodrigues(r)[0] - R_tag).max() for r in rv[:n]) < 1e-9
        gt = np.array(f.truth["bricks"]["large1"]["T_cam_brick"])
        gt_tag = np.array(f.truth["bricks"]["large1"]["tags"]["0"]["T_cam_tag"])
        errs = sorted(_rot_err(np.pad(cv2.Rodrigues(r)[0], (0, 1)), gt_tag) for r in rv[:n])
        got = _rot_err(res.T_cam_brick, gt)
        if len(errs) == 2 and errs[1] - errs[0] > 8.0:      # clearly different: depth must pick the right one
            assert got == pytest.approx(errs[0], abs=1e-6)
        # range: depth makes it better than the corners alone (the better IPPE pose's translation)
        t_corners = min((tv[i].ravel() for i in range(n)), key=lambda t: abs(t[2] - res.T_cam_brick[2, 3]))
        T_tag = res.T_cam_brick @ lay["large1"].tags[0].T_brick_tag
        assert abs(T_tag[2, 3] - gt_tag[2, 3]) < max(0.002, abs(t_corners[2] - gt_tag[2, 3]))


def test_something_in_front_of_the_tag_does_not_pull_the_position(views):
    for sc, f, fr in views[:3]:
        lay = layout_from_dict(layout_dict(sc))
        gt = np.array(f.truth["bricks"]["large1"]["T_cam_brick"])
        c = np.asarray(f.truth["bricks"]["large1"]["tags"]["0"]["corners_px"])
        mask = np.zeros(fr.depth.shape, np.uint8)
        strip = np.array([c[0], c[1], c[1] + 0.15 * (c[2] - c[1]), c[0] + 0.15 * (c[3] - c[0])])
        cv2.fillConvexPoly(mask, np.round(strip * 16).astype(np.int32), 1, shift=4)
        depth = fr.depth.copy()
        on = (mask > 0) & (depth > 0)
        depth[on] -= 80                                  # 8 cm nearer: a finger, a cable
        bad = RGBDFrame(fr.color, depth, 0.0, 0, INTR)
        clean = PropTracker(lay).track(fr)["large1"]
        hit = PropTracker(lay).track(bad)["large1"]
        assert hit.status == "tracked" and hit.info["depth_kept"] < 0.95
        assert np.linalg.norm(hit.T_cam_brick[:3, 3] - clean.T_cam_brick[:3, 3]) < 0.001
        assert np.linalg.norm(hit.T_cam_brick[:3, 3] - gt[:3, 3]) < 0.004


def test_hidden_brick_is_searched_one_band_per_frame():
    rng = np.random.default_rng(43)
    doc = random_scene(rng, 0.8, 10.0, seed=7, lateral_m=0.0)
    other = random_scene(rng, 0.8, 10.0, seed=7, brick={"type": "large", "mounts": [{"face": "left",
                         "studs": [7, 7]}], "tags": [{"id": 1, "face": "left", "size": 0.0448}]})["bricks"][0]
    other["position"] = [0.15, 0.0, -3.0]               # behind the camera: out of view for the whole take
    doc["bricks"].append(other)
    doc["frames"] = 6
    sc = scene_from_dict(doc)
    with SceneRenderer(sc) as r:
        frames = [RGBDFrame(f.color, f.depth, f.timestamp, k, INTR) for k, f in ((k, r.frame(k)) for k in range(6))]
    tr = PropTracker(layout_from_dict(layout_dict(sc)))
    passes = []
    for fr in frames:
        res = tr.track(fr)
        assert res["large1"].status == "tracked" and res["large2"].status == "lost"
        passes.append(tr.search.last["passes"])
    assert "full" in passes[0] and "coarse" in passes[0]            # the first frame looks everywhere
    for p in passes[1:]:                  # then its region of interest + one band, never a whole-frame pass
        assert p[0] == "roi" and [q for q in p if not q.startswith("roi")] == [p[-1]] and p[-1].startswith("band")


def test_the_fast_median_is_numpys_bit_for_bit():
    from waldo.capture.tags.depthfit import _median
    rng = np.random.default_rng(3)
    for n in list(range(1, 70)) + [128, 301]:
        x = rng.normal(size=n) * rng.uniform(1e-4, 5.0)
        assert _median(x) == float(np.median(x))


def test_the_fast_column_median_is_numpys_bit_for_bit():
    from waldo.capture.tags.depthfit import _median_columns
    rng = np.random.default_rng(4)
    for n in list(range(1, 40)) + [64, 129]:
        a = rng.normal(size=(n, 3)) * rng.uniform(1e-4, 5.0)
        a[rng.integers(0, n, n // 3), 1] = 0.25                   # ties
        assert _median_columns(a) == [float(x) for x in np.median(a, axis=0)]
