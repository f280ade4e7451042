"""What a nearer surface hides (capture/body/occlusion.py) and what the fit and the confidence make of it.

* the hidden share of a joint's disc against the disc's pixels counted one by one: an occluder over half of
  it, one not near enough, the person's own mask, the floor, the part of the disc beyond the box;
* the silhouette samples beyond the box (fit.Observation.beyond) against the whole image's observation;
* the root's tilt prior (fit.Fitter.tilt_weight): a root that no point holds stands up, one the legs' points
  hold keeps its joints where the points put them;
* a joint's confidence: the half of a limb part at the joint, and the legs' chain.
"""
import math

import numpy as np
import pytest

from waldo.capture.body.fit import BodyModel, BodyState, Fitter, Observation, _skew_exp, rotvecs, yaw_rotation
from waldo.capture.body.occlusion import FLOOR_M, MARGIN_M, NEARER_M, hidden_share
from waldo.capture.body.skeleton import B, PARTS, BodyDims
from waldo.capture.body.tracker import J, ROOT_TILT_WEIGHT, SkeletonTracker

F_FULL, STRIDE = 525.0, 2
H_CAM = 1.0                      # the camera's height above the floor (metres), looking level
# user frame: x right, y up from the floor below the camera, z away from it (180° about the camera's x)
R_USER = np.diag([1.0, -1.0, -1.0])
ORIGIN = np.array([0.0, H_CAM, 0.0])


def _scene(occluder_cols=None, occluder_z=2.0, wall_z=4.0, floor=False, person=None):
    """A 240 x 320 stride image (metres): a wall, optionally a floor plane, an occluder over the columns
    ``occluder_cols`` (slice) at ``occluder_z``, and the person's mask (bool array or None)."""
    h, w = 240, 320
    f, cx, cy = F_FULL / STRIDE, 319.5 / STRIDE, 239.5 / STRIDE
    z = np.full((h, w), wall_z)
    if floor:                                  # the floor's depth where the ray meets it before the wall
        rows = np.arange(h)[:, None] - cy
        with np.errstate(divide="ignore"):
            zf = np.where(rows > 0, H_CAM * f / rows, np.inf)
        z = np.minimum(z, np.broadcast_to(zf, (h, w)))
    if occluder_cols is not None:
        z[:, occluder_cols] = occluder_z
    mask = np.zeros((h, w), bool) if person is None else person
    return z.astype(np.float32), mask


def _obs(z, mask, box=None, full_depth=None):
    if box is not None:
        (r, c) = box
        return Observation.build(np.zeros((1, 3)), mask[r, c], z[r, c], F_FULL, 319.5, 239.5, STRIDE, R_USER,
                                 ORIGIN, (r.start, c.start), z.shape, full_depth)
    return Observation.build(np.zeros((1, 3)), mask, z, F_FULL, 319.5, 239.5, STRIDE, R_USER, ORIGIN)


def _brute(obs_full, joint_user, radius_m, floor_known):
    """The share counted pixel by pixel over the whole disc (every pixel centre within the radius)."""
    C = obs_full.to_cam(np.asarray(joint_user, float)[None])[0]
    f = obs_full.f
    u, v = f * C[0] / C[2] + obs_full.cx, f * C[1] / C[2] + obs_full.cy
    rad = (radius_m + MARGIN_M) * f / C[2]
    n = hid = 0
    H, W = obs_full.z.shape
    for r in range(int(v - rad) - 1, int(v + rad) + 2):
        for c in range(int(u - rad) - 1, int(u + rad) + 2):
            if (r - v) ** 2 + (c - u) ** 2 > rad * rad or not (0 <= r < H and 0 <= c < W):
                continue
            n += 1
            zd = float(obs_full.z[r, c])
            if not np.isfinite(zd) or obs_full.mask[r, c] or zd >= C[2] - NEARER_M:
                continue
            p = np.array([(c - obs_full.cx) / f * zd, (r - obs_full.cy) / f * zd, zd])
            if floor_known and ((p - ORIGIN) @ R_USER.T)[1] <= FLOOR_M:
                continue
            hid += 1
    return hid / n


