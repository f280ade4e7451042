"""Pose distance, amount of work, completion time and notice (Lamberti et al. 2018, §5.3, eqs. 8–10).

Expected values come from the paper's definitions worked by hand, from scipy
(Rotation.magnitude, as_euler, trapezoid) and from brute-force sums.
"""
import numpy as np
import pytest
from scipy.integrate import trapezoid
from scipy.spatial.transform import Rotation

from waldo.mapping import indicators as ind
from waldo.mapping.errors import MappingError

RNG = np.random.default_rng(7)


def _quat_wxyz(r):
    x, y, z, w = r.as_quat().T
    return np.stack([w, x, y, z], -1)


def test_geodesic_angle_is_scipy_magnitude_of_the_relative_rotation():
    a, b = Rotation.random(200, random_state=1), Rotation.random(200, random_state=2)
    got = ind.geodesic_angles_deg(a.as_matrix(), b.as_matrix())
    assert np.allclose(got, np.degrees((a.inv() * b).magnitude()), atol=1e-7)
    # quaternions (Blender's w, x, y, z order, either sign) give the same angles
    assert np.allclose(ind.geodesic_angles_deg(_quat_wxyz(a), -_quat_wxyz(b)), got, atol=1e-7)


def test_geodesic_angle_is_accurate_near_0_and_180_degrees():
    axis = np.array([0.3, -0.5, 0.8]) / np.linalg.norm([0.3, -0.5, 0.8])
    for deg in (1e-6, 1e-3, 90.0, 179.999, 180.0):
        r = Rotation.from_rotvec(np.radians(deg) * axis).as_matrix()[None]
        assert ind.geodesic_angles_deg(np.eye(3)[None], r)[0] == pytest.approx(deg, abs=1e-6)


def test_euler_variant_is_norm_of_scipy_xyz_euler_differences():
    a, b = Rotation.random(100, random_state=3), Rotation.random(100, random_state=4)
    # Blender's 'XYZ' order is R = Rz·Ry·Rx: scipy's extrinsic "xyz"
    ea, eb = a.as_euler("xyz", degrees=True), b.as_euler("xyz", degrees=True)
    assert np.allclose(ind.euler_xyz_deg(a.as_matrix()), ea, atol=1e-6)
    assert np.allclose(ind.euler_angles_deg(a.as_matrix(), b.as_matrix()),
                       np.linalg.norm(ea - eb, axis=1), atol=1e-6)
    # and it differs from the geodesic angle: 170° then −170° about x is 20° apart, Euler says 340°
    ra = Rotation.from_euler("x", 170, degrees=True).as_matrix()[None]
    rb = Rotation.from_euler("x", -170, degrees=True).as_matrix()[None]
    assert ind.geodesic_angles_deg(ra, rb)[0] == pytest.approx(20)
    assert ind.euler_angles_deg(ra, rb)[0] == pytest.approx(340)


def test_euler_decomposition_at_gimbal_lock_rebuilds_the_matrix():
    for y in (90.0, -90.0):
        m = Rotation.from_euler("xyz", [37.0, y, 0.0], degrees=True).as_matrix()[None]
        e = ind.euler_xyz_deg(m)[0]
        assert e[1] == pytest.approx(y)
        assert np.allclose(Rotation.from_euler("xyz", e, degrees=True).as_matrix(), m[0], atol=1e-9)


def _three_bone_poses():
    """Rest at the origin unrotated; the target moves the bones 1, 2, 3 m and turns them 90°, 30°, 60°."""
    rest = (np.zeros((3, 3)), np.tile(np.eye(3), (3, 1, 1)))
    target_rot = Rotation.from_euler("z", np.array([90, 30, 60])[:, None], degrees=True)
    target = (np.array([[1.0, 0, 0], [0, 2.0, 0], [0, 0, 3.0]]), target_rot.as_matrix())
    return rest, target, target_rot


def test_hand_built_three_bone_pose_distance():
    rest, target, target_rot = _three_bone_poses()
    # halfway in position (Σδ = 0.5 + 1 + 1.5 = 3 of Δ = 6); bone 0 turned fully, 1 and 2 not
    # (Σθ = 0 + 30 + 60 = 90 of Θ = 180)
    cur_rot = Rotation.from_euler("z", np.array([90, 0, 0])[:, None], degrees=True).as_matrix()
    current = (target[0] / 2, cur_rot)
    pd = ind.pose_distance(current, target, rest)
    assert (pd.delta_norm, pd.theta_norm) == (pytest.approx(6.0), pytest.approx(180.0))
    assert pd.position == pytest.approx(50.0) and pd.rotation == pytest.approx(50.0)
    assert pd.D == pytest.approx(50.0)
    # eq. (8) written out: D = ½ Σ (δ_i/Δ + θ_i/Θ)
    assert pd.D == pytest.approx(100 * 0.5 * sum(d / 6 + t / 180 for d, t in zip([.5, 1, 1.5], [0, 30, 60])))
    # positions on target, rotations still at rest: D = ½(0 + 100)
    assert ind.pose_distance((target[0], rest[1]), target, rest).D == pytest.approx(50.0)
    # rotations on target, positions halfway: D = ½(50 + 0)
    assert ind.pose_distance((target[0] / 2, target[1]), target, rest).D == pytest.approx(25.0)


def test_D_is_100_at_rest_and_0_at_target_for_random_poses():
    n = 12
    rest = (RNG.normal(size=(n, 3)), Rotation.random(n, random_state=5).as_matrix())
    target = (RNG.normal(size=(n, 3)), Rotation.random(n, random_state=6).as_matrix())
    for angle in ind.ANGLES:
        assert ind.pose_distance(rest, target, rest, angle).D == pytest.approx(100.0)
        at = ind.pose_distance(target, target, rest, angle)
        assert at.D == pytest.approx(0.0, abs=1e-9) and at.position == pytest.approx(0.0)


