"""The articulated fit's pieces (capture/body/fit.py, tracker.py) against independent computations.

* the capsule residual table (one matrix product per table, float32 for a frame's points; numba's loops and
  numpy's expressions) against the signed surface distance taken point by point, part by part, in float64,
  from its definition;
* the compiled Jacobian against numpy's, and both against finite differences of the residuals;
* the limb recovery (tracker._recover_limbs): an arm is re-aimed only at a hand extremity the fitted
  model does not already cover;
* the extremity graph's step near the camera, against the renderer's true hand and the finer graph;
* a joint's confidence: an arm's points on the trunk's surface are not its support.
"""
import numpy as np
import pytest

from waldo.capture.body.fit import (BodyModel, BodyState, Observation, nearest_offsets, nearest_part,
                                    part_residuals, yaw_rotation)
from waldo.capture.body.skeleton import PARTS, BodyDims
from waldo.capture.body.tracker import INLIER_M, SkeletonTracker, J


def _surface_distance(x, a, e, ex, ey, ra, rb):
    """The signed distance of the point ``x`` to an elliptic segment from ``a`` to ``e`` (cross-section axes
    ``ex``, ``ey``; radii ``ra``, ``rb``; rounded ends of radius (ra + rb)/2), as fit.py's docstring defines it:
    |d|·(1 − 1/ρ), d the offset from the nearest axis point, ρ its elliptic norm."""
    u = (e - a) / np.linalg.norm(e - a)
    s = float((x - a) @ u)
    t = min(max(s, 0.0), float(np.linalg.norm(e - a)))
    d = x - (a + t * u)
    rho = np.sqrt((d @ ex / ra) ** 2 + (d @ ey / rb) ** 2 + ((s - t) / (0.5 * (ra + rb))) ** 2)
    return np.linalg.norm(d) * (1.0 - 1.0 / rho), t


@pytest.mark.parametrize("seed", [0, 1])
def test_the_residual_table_is_the_surface_distance_in_float64_and_float32(seed):
    rng = np.random.default_rng(seed)
    model = BodyModel(BodyDims(float(rng.uniform(1.5, 1.95)), 1.0, 1.0, float(rng.uniform(0.9, 1.15))))
    s = BodyState(np.array([rng.uniform(-0.5, 0.5), 0.95, rng.uniform(1.5, 3.5)]), yaw_rotation(rng.uniform(-1, 1)))
    A, E, ex, ey = model.parts(s)
    # points on and near every part's surface (within 15 cm), and a few far off
    X = []
    for p in range(len(PARTS)):
        for _ in range(20):
            t = rng.uniform(-0.1, 1.1)
            ang = rng.uniform(0, 2 * np.pi)
            radial = (np.cos(ang) * model.ra[p] * ex[p] + np.sin(ang) * model.rb[p] * ey[p])
            X.append(A[p] + t * (E[p] - A[p]) + radial * rng.uniform(0.7, 1.5))
    X = np.array(X + list(s.t + rng.normal(0, 0.6, (40, 3))))
    want = np.array([[_surface_distance(x, A[p], E[p], ex[p], ey[p], model.ra[p], model.rb[p])[0]
                      for p in range(len(PARTS))] for x in X])
    r64, t64 = part_residuals(X, A, E, ex, ey, model.ra, model.rb)
    assert r64.dtype == np.float64
    assert np.abs(r64 - want).max() < 1e-7            # 0.1 micrometre (the table adds 1e-9 against 0 / 0)
    near = np.abs(want) < 0.15                      # what the fit uses (farther points are outliers)
    for compiled in (True, False):                  # numba's loops (capture/body/compiled.py) and numpy's table
        r32, t32 = part_residuals(X.astype(np.float32), A, E, ex, ey, model.ra, model.rb, compiled=compiled)
        assert r32.dtype == np.float32 and t32.shape == r32.shape
        assert np.abs(r32 - want)[near].max() < 1e-5     # 10 micrometres
        assert np.abs(r32 - want).max() < 1e-4
        assert np.array_equal(np.argmin(np.abs(r32), axis=1)[near.any(axis=1)],
                              np.argmin(np.abs(want), axis=1)[near.any(axis=1)])
        assert np.abs(t32 - t64).max() < 1e-5
        # the step's per-point reduction: the nearest part, its residual, the offset from its axis
        part, r, d, dn = nearest_part(X.astype(np.float32), A, E, ex, ey, model.ra, model.rb, compiled=compiled)
        rows = near.any(axis=1)
        assert np.array_equal(part[rows], np.argmin(np.abs(want), axis=1)[rows])
        assert np.abs(r - want[np.arange(len(X)), part]).max() < 1e-4
        d64, dn64 = nearest_offsets(X, A, E, t64, part)
        assert np.abs(d - d64).max() < 1e-5 and np.abs(dn - dn64).max() < 1e-5