def _user(x_cam, y_cam, z_cam):
    return (np.array([x_cam, y_cam, z_cam]) - ORIGIN) @ R_USER.T


@pytest.mark.parametrize("case", ["half", "not_near_enough", "own_mask", "floor", "floor_unknown", "none"])
def test_the_hidden_share_is_the_discs_hidden_pixels(case):
    """A joint 2.6 m away, its disc 0.1 + 0.06 m in radius (0.3 + 0.06 m over the floor): the share the 97-point grid measures is the
    share of the disc's pixels counted one by one, within 0.05, and the cases' own figures: an occluder
    from the joint's column rightwards hides half; one 10 cm nearer (less than 15 cm) hides nothing; the
    person's mask over it hides nothing; the floor in front of a foot is not an occluder when the floor
    is known, and is when it is not."""
    u0 = int(round(319.5 / STRIDE))
    joint_y = 0.0 if case not in ("floor", "floor_unknown") else H_CAM - 0.08      # a foot 8 cm up
    if case == "half":
        z, mask = _scene(slice(u0, None))
    elif case == "not_near_enough":
        z, mask = _scene(slice(u0, None), occluder_z=2.5)
    elif case == "own_mask":
        z, mask = _scene(slice(u0, None))
        mask[:, u0:] = True
    elif case in ("floor", "floor_unknown"):
        z, mask = _scene(floor=True)
    else:
        z, mask = _scene()
    obs = _obs(z, mask)
    joint = _user(0.0, joint_y, 2.6)
    known = case != "floor_unknown"
    radius = 0.3 if case.startswith("floor") else 0.1       # a level camera sees the floor near a foot
    got = float(hidden_share(obs, joint[None], [radius], known)[0])     # at nearly the foot's depth
    want = _brute(obs, joint, radius, known)
    assert abs(got - want) < 0.05, (got, want)
    expect = {"half": 0.5, "not_near_enough": 0.0, "own_mask": 0.0, "floor": 0.0, "none": 0.0}
    if case in expect:
        assert abs(want - expect[case]) < 0.06, want
    else:                                       # the floor's nearer half of the disc, taken for furniture
        assert want > 0.1


def test_the_hidden_share_beyond_the_box_reads_the_whole_image():
    """A box that cuts a joint's disc in two, the occluder beside it outside the box: with the whole image's
    depth the share is the whole image's; without it the part beyond the box counts as unseen."""
    z, mask = _scene(slice(170, None))
    mask[60:200, 120:165] = True
    full = _obs(z, mask)
    depth_mm = np.zeros((480, 640), np.uint16)
    depth_mm[::STRIDE, ::STRIDE] = np.round(z * 1000).astype(np.uint16)
    box = (slice(40, 220), slice(100, 168))
    boxed = _obs(np.round(z * 1000) / 1000, mask, box, depth_mm)
    joint = _user((168 - 319.5 / STRIDE) / (F_FULL / STRIDE) * 2.6, 0.0, 2.6)
    a = hidden_share(full, joint[None], [0.10])[0]
    b = hidden_share(boxed, joint[None], [0.10])[0]
    assert a > 0.3 and abs(a - b) < 1e-9, (a, b)
    blind = _obs(np.round(z * 1000) / 1000, mask, box, None)
    assert hidden_share(blind, joint[None], [0.10])[0] < 0.05


