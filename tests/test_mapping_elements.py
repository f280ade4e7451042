"""Interface elements: element lists, ids, modes, catalog costs, weights.

The cost values are the reference tables of ``original-system.md`` §5 (the
original's ``GetAnnoyanceCost3`` and ``GetComponentRangeCost``, 0-100) divided
by 100; ranges give ``1 - range / 4 m``.  The AssignName check (§4 step 4) is
solved here with scipy's Hungarian, independently of the mapping code.
"""
from __future__ import annotations

import json

import numpy as np
import pytest
from scipy.optimize import linear_sum_assignment

from waldo.mapping.elements import load_catalog, parse_elements
from waldo.mapping.errors import MappingError
from waldo.mapping.options import WEIGHT_NAMES, MappingOptions, parse_weights

PAPER_SET = "3xlarge,1xmedium,1xultrasonic,hip"
PAPER_IDS = ["large1", "large2", "large3", "medium1", "ultrasonic1", "hip.x", "hip.y", "hip.z"]

# original-system.md §5, GetAnnoyanceCost3: ROT(x) ROT(y) ROT(z) LOC(x) LOC(y) LOC(z) LOC(L)
ANNOYANCE = {
    "large":      (0, 25, 25, 75, 75, 75, 75),
    "medium":     (25, 0, 25, 75, 75, 75, 75),
    "gyro":       (50, 50, 50, 100, 100, 100, 100),
    "ultrasonic": (75, 75, 75, 50, 25, 50, 25),
    "hip.x":      (50, 75, 75, 25, 50, 50, 25),
    "hip.y":      (75, 50, 75, 50, 25, 50, 25),
    "hip.z":      (75, 75, 50, 50, 50, 25, 25),
}
SLOTS = [("rot", "x"), ("rot", "y"), ("rot", "z"), ("loc", "x"), ("loc", "y"), ("loc", "z"), ("loc", "L")]
# original-system.md §5, GetComponentRangeCost (25 * (4 - range_m)), and the ranges it names
RANGE_COST = {"large": 0.0, "medium": 0.0, "gyro": 0.0, "ultrasonic": 36.25, "hip.x": 5.0, "hip.y": 77.5,
              "hip.z": 20.0}
RANGE_M = {"ultrasonic": 2.55, "hip.x": 3.80, "hip.y": 0.90, "hip.z": 3.20}


def key(ch):
    return ch.id if ch.type == "hip" else ch.type


# ---------------------------------------------------------------- element lists

def test_paper_element_list_gives_the_ids_in_order():
    es = parse_elements(PAPER_SET)
    assert [c.id for c in es.channels] == PAPER_IDS
    assert es.n == 8                                   # paper §4.1.2: 5 bricks + 3 hip DOFs
    assert [e.id for e in es.elements] == ["large1", "large2", "large3", "medium1", "ultrasonic1", "hip"]
    assert [c.axis for c in es.channels] == [None] * 5 + ["x", "y", "z"]
    assert {c.id for c in es.rotational} == {"large1", "large2", "large3", "medium1"}


def test_counts_accumulate_in_first_listed_order():
    es = parse_elements("1xmedium,2xlarge,1xmedium,large", mode="tui")
    assert [c.id for c in es.channels] == ["medium1", "medium2", "large1", "large2", "large3"]


@pytest.mark.parametrize("spec", ["3xl,1xm,1xus,hip", "3xLARGE, 1 x Medium ,1xsonar,HipCenter",
                                  "3*large-motor,1*mmotor,1xus,hip", "large,large,large,medium,ultrasonic,hip"])
def test_aliases_and_spelling(spec):
    assert [c.id for c in parse_elements(spec).channels] == PAPER_IDS


def test_other_types_and_aliases():
    es = parse_elements("1xgyroscope,2xir,1xlmotor", mode="tui")
    assert [c.id for c in es.channels] == ["gyro1", "infrared1", "infrared2", "large1"]
    assert {c.id for c in es.rotational} == {"gyro1", "large1"}      # paper: motors and gyros give orientation


def test_touch_is_a_command_without_channel():
    es = parse_elements("1xlarge,1xtouch,button", mode="tui")
    assert [c.id for c in es.channels] == ["large1"]
    assert [e.id for e in es.commands] == ["touch1", "touch2"]
    with pytest.raises(MappingError):
        parse_elements("2xtouch", mode="tui")           # nothing drives a DOF


