"""The depth-only skeleton tracker (capture/body/tracker.py) on rendered articulated people (render/body.py).

The truth is the renderer's joint positions and bone directions, which the
tracker never sees; the body shapes here (seeds 11 and 12 of ``_shape``) are
not the benchmark's (bench/body.py uses 7301-7303) and the tracker is not tuned
on them.  Measured (``-s`` prints it): see each test's docstring.
"""
import json
import math

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from waldo.assist.cli import main
from waldo.capture.body.rotations import RIGIFY, bone_matrix, euler_xyz
from waldo.capture.body.stream import SkeletonStream
from waldo.capture.body.tracker import JOINTS, SkeletonTracker
from waldo.capture.rgbd import open_source, write_oni
from waldo.capture.rgbd.frames import Intrinsics, RGBDFrame
from waldo.render.body import BONES, BodyPose, BodyShape, forward_kinematics
from waldo.render.person import PersonRenderer, PersonScene, chair
from waldo.render.poses import LIBRARY, library_take, place

pytestmark = pytest.mark.xdist_group("body-skeleton")
INTR = Intrinsics(525.0, 525.0, 320.0, 240.0, 640, 480)
SCENE_INTR = {"fx": 525.0, "fy": 525.0, "cx": 320.0, "cy": 240.0, "width": 640, "height": 480}
CAMERAS = {1.5: (1.6, 18.0, 2.6), 2.0: (1.2, 6.0, 3.0), 3.0: (1.1, 3.0, 3.9), 2.6: (1.0, 0.0, 3.6),
           3.5: (1.1, 3.0, 4.3)}
J = {n: i for i, n in enumerate(JOINTS)}


def _shape(seed):
    rng = np.random.default_rng(seed)
    return BodyShape(stature=float(rng.uniform(1.5, 1.95)), girth=float(rng.uniform(0.9, 1.15)),
                     arm=float(rng.uniform(0.97, 1.03)), leg=float(rng.uniform(0.97, 1.03)),
                     clothing_m=float(rng.uniform(0.0, 0.02)))


def scene(poses, d, seed, model=None, **kw):
    h, p, w = CAMERAS[d]
    return PersonScene(poses, model=model or BodyShape(), camera_height=h, pitch_deg=p, wall_y=w, seed=seed,
                       intrinsics=dict(SCENE_INTR), **kw)


def render(sc):
    with PersonRenderer(sc) as r:
        out = []
        for k in range(sc.frames):
            f = r.frame(k)
            out.append((RGBDFrame(f.color, f.depth, f.timestamp, k, INTR), f.truth))
    return out


def _angle(a, b):
    return math.degrees(math.acos(float(np.clip(np.dot(a, b) / np.linalg.norm(a) / np.linalg.norm(b), -1, 1))))


def test_rendered_body_has_the_anthropometric_segments_and_follows_its_pose():
    """Segment lengths are Winter's Fig. 4.1 fractions of the stature; a 90° side raise puts the right hand at
    shoulder height, to the person's right (world -x), one arm's length out."""
    H = 1.80
    j, _G = forward_kinematics(BodyShape(H), BodyPose(0.0, 0.0))
    seg = lambda a, b: float(np.linalg.norm(j[a] - j[b])) / H                    # noqa: E731
    assert seg("Hip.L", "Knee.L") == pytest.approx(0.245) and seg("Knee.L", "Ankle.L") == pytest.approx(0.246)
    assert seg("Shoulder.R", "Elbow.R") == pytest.approx(0.186) and seg("Elbow.R", "Wrist.R") == pytest.approx(0.146)
    assert j["Hip"][2] / H == pytest.approx(0.530) and j["Head"][2] / H == pytest.approx(0.935)
    j2, _ = forward_kinematics(BodyShape(H), BodyPose(0.0, 0.0, rot={"upper_arm.R": (0, 90, 0)}))
    d = j2["Hand.R"] - j2["Shoulder.R"]
    assert d == pytest.approx([-0.386 * H, 0.0, 0.0], abs=1e-9)
    j3, _ = forward_kinematics(BodyShape(H), BodyPose(0.0, 0.0, yaw=90.0))     # turned to their left
    assert (j3["Shoulder.L"] - j3["Shoulder"])[1] > 0.1 and abs((j3["Shoulder.L"] - j3["Shoulder"])[0]) < 1e-9


