"""Corners aligned to the tag's whole pattern: better rotations than the detector's own corners on rendered
frames (against the renderer's ground truth), refused where they cannot be trusted, and what the tracker uses."""
from dataclasses import replace

import cv2
import numpy as np
import pytest

from waldo.capture.rgbd.frames import Intrinsics, RGBDFrame
from waldo.capture.tags import PropTracker, layout_from_dict, make_detector
from waldo.capture.tags.detect import gray
from waldo.capture.tags.refine import refine_corners
from waldo.render.layout import layout_dict
from waldo.render.random_scene import random_scene
from waldo.render.renderer import SceneRenderer
from waldo.render.scene import scene_from_dict

INTR = Intrinsics(525.0, 525.0, 319.5, 239.5, 640, 480)
K = INTR.matrix()


def _rot_err(R, gt):
    return np.degrees(np.arccos(np.clip((np.trace(R.T @ gt[:3, :3]) - 1) / 2, -1, 1)))


def _best_ippe(corners, size, gt_tag):
    """Rotation error (deg) of the better of the two IPPE poses, computed here with OpenCV."""
    s = size / 2
    obj = np.array([[-s, s, 0], [s, s, 0], [s, -s, 0], [-s, -s, 0]], float)
    n, rv, _, _ = cv2.solvePnPGeneric(obj, corners, K, None, flags=cv2.SOLVEPNP_IPPE_SQUARE)
    return min(_rot_err(cv2.Rodrigues(r)[0], gt_tag) for r in rv[:n])


@pytest.fixture(scope="module")
def views():
    rng = np.random.default_rng(77)
    out = []
    for i in range(8):
        sc = scene_from_dict(random_scene(rng, float(rng.uniform(0.8, 1.4)), float(rng.uniform(0, 50)),
                                          seed=1400 + i))
        with SceneRenderer(sc) as r:
            f = r.frame(0)
        out.append((sc, f))
    return out


def test_refined_corners_give_better_rotations_than_the_detectors(views):
    det = make_detector("pupil")
    before, after = [], []
    for sc, f in views:
        lay = layout_from_dict(layout_dict(sc))
        tag = lay["large1"].tags[0]
        gt_tag = np.array(f.truth["bricks"]["large1"]["tags"]["0"]["T_cam_tag"])
        g = gray(f.color)
        d = next((d for d in det.detect(g) if d.id == tag.id), None)
        if d is None:
            continue
        r = refine_corners(g, d)
        assert np.max(np.linalg.norm(r.corners - d.corners, axis=1)) <= 1.5
        before.append(_best_ippe(d.corners, tag.size, gt_tag))
        after.append(_best_ippe(r.corners, tag.size, gt_tag))
    assert len(before) >= 6
    assert np.median(after) < np.median(before)
    assert np.max(after) < np.max(before)


def test_untrustworthy_refinements_keep_the_detectors_corners(views):
    sc, f = views[0]
    g = gray(f.color)
    d = make_detector("pupil").detect(g)[0]
    moved = replace(d, corners=d.corners + 4.0)             # converges back: a move beyond 1.5 px is refused
    assert refine_corners(g, moved) is moved
    noise = np.random.default_rng(0).integers(0, 256, g.shape, dtype=np.uint8)
    assert refine_corners(noise, d) is d                    # no tag there: the correlation stays low
    cut = np.ascontiguousarray(g[:, : int(d.corners[:, 0].max()) + 1])
    assert refine_corners(cut, d) is d                      # the tag's white margin is outside the image


def test_the_tracker_takes_its_rotation_from_the_refined_corners(views):
    det = make_detector("pupil")
    for sc, f in views[:3]:
        lay = layout_from_dict(layout_dict(sc))
        fr = RGBDFrame(f.color, f.depth, 0.0, 0, INTR)
        dets = det.detect(fr.color)
        res = PropTracker(lay).track(fr, detections=dets)["large1"]
        assert res.status == "tracked"
        tag = lay["large1"].tags[0]
        c = refine_corners(gray(fr.color), dets[0]).corners
        s = tag.size / 2
        obj = np.array([[-s, s, 0], [s, s, 0], [s, -s, 0], [-s, -s, 0]], float)
        n, rv, _, _ = cv2.solvePnPGeneric(obj, c, K, None, flags=cv2.SOLVEPNP_IPPE_SQUARE)
        R_tag = res.T_cam_brick[:3, :3] @ tag.T_brick_tag[:3, :3]
        assert min(np.abs(cv2.Rodrigues(r)[0] - R_tag).max() for r in rv[:n]) < 1e-9