def test_silhouette_samples_beyond_the_box_are_judged_as_in_the_whole_image():
    """Parts laid beyond a box's edge, over the background and over a nearer surface beside the box: the
    boxed observation keeps the same samples as the whole image's (a part in front of the nearer surface
    is hidden, one over the background is not), their distance to the mask within 6 % + 1 pixel of the
    whole image's distance transform and the gradient within 15° (where the transform has a slope)."""
    z, mask = _scene(slice(230, None))
    mask[60:200, 120:165] = True
    depth_mm = np.zeros((480, 640), np.uint16)
    depth_mm[::STRIDE, ::STRIDE] = np.round(z * 1000).astype(np.uint16)
    zr = np.round(z * 1000) / 1000
    full = _obs(zr, mask)
    boxed = _obs(zr, mask, (slice(40, 220), slice(100, 190)), depth_mm)
    model = BodyModel(BodyDims(1.75))
    fit = Fitter(model)
    f = F_FULL / STRIDE
    # axes from inside the mask out to beyond the box: rightwards (onto the nearer surface at u >= 230)
    # and downwards-left (over the wall)
    pts = []
    for (u1, v1), (u2, v2) in (((150, 120), (250, 130)), ((140, 150), (50, 232)), ((150, 90), (205, 40))):
        pts.append((_user((u1 - 159.75) / f * 2.6, (v1 - 119.75) / f * 2.6, 2.6),
                    _user((u2 - 159.75) / f * 2.6, (v2 - 119.75) / f * 2.6, 2.6)))
    A = np.array([p[0] for p in pts])
    E = np.array([p[1] for p in pts])
    S1, p1, d1, g1 = fit._sil(full, A, E)
    S2, p2, d2, g2 = fit._sil(boxed, A, E)
    assert np.array_equal(p1, p2) and np.allclose(S1, S2)
    px1, px2 = d1 * f / 2.6, d2 * f / 2.6
    assert np.all(np.abs(px1 - px2) <= 0.06 * px1 + 1.0), (px1, px2)
    kept_end = [k for k in range(len(p1)) if px1[k] > 3]
    assert len(kept_end) >= 2 and len(S1) < 3 * len(pts)          # some hidden, some over the background
    n1 = np.linalg.norm(g1, axis=1)
    kept_end = [k for k in kept_end if n1[k] > 0.3]                # where the transform has a slope (not a ridge)
    cos = np.sum(g1[kept_end] * g2[kept_end], axis=1) / (n1[kept_end] * np.linalg.norm(g2[kept_end], axis=1))
    assert np.all(cos > math.cos(math.radians(15))), cos


def _surface(model, s, parts, n=40, seed=0):
    A, E, ex, ey = model.parts(s)
    rng = np.random.default_rng(seed)
    X = []
    for p in parts:
        ang = rng.uniform(-1.2, 1.2, n) + math.pi          # the side facing the camera (-z in the user frame)
        t = rng.uniform(0, 1, n)[:, None]
        X.append(A[p] + t * (E[p] - A[p]) + np.cos(ang)[:, None] * model.ra[p] * ex[p] +
                 np.sin(ang)[:, None] * model.rb[p] * ey[p])
    return np.concatenate(X)


def _user_obs(X):
    mask = np.ones((240, 320), bool)
    z = np.full((240, 320), 2.5, np.float32)
    return Observation.build(X, mask, z, F_FULL, 319.5, 239.5, STRIDE, np.eye(3), np.zeros(3))


def _tilt_deg(s):
    return math.degrees(math.acos(np.clip(s.R[1, 2], -1.0, 1.0)))


def test_the_tilt_prior_stands_up_a_root_no_point_holds():
    """Points on the trunk above the hips, the neck and the arms only (the hips and legs behind a chair), the
    fit started with the root leant 25° sideways and the pelvis turned back so that the trunk is where the
    points are: every point is explained either way, so without the prior the root stays leant (and the
    lumbar joint turned); with the tracker's weight the root stands within 5° of upright and the lumbar
    joint within 5° of rest."""
    model = BodyModel(BodyDims(1.75))
    truth = BodyState(np.array([0.0, 0.93, 2.5]), yaw_rotation(0.0))
    names = [p[0] for p in PARTS]
    upper = [names.index(n) for n in ("pelvis", "chest", "neck", "upper_arm.L", "upper_arm.R", "forearm.L",
                                      "forearm.R")]
    obs = _user_obs(_surface(model, truth, upper))
    start = truth.copy()
    lean = _skew_exp(np.array([0.0, 0.0, math.radians(25.0)]))
    start.R = lean @ truth.R
    start.L[B["pelvis"]] = start.R.T @ truth.R @ truth.L[B["pelvis"]]
    tilts, turns = {}, {}
    for w in (0.0, ROOT_TILT_WEIGHT):
        s, *_ = Fitter(model, tilt_weight=w).fit(obs, start.copy(), 30)
        tilts[w] = _tilt_deg(s)
        turns[w] = math.degrees(np.linalg.norm(rotvecs(s.L[B["pelvis"]][None])[0]))
    assert tilts[0.0] > 20.0 and tilts[ROOT_TILT_WEIGHT] < 5.0, tilts
    assert turns[0.0] > 20.0 and turns[ROOT_TILT_WEIGHT] < 5.0, turns          # the lumbar joint back to rest


