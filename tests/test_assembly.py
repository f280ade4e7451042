"""Assembly plans (waldo-assembly) against their rig maps, and port checks against the simulated brick.

Facts used, none from the planner: the rig maps ``waldo map`` writes for the
bundled characters (bindings, commands, element list), the EV3 type codes of
``mapping/data/elements.json``, the numbering rule of docs/formats.md §2.1 /
docs/ev3.md (per type, in port order A-D then 1-4) re-implemented here, the
armature files' bone heads and tails, and the simulated brick answering the
real Wi-Fi protocol (its inventory read by ``Client.inventory``).
"""
import copy
import json
from itertools import product
from pathlib import Path

import numpy as np
import pytest

from waldo.assist.assembly import AssemblyError, make_plan, validate_plan
from waldo.assist.assembly.verify import check_ports
from waldo.assist.cli import main
from waldo.capture.ev3.connect import open_brick
from waldo.capture.ev3.sim import SimBrick, SimServer, StaticScript
from waldo.capture.ev3.stream import elements_for
from waldo.mapping.armature import load_armature
from waldo.mapping.rigmap import validate_rigmap
from waldo.render.bricks import brick_type

ROOT = Path(__file__).resolve().parents[1]
CODES = {k: v["ev3_device_type"] for k, v in json.loads((ROOT / "mapping/data/elements.json").read_text())["types"].items()
         if v.get("ev3_device_type")}
NAMES = {7: "large", 8: "medium", 16: "touch", 30: "ultrasonic", 32: "gyro", 33: "infrared"}
PORT_ORDER = "ABCD1234"
CASES = {"lamp": ("lamp.json", None), "drone": ("drone.json", "3xlarge,1xmedium,1xultrasonic,hip"),
         "drone2": ("drone.json", "2xlarge,1xmedium,1xgyro,1xultrasonic,1xtouch,hip"),
         "wolf": ("rigify/wolf.json", "3xlarge,1xmedium,hip")}


@pytest.fixture(scope="module")
def rigmaps(tmp_path_factory):
    d = tmp_path_factory.mktemp("rigmaps")
    out = {}
    for name, (arm, els) in CASES.items():
        path = d / f"{name}.rigmap.json"
        assert main(["map", str(ROOT / "examples" / arm), "-o", str(path)] + (["--elements", els] if els else [])) == 0
        out[name] = (path, json.loads(path.read_text()))
    return out


def _ev3(rigmap):
    return {e["id"]: e["type"] for e in rigmap["elements"] if e["type"] in CODES}


def _all_plans(rigmaps):
    for name, (_, rm) in rigmaps.items():
        for c in rm["configurations"]:
            yield name, rm, c, make_plan(rm, c["name"])


def _numbering(final):
    """{port: element id} the docs' rule gives a set of plugged ports {port: EV3 type code}."""
    counts, out = {}, {}
    for p in PORT_ORDER:
        if p in final:
            t = NAMES[final[p]]
            counts[t] = counts.get(t, 0) + 1
            out[p] = f"{t}{counts[t]}"
    return out


def test_every_used_element_has_one_step_on_a_unique_port_numbered_as_the_brick_will(rigmaps):
    n = 0
    for name, rm, conf, plan in _all_plans(rigmaps):
        ev3 = _ev3(rm)
        used = {b["element"] for b in conf["bindings"] if b["element"] in ev3} | set(conf.get("commands") or {})
        steps = [s for s in plan["steps"] if s["element"] in ev3]
        assert sorted(s["element"] for s in steps if s["element"] in used) == sorted(used), (name, conf["name"])
        assert len({s["element"] for s in steps}) == len(steps)
        ports = [s["port"] for s in steps]
        assert len(set(ports)) == len(ports)
        for s in steps:
            assert s["type_id"] == CODES[ev3[s["element"]]]
            assert s["port"] in (("A", "B", "C", "D") if ev3[s["element"]] in ("large", "medium") else ("1", "2", "3", "4"))
        final = {s["port"]: s["type_id"] for s in steps}
        assert _numbering(final) == {s["port"]: s["element"] for s in steps}, (name, conf["name"])
        # the same port for an element in every configuration of the rig map: no re-cabling
        for s in steps:
            assert s["port"] == plan["port_of"][s["element"]]
        n += 1
    assert n >= 6


def test_parents_come_first_and_inventories_accumulate(rigmaps):
    for name, rm, conf, plan in _all_plans(rigmaps):
        validate_plan(json.loads(json.dumps(plan)))
        built, plugged = set(), {}
        for s in plan["steps"]:
            assert s["parent"] is None or s["parent"] in built, (name, s)
            if s["brick"]:
                built.add(s["brick"])
            if s["port"]:
                plugged[s["port"]] = s["element"]
            assert {p: v["element"] for p, v in s["inventory"].items() if v} == plugged
        assert {p: v["element"] for p, v in plan["ports"].items() if v} == plugged


