"""Gains with units on every binding (mapping.gains, docs/formats.md §3).

Expected values come from the armature files themselves (bone lengths from
head/tail, Limit constraints in radians/metres) and from the element catalog's
ranges, never from the code under test: a quarter turn of a motor moves a
location bone by about its length, an element's whole range sweeps a rotation
over the bone's limits (or ±90°), and like drives like 1:1.
"""
import json
import math
import os

import pytest

from waldo.assist.cli import main
from waldo.mapping.armature import armature_from_dict, load_armature
from waldo.mapping.elements import parse_elements
from waldo.mapping.errors import MappingError
from waldo.mapping.options import MappingOptions
from waldo.mapping.rigmap import rigmap_to_dict, validate_rigmap
from waldo.mapping.solver import solve

EX = os.path.join(os.path.dirname(__file__), "..", "examples")
UNIT = {"large": "deg", "medium": "deg", "gyro": "deg", "ultrasonic": "m", "infrared": "m", "hip": "m"}


def _raw_bones(path):
    with open(path, encoding="utf-8") as f:
        return {b["name"]: b for b in json.load(f)["bones"]}


@pytest.mark.parametrize("rig,kit,mode", [
    ("rigify/basic_human", "3xlarge,1xmedium,1xultrasonic,hip", "tui+nui"),
    ("rigify/wolf", "2xlarge,1xinfrared", "tui+nui"),
    ("drone", "2xlarge,1xinfrared", "tui+nui")])
def test_every_cross_unit_binding_has_a_gain_with_units(rig, kit, mode):
    path = os.path.join(EX, rig + ".json")
    raw = _raw_bones(path)
    el = parse_elements(kit, mode)
    types = {c.id: c.type for c in el.channels}
    cross = 0
    for po in (False, True):
        data = rigmap_to_dict(solve(load_armature(path), el, MappingOptions(mode=mode, po=po)))
        validate_rigmap(data)
        for conf in data["configurations"]:
            for b in conf["bindings"]:
                el_unit = UNIT[types[b["element"]]]
                dof_unit = "deg" if b["channel"] == "rot" else "m"
                assert b["unit"] == f"{dof_unit}/{el_unit}"
                assert b["scale"] == b["gain"]
                if dof_unit == el_unit:
                    assert b["gain"] == 1.0
                    continue
                cross += 1
                bone = raw[b["bone"]]
                if dof_unit == "m":        # a quarter turn moves the bone by about its own length
                    length = math.dist(bone["head"], bone["tail"])
                    assert 0.5 * length <= 90 * b["gain"] <= 2 * length, (b, length)
                else:                      # the element's whole range sweeps at most a half turn, at least 10°
                    rng = el.channel(b["element"]).range_m
                    assert 10 <= rng * b["gain"] <= 180.0 * (1 + 1e-5), b
    assert cross > 0


def _one_bone(constraints, rot, loc):
    return armature_from_dict({"bones": [{"name": "b", "parent": None, "head": [0, 0, 0], "tail": [0, 0.3, 0.4],
                                          "rotation_mode": "XYZ", "constraints": constraints,
                                          "dofs": {"rot": rot, "loc": loc}}]})


def test_limits_set_the_span():
    # Limit Rotation x in [-45°, +45°] swept by the ultrasonic's 2.55 m; Limit Location y over 0.2 m by a quarter turn
    cons = [{"type": "LIMIT_ROTATION", "use_limit_x": True, "min_x": -math.pi / 4, "max_x": math.pi / 4},
            {"type": "LIMIT_LOCATION", "use_min_y": True, "use_max_y": True, "min_y": -0.05, "max_y": 0.15}]
    arm = _one_bone(cons, ["x"], [])
    b = solve(arm, parse_elements("1xultrasonic", "tui"), MappingOptions(mode="tui")).configurations[0].bindings[0]
    assert (b.unit, b.gain) == ("deg/m", pytest.approx(90.0 / 2.55))
    arm = _one_bone(cons, [], ["y"])
    b = solve(arm, parse_elements("1xlarge", "tui"), MappingOptions(mode="tui")).configurations[0].bindings[0]
    assert (b.unit, b.gain) == ("m/deg", pytest.approx(0.2 / 90.0))
    arm = _one_bone([], [], ["y"])      # no limit: the bone's length, 0.5 m
    b = solve(arm, parse_elements("1xlarge", "tui"), MappingOptions(mode="tui")).configurations[0].bindings[0]
    assert b.gain == pytest.approx(0.5 / 90.0)


def _map(capsys, *args):
    rc = main(["map", os.path.join(EX, "drone.json"), *args])
    out, err = capsys.readouterr()
    return rc, out, err


def test_gain_overrides_on_the_command_line(capsys):
    rc, out, err = _map(capsys, "--elements", "2xlarge,1xinfrared", "--mode", "tui", "--po", "--json",
                        "--gain", "large1=gear:0.012", "--gain", "infrared1=2.5")
    assert rc == 0, err
    data = validate_rigmap(json.loads(out))
    binds = [b for c in data["configurations"] for b in c["bindings"]]
    for b in binds:
        if b["element"] == "large1":
            want = 2 * math.pi * 0.012 / 360 if b["unit"] == "m/deg" else 1.0     # a 12 mm pinion on a rack
            assert b["scale"] == pytest.approx(want, rel=1e-5)
        if b["element"] == "infrared1":
            assert b["scale"] == 2.5
    assert any(b["element"] == "large1" and b["unit"] == "m/deg" for b in binds)
    rc, out, err = _map(capsys, "--elements", "2xlarge,1xinfrared", "--mode", "tui", "--po")
    assert "gain" in out and "m/deg" in out and "per quarter turn" in out


@pytest.mark.parametrize("item,words", [("large9=2", "large9"), ("large1=fast", "fast"), ("large1=0", "non-zero"),
                                        ("large1=inf", "finite"), ("large1", "ELEMENT=VALUE"),
                                        ("large1=gear:-1", "positive"), ("medium1=gear:0.01", "no location")])
def test_bad_gains_are_one_line_errors(capsys, item, words):
    rc, out, err = _map(capsys, "--elements", "3xlarge,1xmedium,1xultrasonic,hip", "--gain", item)
    assert rc == 2 and out == ""
    assert err.startswith("waldo: ") and len(err.strip().splitlines()) == 1 and words in err, err


def test_rigmap_gain_must_agree_with_scale_and_old_maps_still_load(capsys):
    rc, out, err = _map(capsys, "--json")
    data = json.loads(out)
    b = data["configurations"][0]["bindings"][0]
    old = json.loads(out)
    for c in old["configurations"]:
        for x in c["bindings"]:
            del x["gain"], x["unit"], x["gain_from"]
    validate_rigmap(old)
    b["gain"] = 2.0
    with pytest.raises(MappingError, match="gain 2.0 but scale"):
        validate_rigmap(data)
    b["gain"], b["unit"] = b["scale"], "furlongs"
    with pytest.raises(MappingError, match="unit 'furlongs'"):
        validate_rigmap(data)