def test_the_tilt_prior_leaves_the_joints_the_legs_points_hold():
    """All parts' points, of a person whose root leans 12° (the legs with it): with the prior the fit's hip
    and knee joints lie within 2.5 cm of the fit's without it, and within 5 cm of the truth.  (The root's
    own tilt the points hold only weakly: the prior stands it up and the thighs' ball joints take the lean,
    so the joints the points show stay.)"""
    model = BodyModel(BodyDims(1.75))
    truth = BodyState(np.array([0.0, 0.93, 2.5]), _skew_exp(np.array([0.0, 0.0, math.radians(12.0)])) @
                      yaw_rotation(0.0))
    obs = _user_obs(_surface(model, truth, range(len(PARTS)), n=30))
    _G, P_true = model.fk(truth)
    fitted = {}
    for w in (0.0, ROOT_TILT_WEIGHT):
        s, *_ = Fitter(model, tilt_weight=w).fit(obs, truth.copy(), 15)
        fitted[w] = model.fk(s)[1]
    for j in ("Hip", "Hip.L", "Hip.R", "Knee.L", "Knee.R"):
        assert np.linalg.norm(fitted[ROOT_TILT_WEIGHT][J[j]] - fitted[0.0][J[j]]) < 0.025, j
        assert np.linalg.norm(fitted[ROOT_TILT_WEIGHT][J[j]] - P_true[J[j]]) < 0.05, j


def test_a_joint_is_seen_by_the_half_of_a_limb_at_it_and_a_leg_no_surer_below_than_at_a_joint():
    """All parts' points but the right forearm's half at the wrist and the right hand's: the right elbow keeps
    its confidence, the right wrist's falls below 0.5 (a forearm seen only at the elbow does not show where
    the wrist is).  The left thigh's and shin's points gone, the foot's kept: the left ankle and foot are no
    surer than the unseen knee (the foot's own points would give them 1)."""
    tr = SkeletonTracker(smooth=False)
    tr._ensure_model(1.75)
    m = tr.model
    s = BodyState(np.array([0.0, 0.93, 2.5]), yaw_rotation(0.0))
    names = [p[0] for p in PARTS]
    keep = [i for i, n in enumerate(names) if n not in ("hand.R", "thigh.L", "shin.L")]
    X = _surface(m, s, keep, n=80, seed=1)
    A, E, ex, ey = m.parts(s)
    fore = names.index("forearm.R")
    t = (X - A[fore]) @ (E[fore] - A[fore]) / np.sum((E[fore] - A[fore]) ** 2)
    from waldo.capture.body.fit import nearest_part
    part, r, _d, _dn = nearest_part(X, A, E, ex, ey, m.ra, m.rb)
    drop = (part == fore) & (t >= 0.5)
    X, part, r = X[~drop], part[~drop], r[~drop]
    obs = _user_obs(X)
    G, P = m.fk(s)
    # the points one in ten of the mask's pixels: each part fully in view gives more than its share
    conf, body, _sup = tr._confidence(obs, s, part, np.abs(r), 1.0, 10 * len(X), G, P)
    assert body > 0.9
    assert conf[J["Elbow.R"]] > 0.9 and conf[J["Wrist.R"]] < 0.5, conf
    assert conf[J["Elbow.L"]] > 0.9 and conf[J["Wrist.L"]] > 0.9
    assert conf[J["Knee.L"]] < 0.3 and conf[J["Ankle.R"]] > 0.9 and conf[J["Foot.R"]] > 0.9
    for j in ("Ankle.L", "Foot.L"):
        assert conf[J[j]] <= conf[J["Knee.L"]] + 1e-12