def test_euler_readings_and_bone_frames_are_the_conventions_named():
    """euler_xyz is scipy's intrinsic XYZ (R = Rx·Ry·Rz); bone_matrix is Blender's bone rest matrix (checked
    against bpy when it is importable)."""
    for q in Rotation.random(20, random_state=3):
        R = q.as_matrix()
        if abs(R[0, 2]) < 0.99:
            assert euler_xyz(R) == pytest.approx(q.as_euler("XYZ", degrees=True), abs=1e-6)
    bpy = pytest.importorskip("bpy")
    from pathlib import Path

    from waldo.blender.armature_io import build_armature
    bpy.ops.wm.read_factory_settings(use_empty=True)
    doc = json.loads((Path(__file__).resolve().parents[1] / "examples/rigify/basic_human.json").read_text())
    obj = build_armature(doc, "bh")
    for joint, (bone, head, tail, roll) in RIGIFY.items():
        M = np.array(obj.data.bones[bone].matrix_local)[:3, :3]
        assert bone_matrix(head, tail, roll) == pytest.approx(M, abs=2e-3), (joint, bone)


@pytest.fixture(scope="module")
def unseen():
    """Two shapes at 2.0 and 3.0 m acting five library poses (from rest and back)."""
    out = []
    names = ["raise_side_L", "elbow_bend_R", "arm_across_chest_R", "bend_forward", "turned_R45"]
    for seed, d in ((11, 2.0), (12, 3.0)):
        poses, _ = library_take(0.1, d, names=names, n_move=6, n_hold=1, n_start=2)
        out.append(render(scene(poses, d, seed, model=_shape(seed))))
    return out


def test_accuracy_on_unseen_shapes(unseen, capsys):
    """MPJPE median 2.05 cm, p90 4.68 cm; bone angle median 2.7° (measured; 3.1 / 7.5 cm measured earlier,
    before the range's point budget); asserted: the targets,
    median ≤ 4 cm, p90 ≤ 8 cm, angle median ≤ 5°, every frame tracked."""
    errs, angs = [], []
    bones = [(J[b[1]], J[b[2]]) for b in BONES if not b[0].startswith(("clavicle", "hip."))]
    for frames in unseen:
        tr = SkeletonTracker(smooth=False)
        for f, t in frames:
            e = tr.update(f)
            assert e.status == "tracked", (f.index, e.reason)
            tj = np.array(t["body"]["joints_user"])
            errs.append(np.linalg.norm(e.raw_user - tj, axis=1))
            angs += [_angle(e.raw_user[c] - e.raw_user[a], tj[c] - tj[a]) for a, c in bones]
    E = 100 * np.array(errs)
    with capsys.disabled():
        print(f"\nskeleton MPJPE median {np.median(E):.2f} cm, p90 {np.percentile(E, 90):.2f} cm; bone angle "
              f"median {np.median(angs):.2f}°, p90 {np.percentile(angs, 90):.2f}°")
    assert np.median(E) <= 4.0 and np.percentile(E, 90) <= 8.0 and np.median(angs) <= 5.0


def test_the_elbow_reading_is_the_arm_raise_in_rigify_axes():
    """A sideways raise of the right arm to 90°: turning Rigify's upper_arm.R rest frame M by the reading
    R (M·R·Mᵀ, the world rotation it stands for) must turn the body-frame "down" as the true arm turned."""
    poses = [place(LIBRARY["rest"], 0.0, 2.6)] * 3
    peak = place(LIBRARY["raise_side_R"], 0.0, 2.6)
    from waldo.render.poses import motion
    poses += motion(poses[0], peak, 8, 2)
    frames = render(scene(poses, 2.6, 21))
    tr = SkeletonTracker(smooth=False)
    est = [tr.update(f) for f, _ in frames]
    M = bone_matrix(*RIGIFY["Elbow.R"][1:])
    for e, (_f, t) in list(zip(est, frames))[-3:]:
        v = e.values
        R = Rotation.from_euler("XYZ", [v[f"kinect.Elbow.R.rot.{a}"] for a in "xyz"], degrees=True).as_matrix()
        W = M @ R @ M.T                                                  # world (character-frame) rotation
        true_dir = np.array(t["body"]["bones"]["upper_arm.R"]["dir_user"])
        # character frame C: x = -user x, y = user z, z = user y; the arm hangs along -z at rest
        arm_c = W @ np.array([0.0, 0.0, -1.0])
        arm_user = np.array([-arm_c[0], arm_c[2], arm_c[1]])
        assert _angle(arm_user, true_dir) < 8.0


