"""Fast tag search (regions of interest, coarse-to-fine passes) and the Gauss-Newton depth fusion."""
import cv2
import numpy as np
import pytest

from waldo.capture.rgbd.frames import Intrinsics, RGBDFrame
from waldo.capture.tags import PropTracker, depthfit, layout_from_dict, make_detector
from waldo.capture.tags._pupil_params import layout_ok, new_detector, read_params, set_params
from waldo.capture.tags.pose import bundle_points, candidates
from waldo.capture.tags.search import TagSearch, merge_boxes
from waldo.render.layout import layout_dict
from waldo.render.random_scene import random_scene
from waldo.render.renderer import SceneRenderer
from waldo.render.scene import scene_from_dict

INTR = Intrinsics(525.0, 525.0, 319.5, 239.5, 640, 480)
K = INTR.matrix()


def _rot_err(A, B):
    return np.degrees(np.arccos(np.clip((np.trace(A[:3, :3].T @ B[:3, :3]) - 1) / 2, -1, 1)))


def _render(doc, frames=(0,)):
    sc = scene_from_dict(doc)
    out = []
    with SceneRenderer(sc) as r:
        for k in frames:
            f = r.frame(k)
            out.append((f, RGBDFrame(f.color, f.depth, f.timestamp, f.index, INTR)))
    return layout_from_dict(layout_dict(sc)), out


def test_pupil_struct_layout_is_the_librarys():
    d = new_detector(families="tag36h11", nthreads=1, quad_decimate=3.0, quad_sigma=0.4)   # pupil's class
    assert layout_ok(d)
    p = read_params(d)
    # the same fields through pupil-apriltags' own ctypes struct
    c = d.tag_detector_ptr.contents
    assert (p["nthreads"], p["quad_decimate"], p["quad_sigma"]) == (c.nthreads, c.quad_decimate, c.quad_sigma)
    assert p["quad_decimate"] == 3.0


def test_min_white_black_diff_reaches_the_c_library():
    rng = np.random.default_rng(21)
    _, [(f, _)] = _render(random_scene(rng, 0.6, 20.0, seed=3, noise=False, wall=False))
    assert [d.id for d in make_detector("pupil").detect(f.color)] == [0]
    blind = make_detector("pupil", min_white_black_diff=256)      # no tile has a grey range above 255
    assert blind.params_applied
    assert blind.detect(f.color) == []


def test_detection_in_a_box_has_full_image_corners():
    rng = np.random.default_rng(4)
    _, [(f, _)] = _render(random_scene(rng, 0.9, 30.0, seed=5))
    gt = np.array(f.truth["bricks"]["large1"]["tags"]["0"]["corners_px"])
    x0, y0 = np.floor(gt.min(0)).astype(int) - 20
    x1, y1 = np.ceil(gt.max(0)).astype(int) + 20
    det = make_detector("pupil")
    [d] = det.detect_boxes(f.color, [(x0, y0, x1, y1)])
    assert d.id == 0 and np.abs(d.corners - gt).max() < 0.4
    [full] = det.detect(f.color)
    assert np.abs(d.corners - full.corners).max() < 0.1
    assert det.detect_boxes(f.color, [(0, 0, 60, 60)]) == []       # a box away from the tag sees nothing


def test_merge_boxes_leaves_no_overlap_and_covers_every_input():
    rng = np.random.default_rng(0)
    lo = rng.integers(0, 500, (12, 2))
    boxes = [(int(a), int(b), int(a + w), int(b + h)) for (a, b), (w, h) in zip(lo, rng.integers(10, 120, (12, 2)))]
    out = merge_boxes(boxes)
    for i, a in enumerate(out):
        for b in out[i + 1:]:
            assert not (a[0] < b[2] and b[0] < a[2] and a[1] < b[3] and b[1] < a[3])
    for b in boxes:
        assert any(o[0] <= b[0] and o[1] <= b[1] and o[2] >= b[2] and o[3] >= b[3] for o in out)
    # joined only where that costs no pixels: never more pixels than the inputs, every input still whole
    cheap = merge_boxes(boxes, only_if_cheaper=True)
    assert len(out) <= len(cheap) <= len(boxes)
    area = sum((b[2] - b[0]) * (b[3] - b[1]) for b in cheap)
    assert area <= sum((b[2] - b[0]) * (b[3] - b[1]) for b in boxes)
    for b in boxes:
        assert any(o[0] <= b[0] and o[1] <= b[1] and o[2] >= b[2] and o[3] >= b[3] for o in cheap)