def test_zero_normaliser_drops_its_term_without_averaging():
    rest, target, _ = _three_bone_poses()
    # target differs from rest in rotation only: Δ = 0, D is the rotation term alone
    rot_only = (rest[0], target[1])
    current = (rest[0] + 5.0, Rotation.from_euler("z", np.array([45, 30, 60])[:, None], degrees=True).as_matrix())
    pd = ind.pose_distance(current, rot_only, rest)
    assert pd.delta_norm == 0 and pd.position is None
    assert pd.D == pd.rotation == pytest.approx(100 * 45 / 180)
    # position only: Θ = 0, D = Σδ/Δ
    loc_only = (target[0], rest[1])
    pd = ind.pose_distance((target[0] / 4, target[1]), loc_only, rest)
    assert pd.rotation is None and pd.D == pytest.approx(75.0)
    # float noise is no displacement
    noisy = (rest[0] + 1e-9, rest[1])
    assert ind.normalisers(rest, noisy) == (0.0, 0.0)
    with pytest.raises(MappingError, match="rest pose"):
        ind.pose_distance(current, rest, rest)


def test_bad_poses_are_refused():
    with pytest.raises(MappingError, match="3×3"):
        ind.as_pose((np.zeros((2, 3)), np.zeros((2, 3))))
    with pytest.raises(MappingError, match="bones"):
        ind.bone_distances((np.zeros((2, 3)), np.tile(np.eye(3), (2, 1, 1))),
                           (np.zeros((3, 3)), np.tile(np.eye(3), (3, 1, 1))))
    a = ind.Pose(np.zeros((2, 3)), np.tile(np.eye(3), (2, 1, 1)), ("A", "B"))
    with pytest.raises(MappingError, match="different bones"):
        ind.bone_distances(a, ind.Pose(a.positions, a.rotations, ("B", "A")))
    with pytest.raises(MappingError, match="angle"):
        ind.bone_distances(a, a, angle="manhattan")


def test_amount_of_work_of_a_linear_decrease():
    # D falls linearly from 100 % to 0 % in 10 s, then stays: the minimum is reached at T = 10 s,
    # and the average of a linear ramp is its midpoint, 50 %
    t = np.arange(0, 15.25, 0.25)
    d = np.clip(100 * (1 - t / 10), 0, None)
    assert ind.time_of_minimum(t, d) == pytest.approx(10.0)
    assert ind.amount_of_work(t, d) == pytest.approx(50.0)
    # over [0, 5]: (100 + 50)/2; T between samples interpolates; a later start shifts t = 0
    assert ind.amount_of_work(t, d, T=5) == pytest.approx(75.0)
    assert ind.amount_of_work(t, d, T=5.1) == pytest.approx((100 + 100 * (1 - 5.1 / 10)) / 2)
    assert ind.amount_of_work(t + 3, d, start_s=3) == pytest.approx(50.0)
    # T beyond the last sample holds the last value: 15 s of ramp-then-0 then 5 s more of 0
    assert ind.amount_of_work(t, d, T=20) == pytest.approx(50.0 * 10 / 20)


def test_amount_of_work_matches_scipy_trapezoid_and_a_fine_riemann_sum():
    t = np.sort(RNG.uniform(0, 30, 80))
    t[0] = 0.0
    d = 100 * np.exp(-t / 8) + RNG.uniform(0, 5, t.size)
    T = ind.time_of_minimum(t, d)
    k = t <= T
    assert ind.amount_of_work(t, d) == pytest.approx(trapezoid(d[k], t[k]) / T)
    fine = np.linspace(0, T, 400001)
    assert ind.amount_of_work(t, d) == pytest.approx(np.mean(np.interp(fine, t, d)), rel=1e-4)
    assert ind.amount_of_work([0.0, 1.0], [40.0, 0.0], T=0) == pytest.approx(40.0)


def test_completion_time_and_notice():
    assert ind.completion_time(12.5, [20.0, 47.25, 33.0]) == pytest.approx(34.75)
    with pytest.raises(MappingError):
        ind.completion_time(0, [])
    with pytest.raises(MappingError):
        ind.completion_time(50, [10, 20])
    t = np.arange(0, 11.0)
    d = 100 * (1 - t / 10)                       # 100, 90, ..., 10, 0
    assert ind.notice_time(t, d) == pytest.approx(9.0)      # paper: D ≤ 10 % ("to or below")
    assert ind.notice_time(t, d, ind.ORIGINAL_NOTICE_PERCENT) == pytest.approx(8.0)
    assert ind.notice_time(t, d + 50) is None
    with pytest.raises(MappingError, match="backwards"):
        ind.notice_time([0, 2, 1], [1, 2, 3])


def test_log_csv_round_trip_and_original_style():
    rows = [(0.25 * k, 100 - 3.5 * k) for k in range(9)]
    t, d = ind.parse_log(ind.format_log(rows))
    assert np.allclose(t, [r[0] for r in rows]) and np.allclose(d, [r[1] for r in rows])
    t, d = ind.parse_log("t;D\n0;100\n0,25;87,5\n0,5;12,25\n")
    assert list(t) == [0, 0.25, 0.5] and list(d) == [100, 87.5, 12.25]
    with pytest.raises(MappingError, match="line 3"):
        ind.parse_log("t_s,D_percent\n0,100\nx,y\n", "log.csv")
    with pytest.raises(MappingError, match="no t,D rows"):
        ind.parse_log("", "empty.csv")
