"""The depth-only hip tracker (capture/body) on rendered people with ground truth (render/person.py).

Scenes: a 1.75 m person built from Drillis & Contini proportions in front of a
textured floor and wall, Kinect v1 depth noise on (640x480, fx = 525 px).  The
truth is the renderer's hip centre (midpoint of the two hip joints), which the
tracker never sees; the user frame of the truth is composed from the camera
pose the scene was built with.

Accuracy (``test_hip_error_1_5_to_3_5_m``): hip distances 1.5, 2.0, 2.5, 3.0 and
3.5 m, per distance 4 standing frames and then 4 frames at lateral offsets of
up to ±0.4 m, ±0.1 m in depth and squats of up to 0.2 m drawn from a seed
fixed before the first run.  Unsmoothed 3-D error, measured
(``-s`` prints it): median 0.97 cm, p90 1.90 cm, worst 2.38 cm; the camera-frame
error is the same.  Asserted: median ≤ 2.0 cm, p90 ≤ 3.0 cm, every frame
tracked and ≤ 4 cm.  The fitted floor: within 0.5° and 1.5 cm of the truth.

Motion (smoothed output, steady positions before and after): a 20 cm sidestep
at 2.5 m is measured as 19.95 cm (asserted 20 ± 2 cm, other axes < 1 cm), a
25 cm squat at 3.0 m as 24.3 cm (25 ± 2.5 cm: the head top, less grazing to the
camera when lower, loses less to dropout) and a 30 cm step towards the camera
at 3.5 m as 29.8 cm (30 ± 2 cm).

Latency of the One-Euro filter: checked against the first-order low-pass lag
τ = 1/(2π f_c) on ramps (no rendering).
"""
import json
import math

import numpy as np
import pytest

from waldo.assist.cli import main
from waldo.capture.body import HipTracker, OneEuro
from waldo.capture.body.filters import lag_s
from waldo.capture.body.stream import HipStream
from waldo.capture.rgbd import open_source, write_oni
from waldo.capture.rgbd.frames import Intrinsics, RGBDFrame
from waldo.capture.rgbd.openni_runtime import candidate_dirs
from waldo.render.person import PersonPose, PersonRenderer, PersonScene, ramp

pytestmark = pytest.mark.xdist_group("body-hip")
# principal point at the image centre, as libOpenNI2 playback assumes (Intrinsics.from_fov)
INTR = Intrinsics(525.0, 525.0, 320.0, 240.0, 640, 480)
SCENE_INTR = {"fx": 525.0, "fy": 525.0, "cx": 320.0, "cy": 240.0, "width": 640, "height": 480}
# hip distance -> (camera height m, pitch down deg, wall distance m): the head stays in view
CAMERAS = {1.5: (1.6, 15.0, 2.5), 2.0: (1.2, 5.0, 3.0), 2.5: (1.0, 0.0, 3.5), 3.0: (1.0, 0.0, 3.8), 3.5: (1.0, 3.0, 3.9)}
SEED = 20240517


def scene(poses, d, seed, **kw):
    h, p, w = CAMERAS[d]
    return PersonScene(poses, camera_height=h, pitch_deg=p, wall_y=w, seed=seed, intrinsics=dict(SCENE_INTR), **kw)


def render(sc):
    """[(RGBDFrame, truth)] of every frame."""
    with PersonRenderer(sc) as r:
        out = []
        for k in range(sc.frames):
            f = r.frame(k)
            out.append((RGBDFrame(f.color, f.depth, f.timestamp, k, INTR), f.truth))
    return out


def track(frames, **kw):
    tr = HipTracker(**kw)
    return tr, [tr.update(f) for f, _ in frames]


@pytest.fixture(scope="module")
def sidestep():
    """20 cm step to the person's right (world -x) at 2.5 m: 8 still, 15 moving, 12 still frames."""
    return render(scene(ramp(8, 15, 12, PersonPose(0.0, 2.5), x=-0.20), 2.5, seed=11))


@pytest.fixture(scope="module")
def empty():
    return render(scene([PersonPose()] * 4, 2.5, seed=12, person=False))