def test_streaming_uses_roi_only_and_matches_whole_frame_tracking():
    rng = np.random.default_rng(12)
    doc = random_scene(rng, 1.0, 35.0, seed=7)
    doc["bricks"][0]["motion"] = {"velocity": [0.3, -0.15, 0.1], "angular_velocity_deg": [20.0, 30.0, 0.0]}
    lay, frames = _render(doc, range(4))
    fast = PropTracker(lay)
    whole = PropTracker(lay, detector=make_detector("pupil", quad_decimate=1.0), fuse_method="scipy")
    for k, (f, fr) in enumerate(frames):
        a, b = fast.track(fr)["large1"], whole.track(fr)["large1"]
        assert a.status == b.status == "tracked"
        if k > 0:        # regions of interest only (this 23 px tag at full resolution in its region)
            assert fast.search.last["passes"][0] == "roi"
            assert all(p.startswith("roi") for p in fast.search.last["passes"])
        gt = np.array(f.truth["bricks"]["large1"]["T_cam_brick"])
        assert 1000 * np.linalg.norm(a.T_cam_brick[:3, 3] - gt[:3, 3]) < 2.0 and _rot_err(a.T_cam_brick, gt) < 2.0
        assert 1000 * np.linalg.norm(a.T_cam_brick[:3, 3] - b.T_cam_brick[:3, 3]) < 0.3
        if k > 0:                   # both from full-resolution corners (frame 0's came from the decimated pass)
            assert _rot_err(a.T_cam_brick, b.T_cam_brick) < 0.5


def test_every_tag_of_a_tracked_brick_is_found_in_the_stream_not_only_in_the_first_frame():
    """The lamp prop at arm's length (the assistant's scene): a 29 px tag on a textured background that the
    decimated pass and the default contrast floor both miss is found in every frame, as pupil-apriltags with a
    high contrast floor finds it on the whole frame; with both its tags the brick's rotation is the better."""
    import tempfile
    from pathlib import Path

    from assistant_fixtures import lamp_rigmap
    from waldo.assist.assembly import make_plan
    from waldo.assist.assistant.scenes import BuildScenes
    from waldo.assist.assistant.tracking import track
    plan = make_plan(lamp_rigmap(Path(tempfile.mkdtemp())))
    bs = BuildScenes(plan)
    lay, frames = _render(bs.doc(built=None, angles={"medium1": 12.0, "large2": -15.0, "large3": 30.0,
                                                      "large1": 35.0}), range(6))
    truth = frames[0][0].truth["bricks"]
    independent = set()
    for floor in (5, 60):
        d = new_detector(families="tag36h11", nthreads=1, quad_decimate=1.0)
        assert set_params(d, min_white_black_diff=floor)          # the struct read back: test above
        independent |= {int(r.tag_id) for r in d.detect(cv2.cvtColor(frames[0][0].color, cv2.COLOR_RGB2GRAY))}
    assert {4, 5} <= independent                                   # large2's two tags
    tr = PropTracker(lay)
    for k, (_f, fr) in enumerate(frames):
        dets, poses = track(tr, fr)
        assert independent <= {int(x.id) for x in dets}, (k, tr.search.last)
        if k:
            assert _rot_err(poses["large2"], np.array(truth["large2"]["T_cam_brick"])) < 0.8


def _stepped_doc(seed, velocity):
    rng = np.random.default_rng(seed)
    doc = random_scene(rng, 0.8, 20.0, seed=seed, lateral_m=0.0)
    doc["bricks"][0]["motion"] = {"velocity": list(velocity), "angular_velocity_deg": [0.0, 25.0, 0.0]}
    return doc