@pytest.mark.parametrize("seed", range(4))
def test_the_compiled_hidden_share_is_the_numpy_one(seed):
    """numba's loop (capture/body/compiled.py) against the numpy expressions, exactly: random occluders,
    masks, invalid pixels and joints (some off the image, one behind the camera), the floor known or not,
    in the whole image and in a box with the whole image's depth in millimetres or metres."""
    from waldo.capture.body.compiled import kernels
    if kernels() is None:
        pytest.skip("numba is not installed")
    rng = np.random.default_rng(seed)
    z, mask = _scene(floor=True)
    for _ in range(4):
        r, c = rng.integers(0, 200), rng.integers(0, 280)
        z[r:r + rng.integers(10, 60), c:c + rng.integers(10, 60)] = rng.uniform(1.0, 3.0)
        mask[rng.integers(0, 200):, rng.integers(0, 280):][:20, :20] = True
    z[rng.random(z.shape) < 0.05] = np.nan
    z = np.round(z * 1000) / 1000
    depth_mm = np.zeros((480, 640), np.uint16)
    depth_mm[::STRIDE, ::STRIDE] = np.nan_to_num(np.round(z * 1000), nan=0).astype(np.uint16)
    depth_m = depth_mm.astype(np.float32) / 1000
    joints = np.array([_user(x, y, d) for x, y, d in zip(rng.uniform(-1.5, 1.5, 30), rng.uniform(-1.0, 1.0, 30),
                                                          rng.uniform(-0.5, 4.0, 30))])
    radii = rng.uniform(0.01, 0.2, 30)
    box = (slice(30, 200), slice(60, 250))
    for obs in (_obs(z, mask), _obs(z, mask, box, depth_mm), _obs(z, mask, box, depth_m), _obs(z, mask, box)):
        for known in (True, False):
            a = hidden_share(obs, joints, radii, known, compiled=True)
            b = hidden_share(obs, joints, radii, known, compiled=False)
            assert np.array_equal(a, b), np.flatnonzero(a != b)
            assert 0 < np.count_nonzero(a) < len(a)


def test_a_board_hiding_the_legs_and_a_hand_at_a_fresh_start():
    """A person 2.9 m away holding the right arm out, a 0.8 m high board 0.6 m in front of them hiding the legs
    and the hanging left hand (a scene nothing was tuned on; ``bench/body_occlusion.py 300 24 panel`` runs 24
    noise seeds): from the first frame the left wrist is where it hangs (within 5 cm), not laid across the
    chest onto the raised arm, and no joint more than 15 cm off is reported above 0.5."""
    from waldo.capture.rgbd.frames import Intrinsics, RGBDFrame
    from waldo.render.body import BodyShape
    from waldo.render.person import PersonRenderer, PersonScene
    from waldo.render.poses import LIBRARY, place
    intr = {"fx": 525.0, "fy": 525.0, "cx": 320.0, "cy": 240.0, "width": 640, "height": 480}
    sc = PersonScene([place(LIBRARY["raise_side_R"], 0.0, 2.9)] * 2, model=BodyShape(), camera_height=1.0,
                     pitch_deg=0.0, wall_y=3.9, seed=300, intrinsics=intr,
                     furniture=[((1.0, 0.05, 0.8), (0.1, 2.3, 0.4), 0.0)])
    tr = SkeletonTracker(smooth=False)
    with PersonRenderer(sc) as r:
        for k in range(2):
            f = r.frame(k)
            e = tr.update(RGBDFrame(f.color, f.depth, f.timestamp, k, Intrinsics(525.0, 525.0, 320.0, 240.0, 640, 480)))
            err = np.linalg.norm(e.raw_user - np.array(f.truth["body"]["joints_user"]), axis=1)
            assert e.status == "tracked" and err[J["Wrist.L"]] < 0.05, err[J["Wrist.L"]]
            assert np.all(e.confidence[err > 0.15] <= 0.5)
