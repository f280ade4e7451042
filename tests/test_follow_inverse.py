"""mapping.inverse: bone pose -> element readings, checked by composing the forward binding with scipy."""
import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from waldo.mapping.inverse import element_targets, limit_range, slot_angles
from waldo.mapping.movable import is_motor

RNG = np.random.default_rng(7)


def _wxyz(rot):
    x, y, z, w = rot.as_quat()
    return [w, x, y, z]


def _forward(conf, values, offsets, bone):
    """R = R_o0(θ0)·R_o1(θ1)·... with θ = Σ sign·scale·(v − offset) per slot (docs/formats.md), by scipy."""
    order = conf["rotation_orders"][bone]
    ang = [0.0] * len(order)
    for b in conf["bindings"]:
        if b["bone"] == bone and b["channel"] == "rot":
            ang[b["slot"]] += b["sign"] * b["scale"] * (values[b["element"]] - offsets.get(b["element"], 0.0))
    return Rotation.from_euler(order.upper(), ang, degrees=True)


@pytest.mark.parametrize("order", ["zyx", "xyz", "yzx", "xyx", "zxz"])
def test_three_slot_orders_compose_back_to_the_rotation(order):
    for _ in range(40):
        rot = Rotation.random(random_state=RNG.integers(1 << 30))
        ang = slot_angles(order, _wxyz(rot))
        back = Rotation.from_euler(order.upper(), ang, degrees=True)
        assert (back.inv() * rot).magnitude() < 1e-6


@pytest.mark.parametrize("order", ["x", "z", "zx", "yz"])
def test_short_orders_recover_angles_in_their_reach(order):
    for _ in range(30):
        want = RNG.uniform(-170, 170, len(order))
        rot = Rotation.from_euler(order.upper(), want, degrees=True)
        got = slot_angles(order, _wxyz(rot), near=want + RNG.uniform(-60, 60, len(order)))
        back = Rotation.from_euler(order.upper(), got, degrees=True)
        assert (back.inv() * rot).magnitude() < 1e-6


def test_the_nearest_equivalent_is_taken():
    rot = Rotation.from_euler("X", 270, degrees=True)       # the same rotation as -90
    assert slot_angles("x", _wxyz(rot), near=[250.0])[0] == pytest.approx(270.0)
    assert slot_angles("x", _wxyz(rot), near=[-80.0])[0] == pytest.approx(-90.0)
    # a Tait-Bryan triple with the middle angle beyond 90°: the other solution is nearer the motors
    want = np.array([30.0, 120.0, -40.0])
    rot = Rotation.from_euler("ZYX", want, degrees=True)
    assert np.allclose(slot_angles("zyx", _wxyz(rot), near=want + 3), want, atol=1e-6)


CONF = {"name": "C", "bones": ["A", "B"], "rotation_orders": {"A": "zx", "B": "x"},
        "bindings": [
            {"element": "large1", "bone": "A", "channel": "rot", "axis": "z", "slot": 0, "sign": -1, "scale": 2.0},
            {"element": "medium1", "bone": "A", "channel": "rot", "axis": "x", "slot": 1, "sign": 1, "scale": 0.5},
            {"element": "large2", "bone": "B", "channel": "rot", "axis": "x", "slot": 0, "sign": 1, "scale": 1.0},
            {"element": "gyro1", "bone": "B", "channel": "rot", "axis": "x", "slot": 0, "sign": 1, "scale": 1.0},
            {"element": "ultrasonic1", "bone": "A", "channel": "loc", "axis": "y", "sign": 1, "scale": 1.0}]}


def test_targets_reproduce_the_pose_through_the_forward_binding():
    offsets = {"large1": 12.0, "medium1": -30.0, "large2": 5.0, "gyro1": 100.0}
    current = {"large1": 40.0, "medium1": 0.0, "large2": 0.0, "gyro1": 110.0}     # the gyro now gives +10°
    pose = {"A": Rotation.from_euler("ZX", [35.0, -20.0], degrees=True), "B": Rotation.from_euler("X", [50.0],
                                                                                                    degrees=True)}
    inv = element_targets(CONF, {b: {"rot": _wxyz(r), "loc": [0, 0.2, 0]} for b, r in pose.items()},
                          offsets, current)
    assert sorted(inv.targets) == ["large1", "large2", "medium1"]
    assert sorted(inv.by_hand) == [("A", "ultrasonic1"), ("B", "gyro1")]
    values = dict(current, **inv.targets)
    for bone, rot in pose.items():
        assert (_forward(CONF, values, offsets, bone).inv() * rot).magnitude() < 1e-6
    assert inv.targets["large2"] == pytest.approx(5.0 + 40.0)         # 50° less the gyro's 10°
    assert inv.targets["large1"] == pytest.approx(12.0 + 35.0 / -2.0)
    assert not inv.missing and element_targets(CONF, {}, offsets).missing == ["A", "B"]
    loc_motor = dict(CONF, bindings=[{"element": "large9", "bone": "A", "channel": "loc", "axis": "y", "sign": -1,
                                      "scale": 0.0005}])                 # m/deg: a motor driving a location
    assert element_targets(loc_motor, {"A": {"loc": [0, 0.045, 0]}}, {"large9": 3.0}).targets == \
        {"large9": pytest.approx(3.0 - 90.0)}
    assert element_targets(loc_motor, {"A": {"rot": [1, 0, 0, 0]}}).by_hand == [("A", "large9")]   # no loc sent


def test_limit_range_follows_sign_and_scale():
    b = {"sign": -1, "scale": 2.0}
    lo, hi = limit_range(b, 10.0, -30.0, 45.0)                  # θ = -2 (v - 10)
    assert (lo, hi) == (pytest.approx(10 - 22.5), pytest.approx(10 + 15.0))
    assert limit_range({"sign": 1, "scale": 0.5}, 0.0, None, 45.0) == (None, pytest.approx(90.0))
    assert is_motor("large3") and is_motor("medium1") and not is_motor("gyro1") and not is_motor("hip.x")