@pytest.mark.parametrize("seed", [0, 1])
def test_the_compiled_jacobian_is_numpys_and_both_are_the_residuals_derivative(seed):
    """Fitter._jacobian (numba, capture/body/compiled.py) equals its numpy form on a bent pose; and its data
    columns are the derivative of the residual under Fitter.apply: a point off a part with a round section
    moves its residual by J·δ for a small step δ (on an elliptic section the offset's direction, which the
    fit takes as the gradient, is not the distance's gradient)."""
    from waldo.capture.body.fit import DOFS, Fitter, _skew_exp, nearest_offsets, rot_x
    from waldo.capture.body.skeleton import BONES
    rng = np.random.default_rng(seed)
    model = BodyModel(BodyDims(1.75, 1.0, 1.0, 1.0))
    fitter = Fitter(model)
    s = BodyState(np.array([0.1, 0.93, 2.5]), yaw_rotation(0.3))
    for i, b in enumerate(BONES):                   # ball joints turned, elbows and knees bent, within limits
        if b[4] == "ball":
            s.L[i] = _skew_exp(rng.normal(0, 0.25, 3)) @ s.L[i]
        elif b[4] == "hinge":
            s.hinge[i] = -0.5 if b[0].startswith("forearm") else 0.4 if b[0].startswith("shin") else 0.0
            s.L[i] = rot_x(s.hinge[i])
    s = fitter.apply(s, np.zeros(len(DOFS)))         # the feet levelled, as every step leaves them
    G, P = model.fk(s)
    A, E, ex, ey = model.parts(s, G, P)
    n = 400
    X = (s.t + rng.normal(0, [0.25, 0.5, 0.12], (n, 3))).astype(np.float32)
    g = rng.normal(0, 1, (n, 3)).astype(np.float32)
    g /= np.linalg.norm(g, axis=1)[:, None]
    part = rng.integers(0, len(PARTS), n)
    sign = np.where(rng.uniform(size=n) < 0.8, -1.0, 1.0).astype(np.float32)
    Jc = fitter._jacobian(X, g, part, sign, G, P, s, compiled=True)
    Jn = fitter._jacobian(X, g, part, sign, G, P, s, compiled=False)
    assert Jc.shape == Jn.shape == (n, len(DOFS)) and Jc.dtype == np.float32
    assert np.abs(Jc - Jn).max() < 2e-6 * max(1.0, np.abs(Jn).max())
    # finite differences: points on round parts' surfaces, their own part's residual (not the feet's: a step
    # levels them, which the Jacobian, moving them rigidly with the shank, leaves out)
    round_parts = [p for p in range(len(PARTS)) if abs(model.ra[p] - model.rb[p]) < 1e-9 and
                   not PARTS[p][0].startswith("foot")]
    assert round_parts
    Xs, ps = [], []
    for p in round_parts:
        for _ in range(5):
            ang = rng.uniform(0, 2 * np.pi)
            Xs.append(A[p] + rng.uniform(0.2, 0.8) * (E[p] - A[p]) + 1.3 * model.ra[p] *
                      (np.cos(ang) * ex[p] + np.sin(ang) * ey[p]))
            ps.append(p)
    Xs, ps = np.array(Xs), np.array(ps)
    r0, t0 = part_residuals(Xs, A, E, ex, ey, model.ra, model.rb)
    d, dn = nearest_offsets(Xs, A, E, t0, ps)
    J = fitter._jacobian(Xs.astype(np.float32), (d / dn[:, None]).astype(np.float32), ps,
                         -np.ones(len(Xs), np.float32), G, P, s)
    eps = 1e-4
    for k in rng.choice(len(DOFS), 12, replace=False):
        delta = np.zeros(len(DOFS))
        delta[k] = eps
        s1 = fitter.apply(s, delta)
        A1, E1, ex1, ey1 = model.parts(s1)
        r1 = part_residuals(Xs, A1, E1, ex1, ey1, model.ra, model.rb)[0][np.arange(len(Xs)), ps]
        fd = (r1 - r0[np.arange(len(Xs)), ps]) / eps
        assert np.abs(fd - J[:, k]).max() < 2e-3, (DOFS[k], np.abs(fd - J[:, k]).max())