def test_hip_error_1_5_to_3_5_m(capsys):
    rng = np.random.default_rng(SEED)
    errs, cam_errs = [], []
    for d in CAMERAS:
        poses = [PersonPose(0.0, d)] * 4 + [PersonPose(rng.uniform(-0.4, 0.4), d + rng.uniform(-0.1, 0.1),
                                                       rng.uniform(0.0, 0.2)) for _ in range(4)]
        frames = render(scene(poses, d, seed=int(d * 10)))
        tr, est = track(frames, smooth=False)
        assert all(e.status == "tracked" for e in est), [(e.index, e.reason) for e in est]
        truth = frames[0][1]
        n_true = np.array(truth["floor_cam"][:3])
        angle = math.degrees(math.acos(min(1.0, float(np.dot(tr.floor.normal, n_true)))))
        assert angle < 0.5 and abs(tr.floor.d - truth["floor_cam"][3]) < 0.015, (d, tr.floor)
        for e, (_f, t) in zip(est, frames):
            errs.append(np.linalg.norm(e.user - np.array(t["hip_user"])))
            cam_errs.append(np.linalg.norm(e.cam - np.array(t["hip_cam"])))
    errs, cam_errs = np.array(errs), np.array(cam_errs)
    with capsys.disabled():
        print(f"\nhip error user frame: median {100 * np.median(errs):.2f} cm, p90 {100 * np.percentile(errs, 90):.2f} cm, "
              f"worst {100 * errs.max():.2f} cm; camera frame median {100 * np.median(cam_errs):.2f} cm")
    assert np.median(errs) <= 0.020 and np.percentile(errs, 90) <= 0.030 and errs.max() <= 0.040
    assert np.median(cam_errs) <= 0.020 and cam_errs.max() <= 0.040


def _step(frames, est, n_before):
    """(measured move: mean of the last 5 minus mean of the first ``n_before`` smoothed positions, true move, positions)."""
    u = np.array([e.user for e in est])
    t = np.array([tr["hip_user"] for _f, tr in frames])
    return u[-5:].mean(0) - u[:n_before].mean(0), t[-1] - t[0], u


def test_sidestep_20_cm(sidestep):
    _tr, est = track(sidestep)
    assert all(e.status == "tracked" for e in est)
    moved, truth, u = _step(sidestep, est, 8)
    assert truth == pytest.approx([0.20, 0.0, 0.0], abs=1e-9)          # the person's right is user +x
    assert abs(moved[0] - 0.20) <= 0.02 and np.all(np.abs(moved[1:]) < 0.01), moved
    raw = np.array([e.raw_user for e in est])
    assert np.std(u[:8, 0]) <= np.std(raw[:8, 0]) + 1e-9                  # smoothing does not add jitter


@pytest.mark.parametrize("d,delta,axis,amount,tol", [(3.0, {"squat": 0.25}, 1, -0.25, 0.025),
                                                       (3.5, {"y": -0.30}, 2, -0.30, 0.02)])
def test_squat_and_forward_step(d, delta, axis, amount, tol):
    frames = render(scene(ramp(6, 12, 10, PersonPose(0.1, d), **delta), d, seed=13))
    _tr, est = track(frames)
    assert all(e.status == "tracked" for e in est)
    moved, truth, _u = _step(frames, est, 6)
    assert truth[axis] == pytest.approx(amount, abs=1e-9)
    others = [i for i in range(3) if i != axis]
    assert abs(moved[axis] - amount) <= tol and np.all(np.abs(moved[others]) < 0.015), moved


def test_empty_scene_is_lost_and_the_stream_goes_stale(sidestep, empty):
    _tr, est = track(empty)
    assert [e.status for e in est] == ["lost"] * 4 and est[0].values() == {"hip.x": None, "hip.y": None, "hip.z": None}
    # the person, then the empty room: fresh samples, then stale ones repeating the last values (like the EV3 Poller)
    frames = [f for f, _ in sidestep[:3]] + [f for f, _ in empty[:2]]
    frames = [RGBDFrame(f.color, f.depth, i / 30.0, i, f.intrinsics) for i, f in enumerate(frames)]
    clock = iter(np.arange(0, 100, 0.01)).__next__
    samples = list(HipStream(frames_source(frames), clock=clock).records())
    assert [s.seq for s in samples] == list(range(5)) and [s.stale for s in samples] == [False] * 3 + [True] * 2
    assert set(samples[0].values) == {"hip.x", "hip.y", "hip.z"}
    assert samples[3].values == samples[2].values == samples[4].values and samples[4].confidence == 0.0
    assert samples[2].values["hip.z"] == pytest.approx(sidestep[2][1]["hip_user"][2], abs=0.03)
    assert all(b.t > a.t for a, b in zip(samples, samples[1:]))


class frames_source:
    """A list of frames as an RGB-D Source."""
    intrinsics = INTR

    def __init__(self, frames):
        self.frames = frames

    def __iter__(self):
        return iter(self.frames)

    def close(self):
        pass


@pytest.mark.parametrize("reader", ["onipy", pytest.param("oni", marks=pytest.mark.skipif(
    not candidate_dirs(), reason="libOpenNI2 not installed"))])