def _inside(points, T, bt, shrink=0.001):
    """Which prop-frame points lie inside a brick's boxes (shrunk by ``shrink`` m)."""
    q = (points - T[:3, 3]) @ T[:3, :3]
    hit = np.zeros(len(q), bool)
    for p in bt.parts:
        hit |= np.all(np.abs(q - np.asarray(p.center)) < np.asarray(p.size) / 2 - shrink, axis=1)
    return hit


def _samples(T, bt, n=5):
    g = np.linspace(-0.5, 0.5, n)
    pts = [np.asarray(p.center) + np.array(u) * np.asarray(p.size) for p in bt.parts for u in product(g, g, g)]
    return np.asarray(pts) @ T[:3, :3].T + T[:3, 3]


def test_mounts_chain_up_to_the_rest_poses_and_no_brick_overlaps_another(rigmaps):
    for name, rm, conf, plan in _all_plans(rigmaps):
        mounted = [s for s in plan["steps"] if s["T_prop_brick"] is not None]
        T = {s["brick"]: np.array(s["T_prop_brick"]) for s in mounted}
        for s in mounted:
            if s["parent"] is not None:
                assert np.allclose(T[s["parent"]] @ np.array(s["mount"]["T_parent_brick"]), T[s["brick"]], atol=1e-5)
        bts = {s["brick"]: brick_type(s["shape"]["type"], length=s["shape"].get("length"), size=s["shape"].get("size"))
               for s in mounted}
        for a, b in product(T, T):
            if a < b:
                assert not _inside(_samples(T[a], bts[a]), T[b], bts[b]).any(), (name, conf["name"], a, b)


def test_motor_axes_follow_the_bones_of_the_character(rigmaps):
    """With --armature the prop is the character: a motor for rot y turns about the bone, x/z across it."""
    rm = rigmaps["lamp"][1]
    arm = load_armature(ROOT / "examples" / "lamp.json")
    plan = make_plan(rm, armature=arm, scale=0.6)
    checked = 0
    for s in plan["steps"]:
        for d in s["drives"]:
            if d["channel"] != "rot" or s["joint"] is None:
                continue
            bone = arm[d["bone"]]
            along = np.asarray(bone.tail, float) - np.asarray(bone.head, float)
            axis = np.array(s["T_prop_brick"])[:3, :3] @ np.asarray(s["joint"]["axis"], float)
            c = abs(axis @ along) / np.linalg.norm(along)
            assert (c > 0.999) if d["axis"] == "y" else (c < 1e-3), (s["brick"], d)
            checked += 1
    assert checked == 4


def test_a_spare_keeps_the_numbering_and_nui_or_too_many_motors_are_refused(rigmaps):
    rm = copy.deepcopy(rigmaps["drone"][1])
    head = rm["configurations"][0]             # uses large1, medium1, large2: make it use large3 instead of large2
    text = json.dumps(head).replace('"large2"', '"large3"')
    rm["configurations"][0] = json.loads(text)
    validate_rigmap(rm)
    plan = make_plan(rm, head["name"])
    assert plan["spares"] == ["large2"]
    spare = [s for s in plan["steps"] if s["element"] == "large2"]
    assert len(spare) == 1 and spare[0]["brick"] is None and spare[0]["port"] == "B"
    final = {s["port"]: s["type_id"] for s in plan["steps"] if s["port"]}
    assert _numbering(final)["C"] == "large3"
    without = dict(final)
    without.pop("B")
    assert _numbering(without)["C"] == "large2"      # why the spare is needed
    with pytest.raises(AssemblyError, match="NUI"):
        make_plan(dict(rm, options=dict(rm["options"], mode="nui")))
    five = dict(rm, elements=rm["elements"] + [{"id": f"large{k}", "type": "large", "kind": "tui"} for k in (4, 5)])
    with pytest.raises(AssemblyError, match="6 motors .* only 4 motor ports"):
        make_plan(five)
    with pytest.raises(AssemblyError, match="no configuration 'Tail'"):
        make_plan(rm, "Tail")


# ---------------------------------------------------------------- the simulated brick, over Wi-Fi
def _devices(plan, **change):
    ports = {p: v["type"] for p, v in plan["ports"].items() if v}
    ports.update(change)
    return ports


@pytest.fixture
def brick():
    servers = []

    def start(ports):
        b = SimBrick(ports, StaticScript({}))
        s = SimServer(b, port=0, beacon_port=None).start()
        servers.append(s)
        return f"wifi:127.0.0.1:{s.port}:{b.serial}"
    yield start
    for s in servers:
        s.stop()