def test_oni_round_trip_and_watch_json(unseen, tmp_path, capsys):
    frames = [f for f, _ in unseen[0][:6]]
    path = tmp_path / "body.oni"
    write_oni(path, frames)
    direct = [SkeletonTracker(smooth=False)]
    d_est = [direct[0].update(f) for f in frames]
    src = open_source(f"onipy:{path}")
    try:
        played = [s.estimate for s in SkeletonStream(src, SkeletonTracker(smooth=False), frame_time=True).records()]
    finally:
        src.close()
    for a, b in zip(d_est, played):
        assert np.allclose(a.raw_user, b.raw_user, atol=1e-6)
    assert main(["body", "watch", "--oni", str(path), "--json", "--max-frames", "3"]) == 0
    rows = [json.loads(x) for x in capsys.readouterr().out.splitlines()]
    assert len(rows) == 4 and rows[-1]["summary"]["tracked"] == 3
    r = rows[2]
    assert set(r["joints"]) == set(JOINTS) and all(0.0 <= j["confidence"] <= 1.0 for j in r["joints"].values())
    assert {"kinect.Elbow.R.rot.x", "kinect.Hip.loc.y", "hip.x"} <= set(r["values"])
    truth = unseen[0][2][1]["body"]["joints_user"]
    assert np.linalg.norm(np.array(r["joints"]["Head"]["user"]) - truth[J["Head"]]) < 0.06
    assert main(["body", "watch", "--oni", str(path), "--max-frames", "1"]) == 0
    line = capsys.readouterr().out.splitlines()[0]
    assert "hip x=" in line and "Hand.R (" in line and "conf" in line


def test_furniture_is_not_a_person_and_a_hidden_person_is_less_confident():
    """A chair alone is never a body.  A person behind a chair, over four sensor-noise seeds of four frames
    each: tracked in every frame, the upper body within 2.5 cm (median) and 5 cm (p90), the body's confidence
    lowered (< 0.9), and no joint more than 15 cm off reported above 0.5 (the hidden legs' and hand's joints
    are where the chair hides their neighbourhood: capture/body/occlusion.py).

    (Over 72 noise seeds, 288 frames, ``bench/body_occlusion.py`` finds one frame with such a joint:
    docs/body.md, *Robustness*.)"""
    rest = LIBRARY["rest"]
    empty = render(scene([place(rest, 30.0, 2.6)] * 3, 2.6, 31, furniture=chair(0.0, 1.8)))
    tr = SkeletonTracker(smooth=False)
    for f, _t in empty:
        e = tr.update(f)
        assert e.status == "lost" and e.body_confidence == 0.0
    upper = [J[n] for n in ("Hip", "Spine", "Shoulder", "Head", "Shoulder.L", "Shoulder.R", "Elbow.L", "Elbow.R")]
    errs, wrong = [], []
    for seed in (32, 33, 34, 35):
        hidden = render(scene([place(rest, 0.1, 2.6)] * 4, 2.6, seed, furniture=chair(-0.05, 2.1)))
        tr = SkeletonTracker(smooth=False)
        for f, t in hidden:
            e = tr.update(f)
            assert e.status == "tracked"
            err = np.linalg.norm(e.raw_user - np.array(t["body"]["joints_user"]), axis=1)
            errs.append(err[upper])
            wrong += list(e.confidence[err > 0.15])
            assert e.body_confidence < 0.9
    errs, wrong = np.array(errs), np.array(wrong)
    assert np.median(errs) < 0.025 and np.percentile(errs, 90) < 0.05, np.round(100 * errs, 1)
    assert len(wrong) > 10 and np.all(wrong <= 0.5), wrong