def test_oni_round_trip_same_estimates(tmp_path, sidestep, reader):
    frames = [f for f, _ in sidestep[:12]]
    path = tmp_path / "body.oni"
    assert write_oni(path, frames) == len(frames)
    _tr, direct = track(sidestep[:12])
    src = open_source(f"{reader}:{path}")
    try:
        played = [s.estimate for s in HipStream(src, frame_time=True).records()]
    finally:
        src.close()
    assert len(played) == len(direct)
    for a, b in zip(direct, played):
        assert a.status == b.status == "tracked"
        assert np.allclose(a.raw_user, b.raw_user, atol=1e-6)                # depth is stored losslessly
        assert np.allclose(a.user, b.user, atol=1e-6)                        # timestamps rounded to 1 µs


def test_cli_watch_oni_json_and_errors(tmp_path, sidestep, capsys):
    path = tmp_path / "side.oni"
    write_oni(path, [f for f, _ in sidestep[:6]])
    assert main(["body", "watch", "--oni", str(path), "--hip", "--json", "--stature", "1.75"]) == 0
    lines = [json.loads(x) for x in capsys.readouterr().out.splitlines()]
    rows, summary = lines[:-1], lines[-1]["summary"]
    assert len(rows) == 6 and summary["frames"] == 6 and summary["tracked"] == 6
    for row, (_f, t) in zip(rows, sidestep[:6]):
        assert row["status"] == "tracked" and set(row["values"]) == {"hip.x", "hip.y", "hip.z"}
        assert np.linalg.norm(np.array(row["hip_user"]) - t["hip_user"]) < 0.03
    assert main(["body", "watch", "--oni", str(path), "--hip", "--max-frames", "2"]) == 0
    out = capsys.readouterr().out.splitlines()
    assert len(out) == 3 and out[0].startswith("frame") and "hip x=" in out[0] and "fps" in out[0]
    for args, words in ((["--oni", str(tmp_path / "missing.oni")], "no such recording"),
                        (["--frames", str(tmp_path / "nowhere")], "no such folder"),
                        (["--oni", str(path), "--tilt", "10"], "--tilt and --height")):
        assert main(["body", "watch", *args]) == 2
        err = capsys.readouterr().err.strip().splitlines()
        assert len(err) == 1 and err[0].startswith("waldo: ") and words in err[0]


def test_cli_watch_frames_folder_of_an_empty_room(tmp_path, empty, capsys):
    import cv2
    for f, t in empty:
        cv2.imwrite(str(tmp_path / f"depth_{f.index:06d}.png"), f.depth)
    assert main(["body", "watch", "--frames", str(tmp_path), "--hip", "--json"]) == 0
    lines = [json.loads(x) for x in capsys.readouterr().out.splitlines()]
    assert [r["status"] for r in lines[:-1]] == ["lost"] * 4 and lines[-1]["summary"]["lost"] == 4
    assert lines[0]["values"] == {"hip.x": None, "hip.y": None, "hip.z": None}


def test_head_out_of_view_falls_back_to_the_floor():
    """Camera 1 m high and level, person at 1.5 m: the view ends at 1.69 m, below the head.  The hip is then put
    at 0.530 of the (given) stature above the fitted floor, with a lower confidence."""
    frames = render(PersonScene([PersonPose(0.0, 1.5)] * 2, camera_height=1.0, wall_y=2.5, seed=15,
                                intrinsics=dict(SCENE_INTR)))
    _tr, est = track(frames, stature_m=1.75, smooth=False)
    for e, (_f, t) in zip(est, frames):
        assert e.status == "tracked" and e.anchor == "floor" and e.confidence <= 0.6
        assert np.linalg.norm(e.user - np.array(t["hip_user"])) < 0.03


def test_background_model_ignores_a_box_nearer_than_the_person():
    """A 1 m box (two faces in view, so not planar) stands nearer the camera than the person.  With the first
    3 frames as the empty room the person is found and measured; they are reported lost meanwhile."""
    poses = [PersonPose(30.0, 2.5)] * 3 + [PersonPose(-0.1, 2.5)] * 3          # x = 30 m: out of view
    frames = render(scene(poses, 2.5, seed=14, clutter=[((0.5, 0.5, 1.0), (0.75, 1.9), 35.0)]))
    _tr, est = track(frames, background_frames=3, smooth=False)
    assert [e.status for e in est] == ["lost"] * 3 + ["tracked"] * 3 and est[0].reason == "learning the background"
    for e, (_f, t) in zip(est[3:], frames[3:]):
        assert np.linalg.norm(e.user - np.array(t["hip_user"])) < 0.03