def _inventory(spec):
    with open_brick(spec) as c:
        return c.inventory()


def test_the_planned_ports_read_back_as_the_rig_maps_ids(rigmaps, brick):
    for name in ("lamp", "drone2"):
        rm = rigmaps[name][1]
        for conf in rm["configurations"]:
            plan = make_plan(rm, conf["name"])
            inv = _inventory(brick(_devices(plan)))
            assert check_ports(plan, inv).ok
            ids = {e.port: e.id for e in elements_for(inv)}
            for s in plan["steps"]:
                if s["port"]:
                    assert ids[s["port"]] == s["element"]


def test_wrong_devices_get_exact_messages(rigmaps, brick):
    plan = make_plan(rigmaps["lamp"][1])
    assert plan["ports"]["B"]["element"] == "large2" and plan["ports"]["1"]["element"] == "ultrasonic1"
    devices = _devices(plan, B="none")
    devices["1"] = "touch"
    rep = check_ports(plan, _inventory(brick(devices)))
    assert not rep.ok
    bad = {s.what: s.problems for s in rep.steps if not s.ok}
    assert bad == {"large2 on port B": ["port B has nothing; plug the large motor (large2) into B"],
                   "ultrasonic1 on port 1": ["port 1 has a touch sensor, expected an ultrasonic sensor (ultrasonic1); "
                                             "plug the ultrasonic sensor into 1 instead"]}
    swapped = _devices(plan, B="medium", D="large")
    rep = check_ports(plan, _inventory(brick(swapped)))
    assert [p for s in rep.steps for p in s.problems] == [
        "port D has a large motor, expected a medium motor (medium1); plug the medium motor into D instead",
        "port B has a medium motor, expected a large motor (large2); plug the large motor into B instead"]
    # a build in progress: only the steps so far count
    k = next(s["index"] for s in plan["steps"] if s["element"] == "large2")
    partial = {s["port"]: s["type"] for s in plan["steps"][:k] if s["port"]}
    inv = _inventory(brick(partial))
    assert check_ports(plan, inv, upto=k).ok and not check_ports(plan, inv).ok


def test_a_stray_device_that_would_renumber_a_planned_one_is_named(rigmaps, brick):
    rm = rigmaps["drone"][1]
    plan = make_plan(rm, "Head")                   # large1 A, large2 B, medium1 D; C is free
    assert plan["ports"]["C"] is None and plan["ports"]["D"]["element"] == "medium1"
    rep = check_ports(plan, _inventory(brick(_devices(plan, C="medium"))))
    assert all(s.ok for s in rep.steps)
    assert rep.problems == ["port C has a medium motor, which the plan does not use: the brick would call it medium1 "
                            "and the medium motor on port D medium2 instead of medium1; unplug it"]
    rep = check_ports(plan, _inventory(brick(_devices(plan, C="large"))))
    assert rep.ok and rep.notes == ["port C has a large motor that this configuration does not use "
                                    "(the brick calls it large3); it does no harm"]


def test_cli_check_exit_codes_and_booklet_files(rigmaps, brick, tmp_path, capsys):
    path, rm = rigmaps["lamp"]
    plan = make_plan(rm)
    good = brick(_devices(plan))
    assert main(["assemble", str(path), "--check", "--brick", good]) == 0
    out = capsys.readouterr().out
    assert out.count(" OK") == len(plan["steps"]) and "built as planned" in out
    wrong = brick(_devices(plan, B="none"))
    assert main(["assemble", str(path), "--check", "--brick", wrong]) == 2
    cap = capsys.readouterr()
    assert "FIX port B has nothing; plug the large motor (large2) into B" in cap.out
    assert cap.err == "waldo: the prop is not as planned: 1 thing to fix\n"
    assert main(["assemble", str(path)]) == 2
    assert capsys.readouterr().err.startswith("waldo: give -o FOLDER")
    assert main(["assemble", str(path), "--configuration", "nope", "-o", str(tmp_path / "b")]) == 2
    assert "no configuration 'nope'" in capsys.readouterr().err
    out_dir = tmp_path / "booklet"
    assert main(["assemble", str(path), "-o", str(out_dir)]) == 0
    doc = json.loads((out_dir / "assembly.json").read_text())
    assert doc["format"] == "waldo-assembly" and doc["steps"] == json.loads(json.dumps(plan))["steps"]
    from waldo.assist.registration.model import load_prop
    assert set(load_prop(out_dir / "prop.json").bricks) == {s["brick"] for s in plan["steps"] if s["brick"]}
    (out_dir / "index.html").write_text("my edits")
    assert main(["assemble", str(path), "-o", str(out_dir)]) == 0          # again: what changed is kept as .bak,
    assert (out_dir / "index.html.bak").read_text() == "my edits"          # the byte-identical rest piles up nothing
    assert not list(out_dir.glob("*.png.bak")) and not (out_dir / "assembly.json.bak").exists()