def test_a_second_person_walking_in_is_not_taken():
    """Someone nearer the camera walks in beside the tracked person: the tracked hip stays on its person."""
    rest = LIBRARY["rest"]
    other = [place(rest, -1.6 + 0.07 * k, 2.1) for k in range(14)]
    frames = render(scene([place(rest, 0.25, 2.8)] * 14, 3.0, 33, others=[(BodyShape(1.65, 1.1), other)]))
    tr = SkeletonTracker(smooth=False)
    for f, t in frames:
        e = tr.update(f)
        assert e.status == "tracked"
        assert np.linalg.norm(e.raw_user[0] - t["body"]["joints_user"][0]) < 0.05
        assert np.linalg.norm(e.raw_user - np.array(t["body"]["joints_user"]), axis=1).mean() < 0.05


def _rings_by_whole_filters(mb, vb, zb, rounds, tol_m):
    """The reference: each round one dilation and one erosion of the whole array (the tracker's old code)."""
    import cv2
    k = np.ones((3, 3), np.uint8)
    for _ in range(rounds):
        hi = cv2.dilate(np.where(mb, zb, 0.0).astype(np.float32), k)
        lo = cv2.erode(np.where(mb, zb, 1e3).astype(np.float32), k)
        ring = vb & ~mb & (hi > 0) & (zb >= lo - tol_m) & (zb <= hi + tol_m)
        if not ring.any():
            break
        mb |= ring
    return mb


@pytest.mark.parametrize("seed", range(6))
def test_ring_growth_tests_only_the_frontier_and_grows_the_same_mask(seed):
    """grow_rings (tracker._grow's rounds; compiled and numpy's) against whole-array dilations: random blobs
    on smooth and noisy depth with holes, masks touching the array's edges, 0-16 rounds."""
    from waldo.capture.body.tracker import grow_rings
    rng = np.random.default_rng(seed)
    h, w = rng.integers(20, 90, 2)
    yy, xx = np.mgrid[0:h, 0:w]
    zb = (2.0 + 0.01 * xx + 0.02 * np.sin(yy / 3.0) + rng.normal(0, 0.02 * (seed % 3), (h, w))).astype(np.float32)
    vb = rng.random((h, w)) > 0.1 * (seed % 2)
    zb[~vb] = 0.0
    mb = np.zeros((h, w), bool)
    for _ in range(3):
        r, c, rad = rng.integers(0, h), rng.integers(0, w), rng.integers(2, 8)
        mb |= (yy - r) ** 2 + (xx - c) ** 2 < rad ** 2
    mb &= vb
    for rounds in (0, 1, 2, 5, 16):
        for tol in (0.01, 0.06):
            want = _rings_by_whole_filters(mb.copy(), vb, zb, rounds, tol)
            for compiled in (True, False):             # numba's loop (capture/body/compiled.py), numpy's rounds
                got = grow_rings(mb.copy(), vb, zb, rounds, tol, compiled=compiled)
                assert np.array_equal(got, want), (compiled, rounds, tol, int((got ^ want).sum()))
                assert rounds == 0 or tol == 0.01 or got.sum() > mb.sum()


