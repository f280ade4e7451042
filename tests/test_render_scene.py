"""Rendered scenes against independent geometry: OpenCV projection, ray casting, third-party detectors."""

import cv2
import numpy as np
import pytest

from waldo.render.bricks import STUD, brick_type
from waldo.render.renderer import SceneRenderer
from waldo.render.scene import SceneError, scene_from_dict

K = np.array([[525.0, 0, 319.5], [0, 525.0, 239.5], [0, 0, 1]])


def _doc(**over):
    doc = {"format": "waldo-scene", "version": 1, "seed": 3,
           "camera": {"position": [0, 0, 0], "rotation_deg": [0, 0, 0]},
           "bricks": [{"type": "large", "position": [0.0, 0.0, 0.8], "rotation_deg": [90, 0, 0],
                       "mounts": [{"face": "left", "studs": [7, 7]}],
                       "tags": [{"id": 17, "face": "left", "size": 0.0448}]}],
           "noise": False}
    doc.update(over)
    return doc


@pytest.fixture(scope="module")
def clean():
    sc = scene_from_dict(_doc())
    with SceneRenderer(sc) as r:
        return sc, r.frame(0)


def test_tag_corners_match_opencv_projection_and_both_detectors(clean):
    sc, f = clean
    gt = np.array(f.truth["bricks"]["large1"]["tags"]["17"]["corners_px"])
    # independent: project the tag corners ourselves from the pose in the scene
    T = np.array(f.truth["bricks"]["large1"]["tags"]["17"]["T_cam_tag"])
    s = 0.0448 / 2
    obj = np.array([[-s, s, 0], [s, s, 0], [s, -s, 0], [-s, -s, 0]])
    mine, _ = cv2.projectPoints(obj @ T[:3, :3].T + T[:3, 3], np.zeros(3), np.zeros(3), K, None)
    assert np.allclose(mine.reshape(4, 2), gt, atol=1e-6)
    from waldo.capture.tags._pupil_params import new_detector     # pupil-apriltags' Detector, safe to drop
    g = cv2.cvtColor(f.color, cv2.COLOR_RGB2GRAY)
    d = new_detector(families="tag36h11", nthreads=1).detect(g)
    assert [x.tag_id for x in d] == [17]
    # pupil: pixel-corner origin (+0.5) and order [1, 0, 3, 2] (platform notes §4)
    assert np.abs(d[0].corners[[1, 0, 3, 2]] - 0.5 - gt).max() < 0.35
    det = cv2.aruco.ArucoDetector(cv2.aruco.getPredefinedDictionary(cv2.aruco.DICT_APRILTAG_36h11))
    corners, ids, _ = det.detectMarkers(g)
    assert ids.ravel().tolist() == [17]
    assert np.abs(corners[0].reshape(4, 2) - gt).max() < 1.0


def test_depth_is_metric_and_matches_ray_plane_intersection(clean):
    sc, f = clean
    T = np.array(f.truth["bricks"]["large1"]["tags"]["17"]["T_cam_tag"])
    n, p = T[:3, 2], T[:3, 3]
    for u, v in [(319, 239), (310, 245), (330, 232)]:
        ray = np.array([(u - 319.5) / 525.0, (v - 239.5) / 525.0, 1.0])
        z = (n @ p) / (n @ ray)
        assert abs(f.depth[v, u] / 1000.0 - z) <= 0.0006
    # nothing behind the brick: invalid (0) there
    assert f.depth[5, 5] == 0


def test_large_motor_silhouette_has_the_catalogue_size_in_studs():
    # large motor seen from the side at 0.8 m: 10 studs body + 3 studs hub = 104 mm long
    sc = scene_from_dict(_doc(bricks=[{"type": "large", "position": [0, 0, 0.8], "rotation_deg": [90, 0, 0]}]))
    with SceneRenderer(sc) as r:
        f = r.frame(0)
    cols = np.nonzero((f.depth > 0).any(axis=0))[0]
    width_px = cols.max() - cols.min() + 1
    # the side face is nearest; the far face (24 mm deeper) is hidden behind it
    expect = 13 * STUD * 525.0 / (0.8 - 1.5 * STUD)
    assert abs(width_px - expect) <= 2.0


def test_ground_truth_poses_follow_the_motion_and_are_rigid():
    doc = _doc(frames=3, fps=10.0)
    doc["bricks"][0]["motion"] = {"velocity": [0.1, 0.0, 0.0], "angular_velocity_deg": [0, 0, 30]}
    sc = scene_from_dict(doc)
    with SceneRenderer(sc) as r:
        fr = [r.frame(k) for k in range(3)]
    T0 = np.array(fr[0].truth["bricks"]["large1"]["T_cam_brick"])
    T2 = np.array(fr[2].truth["bricks"]["large1"]["T_cam_brick"])
    assert np.allclose(T2[:3, 3] - T0[:3, 3], [0.02, 0, 0], atol=1e-9)      # 0.1 m/s for 0.2 s
    ang = np.degrees(np.arccos((np.trace(T0[:3, :3].T @ T2[:3, :3]) - 1) / 2))
    assert ang == pytest.approx(6.0, abs=1e-6)                              # 30 deg/s for 0.2 s
    Ttag = np.array(fr[2].truth["bricks"]["large1"]["tags"]["17"]["T_cam_tag"])
    R = Ttag[:3, :3]
    assert np.allclose(R.T @ R, np.eye(3), atol=1e-9) and np.linalg.det(R) == pytest.approx(1.0)


def test_occluder_hides_tag_in_truth():
    doc = _doc()
    doc["bricks"].append({"type": "box", "size": [0.1, 0.1, 0.01], "position": [0, 0, 0.6]})
    sc = scene_from_dict(doc)
    with SceneRenderer(sc) as r:
        f = r.frame(0)
    assert f.truth["bricks"]["large1"]["tags"]["17"]["visible_fraction"] == 0.0
    assert f.truth["bricks"]["box1"]["visible_px"] > 1000


@pytest.mark.parametrize("patch, words", [
    ({"bricks": []}, "non-empty 'bricks'"),
    ({"bricks": [{"type": "dragon"}]}, "unknown brick type"),
    ({"bricks": [{"type": "gyro", "tags": [{"id": 1, "face": "left", "size": 0.05}]}]}, "does not fit"),
    ({"bricks": [{"type": "gyro", "tags": [{"id": 1, "face": "nose", "size": 0.01}]}]}, "no face"),
    ({"bricks": [{"type": "gyro", "tags": [{"id": 900, "face": "left", "size": 0.01}]}]}, "0 to 586"),
    ({"format": "something"}, "not a Waldo scene"),
    ({"frames": 0}, "'frames'"),
])
def test_bad_scenes_give_one_clear_error(patch, words):
    with pytest.raises(SceneError, match=words):
        scene_from_dict(_doc(**patch))


def test_duplicate_tag_ids_rejected():
    doc = _doc()
    doc["bricks"].append({"type": "medium", "position": [0.1, 0, 1], "mounts": [{"face": "left", "studs": [6, 5]}],
                          "tags": [{"id": 17, "face": "left", "size": 0.03}]})
    with pytest.raises(SceneError, match="used twice"):
        scene_from_dict(doc)


def test_catalogue_dimensions_are_on_the_stud_grid():
    bt = brick_type("large")
    assert bt.parts[0].size == pytest.approx((10 * 0.008, 3 * 0.008, 5 * 0.008))
    beam = brick_type("beam", length=15)
    assert beam.parts[0].size[0] == pytest.approx(0.120)