@pytest.mark.parametrize("speed", [0.02, 0.25, 0.5])
def test_one_euro_lag_on_a_ramp(speed):
    """Steady-state lag behind x = v·t (diagonal, 30 Hz) is the low-pass time constant τ = 1/(2π(f_min + β v))."""
    f = OneEuro(min_cutoff_hz=1.0, beta=4.0, d_cutoff_hz=1.0)
    direction = np.array([0.6, 0.0, 0.8])
    ts = np.arange(0, 8.0, 1 / 30.0)
    y = np.array([f(direction * speed * t, t) for t in ts])
    tau = 1.0 / (2 * math.pi * (1.0 + 4.0 * speed))
    lag = (direction * speed * ts[-1] - y[-1]) / speed
    assert lag == pytest.approx(direction * tau, rel=0.01, abs=1e-9)
    assert lag_s(speed) == pytest.approx(tau)


def _upright_shapes(wall_m, shapes, fx=525.0, h=480, w=640):
    """A depth image (metres) of a wall at ``wall_m`` and, for each (depth, lateral offset, half width,
    rounded) in ``shapes``, a 1.7 m tall board (flat or bulging towards the camera like a body): the depth
    subsampled by 2, its back-projected X, Y, and each shape's subsampled mask."""
    from waldo.capture.body.floor import backproject
    v, u = np.mgrid[0:h, 0:w].astype(float)
    z = np.full((h, w), float(wall_m))
    masks = []
    for z0, x0, half_w, rounded in shapes:
        x = (u - 319.5) * z0 / fx - x0
        y = (v - 239.5) * z0 / fx
        inside = (np.abs(x) < half_w) & (np.abs(y) < 0.85)
        bump = z0 - (np.sqrt(np.clip(half_w ** 2 - x ** 2, 0, None)) * 0.6 if rounded else 0.0)
        z[inside] = np.minimum(z, bump)[inside]
        masks.append(inside[::2, ::2])
    zs = z[::2, ::2].astype(np.float32)
    X, Y = backproject(zs, fx, fx, 319.5, 239.5, 2)
    return zs, X, Y, masks


def test_the_nearest_person_shaped_component_that_is_not_flat_is_chosen():
    """segment.find_person on a synthetic depth image (no floor): a flat board of a person's size nearest the
    camera (a plane: rejected), a rounded body 2.5 m away and another 3.2 m away, a wall at 4 m.  The
    planarity test runs in the order of the choice and stops at the first that passes: the chosen mask is
    the rounded body at 2.5 m, and each of the three tested components is a candidate."""
    from waldo.capture.body.floor import UserFrame
    from waldo.capture.body.segment import find_person
    zs, X, Y, (_board, want, _other) = _upright_shapes(4.0, [(2.0, -0.45, 0.22, False), (2.5, 0.35, 0.22, True),
                                                             (3.2, -0.2, 0.25, True)])
    seg = find_person(zs, X, Y, UserFrame(None), 2, 525.0)
    assert seg is not None and seg.candidates == 3
    assert (seg.mask & want).sum() > 0.9 * want.sum() and (seg.mask & ~want).sum() < 0.05 * want.sum()
    assert 2.3 < seg.z_median < 2.5


def test_with_a_last_hip_the_person_there_is_chosen_and_a_flat_board_there_falls_back():
    """segment.find_person with a previous hip (no floor): two rounded bodies, at 2.0 m and 2.5 m, and a
    flat board at 3.0 m.  Without a hip the nearer body is chosen; with the hip at the farther body that body
    is chosen (and, chosen from the components near the hip, the others are not measured); with the hip at
    the board (planar, rejected) the choice falls back to the nearest body, all three measured; with the hip
    between the board and the farther body (both within 0.6 m of it), the body, measured after the board."""
    from waldo.capture.body.floor import UserFrame
    from waldo.capture.body.segment import find_person
    zs, X, Y, (near_body, far_body, board) = _upright_shapes(
        4.5, [(2.0, -0.55, 0.22, True), (2.5, 0.25, 0.22, True), (3.0, 1.05, 0.22, False)])

    def chosen(hip):
        seg = find_person(zs, X, Y, UserFrame(None), 2, 525.0, prev_hip=None if hip is None else np.array(hip))
        overlap = {name: (seg.mask & m).sum() / m.sum() for name, m in
                   (("near", near_body), ("far", far_body), ("board", board))}
        return max(overlap, key=overlap.get), seg.candidates
    assert chosen(None) == ("near", 3)
    assert chosen((0.25, 0.0, 2.45)) == ("far", 1)
    assert chosen((1.05, 0.0, 3.0)) == ("near", 3)
    assert chosen((0.8, 0.0, 2.9)) == ("far", 2)            # the board nearer that hip, the body within 0.6 m