def _tracker_at_rest():
    tr = SkeletonTracker(smooth=False)
    tr._ensure_model(1.75)
    s = BodyState(np.array([0.0, 0.93, 2.5]), yaw_rotation(0.0))
    A, E, ex, ey = tr.model.parts(s)
    rng = np.random.default_rng(3)
    X = []
    for p in range(len(PARTS)):
        for _ in range(30):
            ang = rng.uniform(0, 2 * np.pi)
            X.append(A[p] + rng.uniform(0, 1) * (E[p] - A[p]) + np.cos(ang) * tr.model.ra[p] * ex[p] +
                     np.sin(ang) * tr.model.rb[p] * ey[p])
    mask = np.zeros((240, 320), bool)
    mask[40:220, 120:200] = True
    z = np.where(mask, 2.5, np.nan).astype(np.float32)
    obs = Observation.build(np.array(X), mask, z, 525.0, 319.5, 239.5, 2, np.eye(3), np.zeros(3))
    return tr, s, obs, (A, E, ex, ey)


def test_an_arm_is_re_aimed_only_at_a_hand_extremity_the_model_does_not_cover(monkeypatch):
    tr, s, obs, (A, E, ex, ey) = _tracker_at_rest()
    _G, P = tr.model.fk(s)
    fits = []
    real_fit = tr.fitter.fit
    monkeypatch.setattr(tr.fitter, "fit", lambda o, st, it: fits.append(st) or real_fit(o, st, it))
    fore = [i for i, p in enumerate(PARTS) if p[0] == "forearm.R"][0]
    # on the right forearm's surface, half-way along it: more than 12 cm from the model's hand, yet explained
    on = 0.5 * (A[fore] + E[fore]) + tr.model.ra[fore] * ex[fore]
    assert np.linalg.norm(on - P[J["Hand.R"]]) >= 0.12
    assert _dist_to_body(on, A, E, ex, ey, tr.model) < INLIER_M
    best = np.zeros(len(obs.X))
    tr._recover_limbs(obs, s, 1.0, best, np.zeros(len(obs.X), int), {"Hand.R": on})
    assert fits == []
    # held out to the side at shoulder height: off every part's surface: the arm is tried reaching for it
    off = P[J["Shoulder.R"]] + np.array([0.55, 0.0, 0.0])
    assert _dist_to_body(off, A, E, ex, ey, tr.model) > 0.2
    tr._recover_limbs(obs, s, 1.0, best, np.zeros(len(obs.X), int), {"Hand.R": off, "Hand.L": on})
    assert len(fits) == 1
    _G, P2 = tr.model.fk(fits[0])
    assert np.linalg.norm(P2[J["Hand.R"]] - off) < np.linalg.norm(P[J["Hand.R"]] - off) - 0.2


def _dist_to_body(x, A, E, ex, ey, model):
    return min(abs(_surface_distance(x, A[p], E[p], ex[p], ey[p], model.ra[p], model.rb[p])[0])
               for p in range(len(PARTS)))