def test_a_moving_brick_is_searched_tightly_around_its_predicted_pose():
    """At 0.9 m/s across the view (~20 px a frame) the tracker carries the last frame's motion on (constant
    velocity, checked against the poses themselves) and finds the tag in the tight region around that
    prediction; when the motion reverses the tight region misses and the usual one finds the tag in the
    same frame, so the brick is never lost."""
    from waldo.capture.tags.search import tag_boxes
    lay, frames = _render(_stepped_doc(21, [0.9, 0.0, 0.0]), range(4))
    tr = PropTracker(lay)
    poses = []
    for k, (f, fr) in enumerate(frames):
        if k == 3:
            predicted, last = tr.predictions(1)
            step = poses[2] @ np.linalg.inv(poses[1])
            assert np.allclose(predicted["large1"], step @ poses[2]) and np.allclose(last["large1"], poses[2])
            (box, _, _), = tag_boxes(lay["large1"], predicted["large1"], K, fr.color.shape, 0.3, 12, with_px=True)
            cpx = np.asarray(f.truth["bricks"]["large1"]["tags"]["0"]["corners_px"])
            assert box[0] <= cpx[:, 0].min() and cpx[:, 0].max() < box[2]    # the true corners lie in it
        res = tr.track(fr)["large1"]
        assert res.status == "tracked", (k, tr.search.last)
        poses.append(res.T_cam_brick)
        if k >= 2:                                  # two sightings in a row: the tight region sufficed
            assert tr.search.last["passes"] == ["roi"]
            (x0, y0, x1, y1), = tr.search.last["roi_boxes"]
            cpx = np.asarray(f.truth["bricks"]["large1"]["tags"]["0"]["corners_px"])
            edge = np.ptp(cpx, axis=0).max()
            assert (x1 - x0) < edge * 1.6 + 2 * 12 + 4                         # tight: 0.3 x edge + 12 px a side
    # the brick comes back the way it came (frame 2's pose again): the prediction is two frames of motion
    # (~40 px) off and its tight region misses; the usual region around the last pose finds it
    fr = frames[2][1]
    res = tr.track(RGBDFrame(fr.color, fr.depth, frames[3][1].timestamp + 1 / 30, 4, INTR))["large1"]
    assert res.status == "tracked" and tr.search.last["passes"][:2] == ["roi", "roi-wide"]
    gt = np.array(frames[2][0].truth["bricks"]["large1"]["T_cam_brick"])
    assert 1000 * np.linalg.norm(res.T_cam_brick[:3, 3] - gt[:3, 3]) < 3.0


def test_a_stream_that_skips_frames_scales_the_predicted_motion_to_the_time_step():
    """The assistant tracks the newest frame and skips those it had no time for: after frames 0 and 1, frame 4
    comes three steps later, and the prediction (scaled by the timestamps) finds it in the tight region;
    carried on by one step it would be ~40 px off and need the usual region."""
    lay, frames = _render(_stepped_doc(21, [0.9, 0.0, 0.0]), (0, 1, 4))
    tr = PropTracker(lay)
    for f, fr in frames[:2]:
        assert tr.track(fr)["large1"].status == "tracked"
    f, fr = frames[2]
    predicted, _ = tr.predictions(1, fr.timestamp)
    gt = np.array(f.truth["bricks"]["large1"]["T_cam_brick"])
    assert 1000 * np.linalg.norm(predicted["large1"][:3, 3] - gt[:3, 3]) < 5.0      # 3 steps of 30 mm
    one_step, _ = tr.predictions(1)
    assert 1000 * np.linalg.norm(one_step["large1"][:3, 3] - gt[:3, 3]) > 50.0
    assert tr.track(fr)["large1"].status == "tracked" and tr.search.last["passes"] == ["roi"]


def test_lazy_depth_fields_are_the_depth_disagreements_of_the_winner_and_runner_up():
    rng = np.random.default_rng(8)
    lay, [(f, fr)] = _render(random_scene(rng, 0.7, 5.0, seed=3))
    res = PropTracker(lay).track(fr)["large1"]
    assert res.status == "tracked" and isinstance(res.depth_check, type(lambda: 0))     # not computed yet
    dets = make_detector("pupil", quad_decimate=1.0).detect(fr.color)
    obj, img, tags = bundle_points(lay["large1"], dets)
    samples = depthfit.tag_samples(tags, fr.depth, max_per_tag=64, even=True)
    direct = np.median(np.abs(np.concatenate([s.z - depthfit.predicted_depth(res.T_cam_brick, s.tag, s.uv, K)
                                              for s in samples])))
    assert abs(res.depth_disagreement_m - direct) < 1e-4         # the tracker refined its own corners
    assert res.depth_disagreement_m < 0.01 and res.flip_margin_m > 0.0
    assert res.depth_check == (res.depth_disagreement_m, res.flip_margin_m)            # computed once