@pytest.mark.parametrize("seed", range(4))
def test_a_fragments_median_is_judged_from_counts_as_numpy_judges_it(seed):
    """segment._median_within (the counts _absorb tests a fragment's median depth by) against numpy's
    median itself, on small sets with ties, even and odd sizes, bounds at the values and between them;
    None (undecided) only for an even size with a bound between the middle two values."""
    from waldo.capture.body.segment import _median_within
    rng = np.random.default_rng(seed)
    undecided = 0
    for _ in range(3000):
        v = rng.integers(0, 8, rng.integers(1, 9)).astype(np.float32) / np.float32(4.0)
        lo, hi = sorted(rng.choice(np.concatenate([v, rng.integers(-1, 9, 3) / 4.0 + 0.125]), 2))
        want = lo <= float(np.median(v)) <= hi
        got = _median_within(len(v), int(np.sum(v < lo)), int(np.sum(v <= hi)))
        if got is None:
            undecided += 1
            s = np.sort(v)
            assert len(v) % 2 == 0 and (s[len(v) // 2 - 1] < lo <= s[len(v) // 2] or
                                        s[len(v) // 2 - 1] <= hi < s[len(v) // 2])
        else:
            assert got == want, (v, lo, hi)
    assert 0 < undecided < 1000


def test_user_points_are_nan_exactly_where_the_depth_is_invalid():
    """segment.user_points on a rendered frame: NaN in all three coordinates where the depth is invalid
    (NaN passes through cv2.transform, zero coefficients included), else R·(p − o) as numpy computes it."""
    import cv2
    from waldo.capture.body.floor import UserFrame, backproject
    from waldo.capture.body.hip import _depth_m
    from waldo.capture.body.segment import user_points
    sc = scene([place(LIBRARY["rest"], 0.0, 2.6)], 2.6, seed=5)
    (f, _t), = render(sc)
    z = _depth_m(f.depth[::2, ::2])
    X, Y = backproject(z, 525.0, 525.0, 320.0, 240.0, 2)
    user = UserFrame(None)
    user.R = cv2.Rodrigues(np.array([0.3, 0.0, 0.1]))[0]
    user.R[0, 2] = 0.0
    user.origin = np.array([0.1, -1.1, 0.4])
    Q = user_points(X, Y, z, user)
    bad = ~np.isfinite(z)
    assert bad.any() and np.isnan(Q[bad]).all() and np.isfinite(Q[~bad]).all()
    P = np.column_stack([X[~bad], Y[~bad], z[~bad]]).astype(float)
    assert np.allclose(Q[~bad], (P - user.origin) @ user.R.T, atol=1e-5)


@pytest.mark.parametrize("seed", range(3))
def test_the_silhouette_gradient_at_samples_is_the_sobel_of_the_whole_image(seed):
    """fit.Observation.gradient, taken at a few pixels, against cv2.Sobel of the whole distance transform
    (the fit's old whole-image gradient), every pixel, the image's border rows and columns included."""
    import cv2
    from waldo.capture.body.fit import Observation
    rng = np.random.default_rng(seed)
    h, w = rng.integers(30, 120, 2)
    mask = rng.random((h, w)) < 0.01
    mask[rng.integers(0, h // 2):rng.integers(h // 2, h), rng.integers(0, w // 2):rng.integers(w // 2, w)] = True
    obs = Observation.build(np.zeros((1, 3)), mask, np.ones((h, w)), 525.0, 160.0, 120.0, 2, np.eye(3), np.zeros(3))
    dt = cv2.distanceTransform((~mask).astype(np.uint8), cv2.DIST_L2, 3).astype(np.float64)
    vi, ui = (a.ravel() for a in np.mgrid[0:h, 0:w])
    gx, gy = obs.gradient(vi, ui)
    assert np.array_equal(gx, (cv2.Sobel(dt, cv2.CV_64F, 1, 0, ksize=3) / 8.0).ravel())
    assert np.array_equal(gy, (cv2.Sobel(dt, cv2.CV_64F, 0, 1, ksize=3) / 8.0).ravel())
    assert np.abs(gx).max() > 0.5


def test_forward_kinematics_by_levels_is_the_chain_bone_by_bone():
    """fit.BodyModel.fk (compiled, and numpy's batched a tree level at a time) against the chain composed one
    bone after another (world rotation = parent's · local, child joint = parent joint + world rotation ·
    rest offset)."""
    from waldo.capture.body.fit import BodyModel, BodyState, rotations
    from waldo.capture.body.skeleton import BONES as SB, PARENT, J as SJ, BodyDims
    rng = np.random.default_rng(4)
    m = BodyModel(BodyDims(1.8, 1.0, 1.0, 1.05))
    for _ in range(5):
        s = BodyState(rng.normal(0, 1, 3), rotations(rng.normal(0, 1, (1, 3)))[0])
        s.L = rotations(rng.normal(0, 0.7, (len(SB), 3)))
        Gw, Pw = {}, {"Hip": s.t}
        for i, (name, pj, cj, _par, _kind) in enumerate(SB):
            Gw[i] = (s.R if PARENT[i] is None else Gw[PARENT[i]]) @ s.L[i]
            Pw[cj] = Pw[pj] + Gw[i] @ (m.rest[SJ[cj]] - m.rest[SJ[pj]])
        for compiled in (True, False):                 # numba's loop over the bones, numpy's levels
            G, P = m.fk(s, compiled=compiled)
            assert np.allclose(G, [Gw[i] for i in range(len(SB))], atol=1e-12)
            assert np.allclose(P, [Pw[n] for n in sorted(Pw, key=lambda n: SJ[n])], atol=1e-12)
            assert len(Pw) == len(P)


def test_the_start_pose_carries_on_a_constant_velocity_motion():
    """fit.extrapolate on a motion at constant angular and linear velocity (scipy Rotation builds the
    frames): carried on by one time step it is the next frame's state; by half a step, half way; joint
    limits hold (a hinge stops at its limit, a ball joint at its largest turn)."""
    from waldo.capture.body.fit import BodyState, _BALL_BONES, _HINGE_BONES, extrapolate
    from waldo.capture.body.skeleton import BONES as SB
    rng = np.random.default_rng(2)
    w_root, w = rng.normal(0, 0.05, 3), rng.normal(0, 0.04, (len(SB), 3))
    R0 = Rotation.random(random_state=3)
    v, dh = rng.normal(0, 0.02, 3), rng.uniform(-0.05, -0.02)

    def state(k):
        s = BodyState(np.array([0.1, 1.0, 2.5]) + k * v, (Rotation.from_rotvec(k * w_root) * R0).as_matrix())
        for i in _BALL_BONES:
            s.L[i] = Rotation.from_rotvec(k * w[i]).as_matrix()
        for i in _HINGE_BONES:
            s.hinge[i] = -0.3 + k * dh if SB[i][0].startswith("forearm") else 0.3 - k * dh
            s.L[i] = Rotation.from_rotvec([s.hinge[i], 0, 0]).as_matrix()
        return s

    for a, k_want in ((1.0, 3.0), (0.5, 2.5), (0.0, 2.0)):
        got, want = extrapolate(state(1), state(2), a), state(k_want)
        assert np.allclose(got.t, want.t, atol=1e-12) and np.allclose(got.R, want.R, atol=1e-9)
        assert np.allclose(got.L, want.L, atol=1e-9) and np.allclose(got.hinge, want.hinge, atol=1e-12)
    far = extrapolate(state(1), state(40), 30.0)             # the forearm would pass straight, the shin bend past
    for i in _HINGE_BONES:
        lo, hi = {"forearm": (-155, 5), "shin": (-5, 150)}[SB[i][0].split(".")[0]]
        assert math.radians(lo) - 1e-12 <= far.hinge[i] <= math.radians(hi) + 1e-12
    from waldo.capture.body.fit import _APPLY
    limited = 0
    for i in _BALL_BONES:
        ang = np.linalg.norm(Rotation.from_matrix(far.L[i]).as_rotvec())
        assert ang <= _APPLY[i][2] + 1e-9
        limited += ang > _APPLY[i][2] - 1e-6
    assert limited >= 1                                   # some were turned back to their largest turn


def test_a_tall_person_whose_head_the_view_cuts_off_is_sized_by_the_fit(capsys):
    """At 1.5 m from a Kinect v1 1.6 m high, pitched 18° down, a 1.92 m person's head is out of view: the hip
    tracker cannot measure the stature (it assumed 1.75 m, 17 cm short).  The skeleton fit's stature search
    sizes the model: the stature within 7 cm of the truth (measured: 1.87 m), the joints (the renderer's;
    the head and feet, out of view, included) within 6.5 cm on average (5.9 cm; 8.5 cm at the assumed
    1.75 m), the hip tracker given the fitted stature."""
    shape = BodyShape(stature=1.92, girth=1.05)
    poses = [place(LIBRARY["rest"], 0.0, 1.5)] * 6
    frames = render(scene(poses, 1.5, 41, model=shape))
    tr = SkeletonTracker(smooth=False)
    errs = []
    for k, (f, t) in enumerate(frames):
        e = tr.update(f)
        assert e.status == "tracked"
        assert e.hip.anchor == "floor"                      # the head was never seen
        if k >= 3:
            errs.append(np.linalg.norm(e.raw_user - np.array(t["body"]["joints_user"]), axis=1).mean())
    with capsys.disabled():
        print(f"\nhead out of view: stature {tr.stature_m:.3f} m (true 1.92), mean joint error "
              f"{100 * np.mean(errs):.2f} cm")
    assert abs(tr.stature_m - 1.92) < 0.07 and tr.dims.stature == tr.stature_m
    assert np.mean(errs) < 0.065


def test_far_away_the_fit_takes_more_points_and_is_more_accurate(capsys):
    """At 3.5 m a point's depth noise is about twice what it is at 2.5 m (σ ∝ z²): the fit's point budget
    grows as (z / 2.5 m)⁴ (about 1900 points here, 500 at 2.5 m).  On a shape no bench uses, acting four
    library poses, the median joint error against the renderer's joints is within the 4 cm target and below
    the fixed 500-point budget's (measured: 2.48 against 3.53 cm)."""
    names = ["raise_side_R", "elbow_bend_R", "bend_side_L", "squat_arms_forward"]
    poses, _ = library_take(0.0, 3.5, names=names, n_move=6, n_hold=1, n_start=2)
    frames = render(scene(poses, 3.5, 47, model=_shape(14)))
    med = {}
    for cap in (2000, 500):
        tr = SkeletonTracker(smooth=False, points_cap=cap)
        errs = []
        for f, t in frames:
            e = tr.update(f)
            assert e.status == "tracked"
            errs.append(np.linalg.norm(e.raw_user - np.array(t["body"]["joints_user"]), axis=1))
        med[cap] = 100 * float(np.median(errs))
    assert tr.point_budget(3.5) == 500 and SkeletonTracker().point_budget(3.5) == int(500 * 1.4 ** 4)
    with capsys.disabled():
        print(f"\n3.5 m: MPJPE median {med[2000]:.2f} cm with the range's budget, {med[500]:.2f} cm with 500 points")
    assert med[2000] <= 4.0 and med[2000] < med[500]


def test_the_readings_taken_at_once_are_each_joints_rotation_and_euler_angles():
    """rotations.readings (every joint's ΔR in batched products, the Euler angles of all at once) against the
    definition taken one joint at a time: ΔR of a bone in the character frame C, R = Mᵀ·(ΔR_pᵀ·ΔR_b)·M with
    Rigify's bone matrix M, and scipy's intrinsic XYZ angles; random bone rotations.  And euler_xyz at gimbal
    lock (R = Rx(40°)·Ry(90°): all of the turn in x)."""
    from waldo.capture.body.fit import B_TO_USER, N_BONES, rotations
    from waldo.capture.body.rotations import JOINT_BONES, RIGIFY_M, readings
    from waldo.capture.body.skeleton import B as SB
    rng = np.random.default_rng(9)

    def delta(G, R_root, bone):
        Gb = R_root if bone is None or bone.startswith("hip.") else G[SB[bone]]
        return B_TO_USER.T @ Gb @ B_TO_USER.T @ B_TO_USER
    for _ in range(20):
        G = rotations(rng.normal(0, 1.0, (N_BONES, 3)))
        R_root = rotations(rng.normal(0, 1.0, (1, 3)))[0]
        P = rng.normal(0, 1.0, (len(JOINTS), 3))
        got = readings(G, R_root, P, JOINTS)
        want = {}
        for j, (bone, parent) in JOINT_BONES.items():
            dP = np.eye(3) if bone is None else delta(G, R_root, parent)
            R = RIGIFY_M[j].T @ dP.T @ delta(G, R_root, bone) @ RIGIFY_M[j]
            for a, v in zip("xyz", Rotation.from_matrix(R).as_euler("XYZ", degrees=True)):
                want[f"kinect.{j}.rot.{a}"] = float(v)
        want.update({f"kinect.{j}.loc.{a}": float(v) for j, p in zip(JOINTS, P) for a, v in zip("xyz", p)})
        assert list(got) == list(want)
        assert max(abs(got[n] - want[n]) for n in want) < 1e-6
    lock = Rotation.from_euler("x", 40, degrees=True).as_matrix() @ Rotation.from_euler("y", 90, degrees=True).as_matrix()
    assert abs(lock[0, 2] - 1.0) < 1e-12
    assert np.allclose(euler_xyz(lock), [40, 90, 0]) and np.allclose(euler_xyz(lock[None]), [[40, 90, 0]])