def test_near_the_camera_the_extremity_graph_is_coarser_and_finds_the_same_hand():
    """1.5 m away (the hip 1.64 m from the camera) the extremity graph takes every 3rd pixel of the stride image
    (under half the nodes of every 2nd) and finds the raised hand where the finer graph does, at the renderer's
    true hand."""
    from waldo.capture.body.floor import backproject
    from waldo.capture.body.hip import _depth_m
    from waldo.capture.rgbd.frames import Intrinsics, RGBDFrame
    from waldo.render.body import BodyShape
    from waldo.render.person import PersonRenderer, PersonScene
    from waldo.render.poses import LIBRARY, place
    intr = Intrinsics(525.0, 525.0, 320.0, 240.0, 640, 480)
    sc = PersonScene([place(LIBRARY["raise_side_R"], 0.0, 1.5)] * 2, model=BodyShape(), camera_height=1.6,
                     pitch_deg=18.0, wall_y=2.6, seed=41,
                     intrinsics={"fx": 525.0, "fy": 525.0, "cx": 320.0, "cy": 240.0, "width": 640, "height": 480})
    with PersonRenderer(sc) as r:
        frames = [r.frame(k) for k in range(2)]
    tr = SkeletonTracker(smooth=False, roi=False)            # (the mask in the whole image's pixels)
    for k, f in enumerate(frames):
        e = tr.update(RGBDFrame(f.color, f.depth, f.timestamp, k, intr))
    assert e.status == "tracked"
    coarse = tr.extremity_step(e.hip.raw_cam[2])
    assert coarse == 3 and tr.extremity_step(2.5) == 2
    z = _depth_m(frames[-1].depth[::2, ::2])
    X, Y = backproject(z, 525.0, 525.0, 320.0, 240.0, 2)
    truth = np.array(frames[-1].truth["body"]["joints_user"])[J["Hand.R"]]
    found = {}
    for step in (2, coarse):
        tr.extremity_step = lambda _z, k=step: k
        found[step] = tr._extremities(e.hip.mask, e.hip, z, X, Y, tr.stature_m)["Hand.R"]
    print("hand from the truth (m), by step:", {k: round(float(np.linalg.norm(v - truth)), 3) for k, v in found.items()},
          "between the steps:", round(float(np.linalg.norm(found[coarse] - found[2])), 3))
    assert np.linalg.norm(found[coarse] - truth) < 0.08 and np.linalg.norm(found[2] - truth) < 0.08
    assert np.linalg.norm(found[coarse] - found[2]) < 0.05


def test_an_arm_laid_on_the_trunk_is_not_supported_by_the_trunks_points():
    """A joint's confidence comes from the points its parts explain.  Points on the trunk's surface that the fit
    gave to the right forearm (one it laid on the belly) do not support it; as many on the forearm's own outer
    side (more than 3 cm from the trunk) do."""
    tr, s, obs, (A, E, ex, ey) = _tracker_at_rest()
    G, P = tr.model.fk(s)
    names = [p[0] for p in PARTS]
    fore, trunk = names.index("forearm.R"), [names.index(n) for n in ("hip", "pelvis", "chest")]
    rng = np.random.default_rng(5)

    def on_part(p, side, n=60):             # points on part p's surface, facing -ex (the camera) or +/- ex
        ang = rng.uniform(-0.6, 0.6, n) + side
        t = rng.uniform(0.2, 0.8, n)[:, None]
        return (A[p] + t * (E[p] - A[p]) + np.cos(ang)[:, None] * tr.model.ra[p] * ex[p] +
                np.sin(ang)[:, None] * tr.model.rb[p] * ey[p])

    on_trunk = on_part(names.index("pelvis"), np.pi / 2)
    # the forearm's side away from the trunk: the direction from the pelvis axis to the forearm
    away = np.arctan2((P[J["Elbow.R"]] - A[1]) @ ey[fore], (P[J["Elbow.R"]] - A[1]) @ ex[fore])
    own = on_part(fore, away)
    for X in (on_trunk, own):
        trunk_d = [min(abs(_surface_distance(x, A[p], E[p], ex[p], ey[p], tr.model.ra[p], tr.model.rb[p])[0])
                       for p in trunk) for x in X]
        assert (max(trunk_d) < 0.01) if X is on_trunk else (min(trunk_d) > 0.03)
    support = {}
    for key, X in (("trunk", on_trunk), ("own", own)):
        o = Observation.build(X, obs.mask, obs.z, 525.0, 319.5, 239.5, 2, np.eye(3), np.zeros(3))
        part, best = np.full(len(X), fore), np.full(len(X), 0.01)
        conf, _body, sup = tr._confidence(o, s, part, best, 1.0, len(X), G, P)
        support[key] = sup[fore]
    # the same number of points, labelled the same: without the trunk's test both would give the same support
    assert support["own"] > 0.5 and support["trunk"] < 0.05, support