def test_tui_nui_adds_the_hip_when_not_listed():
    # paper §4.1.1: in TUI+NUI the Kinect-tracked hip joins the elements automatically
    assert [c.id for c in parse_elements("2xlarge", mode="tui+nui").channels] == ["large1", "large2",
                                                                                    "hip.x", "hip.y", "hip.z"]
    assert [c.id for c in parse_elements("2xlarge", mode="tui").channels] == ["large1", "large2"]
    listed = parse_elements("hip,2xlarge", mode="tui+nui")
    assert sorted(c.id for c in listed.channels) == sorted(["large1", "large2", "hip.x", "hip.y", "hip.z"])


@pytest.mark.parametrize("spec, mode, words", [
    ("2xlarge,hip", "tui", ["hip"]),
    ("2xlarge", "nui", ["NUI"]),
    ("3xlarge,1xservo", "tui", ["servo"]),
    ("0xlarge", "tui", ["0xlarge"]),
    ("hip,hip", "tui+nui", ["hip"]),
    ("2xhip", "tui+nui", ["hip"]),
    ("3x", "tui", ["3x"]),
    ("large;medium", "tui", ["large;medium"]),
], ids=["tui-hip", "nui-bricks", "unknown", "zero", "two-hips", "2xhip", "no-type", "bad-separator"])
def test_element_list_errors(spec, mode, words):
    with pytest.raises(MappingError) as e:
        parse_elements(spec, mode=mode)
    for w in words:
        assert w in str(e.value)


def test_unknown_element_message_lists_the_known_types():
    with pytest.raises(MappingError) as e:
        parse_elements("1xlaser", mode="tui")
    for t in ("large", "medium", "gyro", "ultrasonic", "touch", "hip"):
        assert t in str(e.value)


# ---------------------------------------------------------------- costs (reference §5)

def test_annoyance_of_every_channel_equals_the_reference_table():
    es = parse_elements("1xlarge,1xmedium,1xgyro,1xultrasonic,hip")
    assert {key(c) for c in es.channels} == set(ANNOYANCE)
    for ch in es.channels:
        for (kind, axis), want in zip(SLOTS, ANNOYANCE[key(ch)]):
            assert ch.annoyance_cost(kind, axis) == pytest.approx(want / 100), (ch.id, kind, axis)


def test_range_cost_of_every_channel_equals_the_reference_table():
    es = parse_elements("1xlarge,1xmedium,1xgyro,1xultrasonic,hip")
    assert es.max_range == 4.0
    for ch in es.channels:
        assert ch.range_cost(es.max_range) == pytest.approx(RANGE_COST[key(ch)] / 100), ch.id
        if key(ch) in RANGE_M:
            assert ch.range_m == pytest.approx(RANGE_M[key(ch)])
            assert ch.range_cost(4.0) == pytest.approx(1 - RANGE_M[key(ch)] / 4.0)
        else:
            assert ch.range_m is None                 # motors and gyro: unlimited


def test_range_costs_named_in_the_brief():
    es = parse_elements(PAPER_SET)
    got = {c.id: round(c.range_cost(4.0), 6) for c in es.channels}
    assert got == {"large1": 0.0, "large2": 0.0, "large3": 0.0, "medium1": 0.0,
                   "ultrasonic1": 0.3625, "hip.x": 0.05, "hip.y": 0.775, "hip.z": 0.2}


def test_assign_name_example_by_hungarian_on_annoyance():
    """original-system.md §4 step 4: sequence LLLLxyxx against 3 L, 1 M, 1 ultrasonic and the hip."""
    es = parse_elements(PAPER_SET)
    slots = [("loc", "L")] * 4 + [("rot", "x"), ("rot", "y"), ("rot", "x"), ("rot", "x")]
    cost = np.array([[ch.annoyance_cost(k, a) for ch in es.channels] for k, a in slots])
    rows, cols = linear_sum_assignment(cost)
    chosen = [es.channels[c] for c in cols]
    assert {c.id for c in chosen[:4]} == {"ultrasonic1", "hip.x", "hip.y", "hip.z"}
    assert [cost[r, c] for r, c in zip(rows[:4], cols[:4])] == [0.25] * 4
    assert [c.type for c in chosen[4:]] == ["large", "medium", "large", "large"]
    assert cost[rows[4:], cols[4:]].sum() == 0.0
    assert cost[rows, cols].sum() == pytest.approx(1.0)


# ---------------------------------------------------------------- catalog

def test_builtin_catalog_layout():
    cat = load_catalog()
    assert cat["format"] == "waldo-elements" and cat["version"] == 1
    assert set(cat["types"]) == {"large", "medium", "gyro", "ultrasonic", "infrared", "touch", "hip"}
    assert cat["types"]["touch"]["kind"] == "command" and cat["types"]["hip"]["kind"] == "nui"
    # EV3 device type codes (lms2012 / EV3 firmware): large 7, medium 8, touch 16, ultrasonic 30, gyro 32, IR 33
    codes = {t: cat["types"][t]["ev3_device_type"] for t in ("large", "medium", "touch", "ultrasonic", "gyro",
                                                                "infrared")}
    assert codes == {"large": 7, "medium": 8, "touch": 16, "ultrasonic": 30, "gyro": 32, "infrared": 33}