def test_tag_hidden_after_being_tracked_is_lost_not_coasted():
    rng = np.random.default_rng(5)
    doc = random_scene(rng, 0.8, 10.0, seed=1, lateral_m=0.0)
    lay, [(_, seen)] = _render(doc)
    doc["bricks"].append({"type": "box", "size": [0.07, 0.07, 0.005], "position": [0.0, 0.0, 0.6]})
    _, [(f, hidden)] = _render(doc)
    assert f.truth["bricks"]["large1"]["tags"]["0"]["visible_fraction"] < 0.5
    tr = PropTracker(lay)
    assert tr.track(seen)["large1"].status == "tracked"
    res = tr.track(hidden)["large1"]
    assert res.status == "lost" and res.T_cam_brick is None
    assert tr.search.last["passes"][0] == "roi"                    # it looked where the tag was, found nothing


def test_far_tag_missed_by_decimated_search_is_found_at_full_resolution():
    rng = np.random.default_rng(30)
    coarse, fine = make_detector("pupil", quad_decimate=2.0), make_detector("pupil", quad_decimate=1.0)
    for seed in range(12):
        lay, [(f, fr)] = _render(random_scene(rng, 1.5, 50.0, seed=seed))
        if not coarse.detect(f.color) and fine.detect(f.color):
            break
    else:
        pytest.fail("no scene where quad_decimate=2 misses the tag and quad_decimate=1 finds it")
    gt = np.array(f.truth["bricks"]["large1"]["tags"]["0"]["corners_px"])
    search = TagSearch(contrast_wb=None)
    dets = search.find(fr.color, lay, {}, K)
    assert search.last["passes"] == ["coarse", "full"] and [d.id for d in dets] == [0]
    assert np.abs(dets[0].corners - gt).max() < 0.6
    # the high-contrast-floor pass finds this high-contrast tag without the whole-frame full-resolution pass
    search = TagSearch()
    dets = search.find(fr.color, lay, {}, K)
    assert search.last["passes"] == ["contrast"] and [d.id for d in dets] == [0]
    assert np.abs(dets[0].corners - gt).max() < 0.6
    # after the first frame, a missing brick is searched for one band per frame: full resolution through
    # the bands, then decimated through them again; together the bands cover every row, with overlap
    search = TagSearch(lost_bands=3, band_margin_px=40)
    blank = np.zeros_like(fr.color)
    runs = []
    for _ in range(7):
        search.find(blank, lay, {}, K)
        runs.append(search.last["passes"])
    assert runs[0] == ["contrast", "coarse", "full"]
    assert runs[1:] == [["band 0-200"], ["band 120-360"], ["band 280-480"],
                        ["band-coarse 0-200"], ["band-coarse 120-360"], ["band-coarse 280-480"]]
    # the far tag is found by its band at full resolution (the rows that hold it), at the same corners
    rows = gt[:, 1].min(), gt[:, 1].max()
    search = TagSearch(lost_bands=3, band_margin_px=40)
    search.find(blank, lay, {}, K)
    found = []
    for step in range(6):
        dets = search.find(fr.color, lay, {}, K)
        (x0, y0, x1, y1), fine = search.band(step, fr.color.shape)
        inside = y0 <= rows[0] and rows[1] < y1
        if dets:
            found.append(step)
            assert np.abs(dets[0].corners - gt).max() < 0.6
        if fine and inside:
            assert dets, (step, rows)
    assert found


def test_gauss_newton_fusion_matches_scipy_least_squares():
    rng = np.random.default_rng(9)
    det = make_detector("pupil")
    for i, (dist, tilt) in enumerate([(0.6, 10.0), (1.0, 40.0), (1.4, 55.0)]):
        lay, [(f, fr)] = _render(random_scene(rng, dist, tilt, seed=40 + i))
        obj, img, tags = bundle_points(lay["large1"], det.detect(f.color))
        assert tags
        samples = depthfit.tag_samples(tags, fr.depth)
        T0, _, _ = depthfit.choose(candidates(tags, obj, img, K), samples, K)
        T0 = T0.copy()
        T0[:3, 3] += [0.002, -0.001, 0.01]                          # start 1 cm off in range
        a = depthfit.fuse(T0, obj, img, samples, K, method="gn")
        b = depthfit.fuse(T0, obj, img, samples, K, method="scipy")
        assert 1000 * np.linalg.norm(a[:3, 3] - b[:3, 3]) < 0.02
        assert _rot_err(a, b) < 0.01
    with pytest.raises(ValueError, match="unknown fuse method"):
        depthfit.fuse(T0, obj, img, samples, K, method="magic")