def test_legs_the_fit_left_crossed_are_uncrossed():
    """A standing person 2.5 m away, the tracker's pose given crossed legs (each thigh turned 14° inwards,
    the left ankle beyond the right): the next frame's ankles are uncrossed, within 5 cm of the renderer's;
    without the check (SkeletonTracker._uncross_legs) the fit keeps them crossed, every point explained."""
    from waldo.capture.body.fit import _skew_exp
    from waldo.capture.body.skeleton import B
    from waldo.capture.rgbd.frames import Intrinsics, RGBDFrame
    from waldo.render.body import BodyShape
    from waldo.render.person import PersonRenderer, PersonScene
    from waldo.render.poses import LIBRARY, place
    intr = Intrinsics(525.0, 525.0, 320.0, 240.0, 640, 480)
    sc = PersonScene([place(LIBRARY["rest"], 0.05, 2.5)] * 4, model=BodyShape(stature=1.72), camera_height=1.1,
                     pitch_deg=4.0, wall_y=3.6, seed=43,
                     intrinsics={"fx": 525.0, "fy": 525.0, "cx": 320.0, "cy": 240.0, "width": 640, "height": 480})
    with PersonRenderer(sc) as r:
        frames = [r.frame(k) for k in range(4)]
    truth = np.array(frames[-1].truth["body"]["joints_user"])
    ankles = [J["Ankle.L"], J["Ankle.R"]]

    def crossed(P):
        return float((P[J["Ankle.L"]] - P[J["Ankle.R"]]) @ (P[J["Hip.L"]] - P[J["Hip.R"]])) < 0

    results = {}
    for check in (True, False):
        tr = SkeletonTracker(smooth=False)
        if not check:
            tr._uncross_legs = lambda obs, s, cost, best, part: (s, cost, best, part)
        for k, f in enumerate(frames[:3]):
            tr.update(RGBDFrame(f.color, f.depth, f.timestamp, k, intr))
        s = tr.state.copy()
        for side, sign in (("L", 1.0), ("R", -1.0)):        # about the body frame's back axis (B: x left, y back)
            s.L[B[f"thigh.{side}"]] = _skew_exp(np.array([0.0, sign * np.radians(14.0), 0.0]))
        if not crossed(tr.model.fk(s)[1]):
            for side in "LR":
                s.L[B[f"thigh.{side}"]] = s.L[B[f"thigh.{side}"]].T
        assert crossed(tr.model.fk(s)[1])
        tr.state, tr._prev = s, None
        f = frames[3]
        e = tr.update(RGBDFrame(f.color, f.depth, f.timestamp, 3, intr))
        assert e.status == "tracked"
        results[check] = (crossed(e.raw_user), float(np.linalg.norm(e.raw_user[ankles] - truth[ankles], axis=1).max()))
    print("ankles (crossed, worst error m): with the check", results[True], "without", results[False])
    assert results[True][0] is False and results[True][1] < 0.05
    assert results[False][0] is True