def test_user_catalog_overrides_one_value(tmp_path):
    p = tmp_path / "mine.json"
    p.write_text(json.dumps({"types": {"ultrasonic": {"range_m": 2.0},
                                       "large": {"annoyance": {"rot": {"y": 10}}}}}), encoding="utf-8")
    cat = load_catalog(p)
    es = parse_elements(PAPER_SET, catalog=cat)
    us, large = es.channel("ultrasonic1"), es.channel("large1")
    assert us.range_cost(4.0) == pytest.approx(0.5)
    assert us.annoyance_cost("loc", "y") == pytest.approx(0.25)          # untouched value kept
    assert large.annoyance_cost("rot", "y") == pytest.approx(0.10)
    assert large.annoyance_cost("rot", "x") == 0.0 and large.annoyance_cost("rot", "z") == pytest.approx(0.25)
    assert load_catalog()["types"]["ultrasonic"]["range_m"] == 2.55       # the built-in is not modified


@pytest.mark.parametrize("text, words", [
    ('{"types": {"large": {"range_m": 1.0,}}}', ["line 1"]),
    ('[1, 2]', ["types"]),
    ('{"types": [1]}', ["types"]),
], ids=["not-json", "list", "types-list"])
def test_broken_catalog_is_a_mapping_error(tmp_path, text, words):
    p = tmp_path / "cat.json"
    p.write_text(text, encoding="utf-8")
    with pytest.raises(MappingError) as e:
        load_catalog(p)
    assert str(p) in str(e.value)
    for w in words:
        assert w in str(e.value)


def test_missing_catalog_is_a_mapping_error(tmp_path):
    with pytest.raises(MappingError):
        load_catalog(tmp_path / "none.json")


def test_catalog_with_a_bad_value_is_a_mapping_error(tmp_path):
    p = tmp_path / "cat.json"
    p.write_text(json.dumps({"types": {"ultrasonic": {"range_m": "far"}}}), encoding="utf-8")
    with pytest.raises(MappingError):
        es = parse_elements(PAPER_SET, catalog=load_catalog(p))
        es.channel("ultrasonic1").range_cost(es.max_range)


def test_catalog_type_without_kind_is_a_mapping_error(tmp_path):
    p = tmp_path / "cat.json"
    p.write_text(json.dumps({"types": {"servo": {"range_m": None}}}), encoding="utf-8")
    with pytest.raises(MappingError):
        parse_elements("1xservo", mode="tui", catalog=load_catalog(p))


# ---------------------------------------------------------------- weights

def test_parse_weights():
    assert parse_weights("") == {}
    assert parse_weights("node=2, coverage=0.5,") == {"node": 2.0, "coverage": 0.5}
    opts = MappingOptions(weights=parse_weights("symmetry=0"))
    assert set(opts.weights) == set(WEIGHT_NAMES) and len(WEIGHT_NAMES) == 7     # paper §4.2: seven metrics
    assert opts.weights["symmetry"] == 0.0 and opts.weights["node"] == 1.0


@pytest.mark.parametrize("text, words", [
    ("node", ["node", "name=value"]),
    ("speed=1", ["speed"]),
    ("node=abc", ["abc"]),
    ("node=-1", ["node"]),
    ("node=nan", ["node"]),
])
def test_parse_weights_errors(text, words):
    with pytest.raises(MappingError) as e:
        parse_weights(text)
    for w in words:
        assert w in str(e.value)


def test_options_reject_unknown_mode_and_weight():
    with pytest.raises(MappingError):
        MappingOptions(mode="vr")
    with pytest.raises(MappingError):
        MappingOptions(weights={"speed": 1.0})


@pytest.mark.parametrize("override", [
    {"types": {"large": {"annoyance": {"rot": {"x": 150}}}}},
    {"types": {"large": {"annoyance": {"rot": {"x": "low"}}}}},
    {"types": {"ultrasonic": {"range_m": -1.0}}},
    {"types": {"large": {"kind": "robot"}}},
    {"max_range_m": 0},
], ids=["annoyance-over-100", "annoyance-text", "negative-range", "bad-kind", "zero-max-range"])
def test_catalog_values_are_checked(tmp_path, override):
    p = tmp_path / "cat.json"
    p.write_text(json.dumps(override), encoding="utf-8")
    with pytest.raises(MappingError) as e:
        parse_elements(PAPER_SET, catalog=load_catalog(p))
    assert str(p) in str(e.value)