def test_a_registration_prop_model_is_followed_and_completed(rigmaps):
    """The prop of docs/registration.md (build_prop at 0.6 scale) has motors only: the sensor is added."""
    from waldo.assist.registration.model import prop_from_dict
    from waldo.assist.registration.synthetic import build_prop
    rm = rigmaps["lamp"][1]
    conf = rm["configurations"][0]
    sp = build_prop(load_armature(ROOT / "examples" / "lamp.json"), conf, scale=0.6, front=(-1, 0, 0),
                    drops={"Base": 0.03}, base_offset=(0.0, -0.07, 0.06))
    plan = make_plan(rm, prop=sp.model)
    steps = {s["brick"]: s for s in plan["steps"]}
    for b in sp.model.bricks.values():          # every brick of the model, as the model has it
        s = steps[b.id]
        assert s["element"] == b.element and s["parent"] == b.parent and not s["added"]
        if b.parent is not None:
            assert np.allclose(s["mount"]["T_parent_brick"], b.T_parent_brick, atol=1e-6)
            T = np.array(steps[b.parent]["T_prop_brick"]) @ b.T_parent_brick
            assert np.allclose(s["T_prop_brick"], T, atol=1e-5)
    added = [s for s in plan["steps"] if s["added"]]
    assert [s["element"] for s in added] == ["ultrasonic1"] and added[0]["port"] == "1"
    again = make_plan(rm, prop=prop_from_dict(plan["prop"]))     # the written prop.json reads back to the same plan
    assert [(s["brick"], s["port"], s["parent"]) for s in again["steps"]] == \
           [(s["brick"], s["port"], s["parent"]) for s in plan["steps"]]


def test_a_lego_steps_pose_check_frees_the_joint_and_refuses_a_shifted_or_tilted_link():
    """The LEGO prop's pose check (assist.assistant.ghost.LegoGhost.pose_step through check_pose): the child
    link at the design's rest offset from its parent (the pivots of prop.links, LDU -> m), turned any angle
    about its joint axis, is ok with that twist; 15 mm off or swung 20° off the axis is refused with the
    distance or the angle in the message."""
    import tempfile

    from scipy.spatial.transform import Rotation

    from assistant_fixtures import lamp_rigmap
    from waldo.assist.assembly.lego import design_prop
    from waldo.assist.assembly.verify import check_pose
    from waldo.assist.assistant.ghost import LegoGhost
    arm = json.loads((ROOT / "examples" / "lamp.json").read_text())
    with tempfile.TemporaryDirectory() as d:
        doc = lamp_rigmap(d)
    prop = design_prop(doc["configurations"][0], parents={b["name"]: b["parent"] for b in arm["bones"]})
    plan = make_plan(doc)
    g = LegoGhost(prop)
    step = next(s for s in plan["steps"] if s.get("element") == "large2")
    blk = next(b for b in prop.blocks if b.element == "large2")
    lstep = g.pose_step(step)
    parent, child = prop.links[blk.link], prop.links[blk.child]
    offset = (np.asarray(child.pivot, float) - np.asarray(parent.pivot, float)) * 0.0004     # metres
    axis = np.asarray(child.axis, float) / np.linalg.norm(child.axis)
    T_cam_parent = np.eye(4)
    T_cam_parent[:3, :3] = Rotation.from_euler("xyz", [20, -35, 110], degrees=True).as_matrix()
    T_cam_parent[:3, 3] = [0.05, -0.02, 0.7]

    def child_pose(R_extra=np.eye(3), shift=np.zeros(3)):
        T = np.eye(4)
        T[:3, :3] = R_extra
        T[:3, 3] = offset + shift
        return T_cam_parent @ T

    def check(T_child):
        return check_pose({"steps": [lstep]}, 1, {lstep["parent"]: T_cam_parent, lstep["brick"]: T_child})

    turned = check(child_pose(Rotation.from_rotvec(np.radians(30) * axis).as_matrix()))
    assert turned.status == "ok" and abs(turned.twist_deg - 30) < 1e-6 and turned.position_mm < 1e-6
    side = np.cross(axis, [1.0, 0, 0] if abs(axis[0]) < 0.9 else [0, 1.0, 0])
    side /= np.linalg.norm(side)
    shifted = check(child_pose(shift=0.015 * side))
    assert shifted.status == "off" and any("sits 15 mm" in p for p in shifted.problems)
    tilted = check(child_pose(Rotation.from_rotvec(np.radians(20) * side).as_matrix()))
    assert tilted.status == "off" and any("tilted off its axis by 20°" in p for p in tilted.problems)
