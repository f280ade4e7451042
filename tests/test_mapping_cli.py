"""``waldo map`` end to end, in-process through ``assist.cli.main`` (plus one real console-script run).

Expected results come from the paper and the reference: the Drone (Fig. 3) with
3 large + 1 medium motors, 1 ultrasonic sensor and the hip (n = 8) has 3
candidate decompositions with symmetries and 8 without (paper §4.1.2,
original-system.md §3.4, which lists them), and is driven by two configurations,
{Head} and {Wheel, Body, Arm.L, Arm.R} (Fig. 6).  The partition-count term is
eq. (7): every bone pays k / K.
"""
from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

from waldo.assist.cli import main
from waldo.mapping.rigmap import validate_rigmap

ROOT = Path(__file__).resolve().parents[1]
DRONE = str(ROOT / "examples" / "drone.json")
LAMP = str(ROOT / "examples" / "lamp.json")
ELEMENTS = "3xlarge,1xmedium,1xultrasonic,hip"
REFERENCE = Path(__file__).parent / "data" / "Drone.reference.json"   # the original plug-in's export

# original-system.md §3.4: (symmetric ones first) every decomposition includes {Head}
W, B, AL, AR = "Wheel", "Body", "Arm.L", "Arm.R"
WITH_SYMMETRY = [[{W, B, AL, AR}], [{W, B}, {AL}, {AR}], [{W}, {B}, {AL}, {AR}]]
WITHOUT_SYMMETRY = WITH_SYMMETRY + [[{W, B, AL}, {AR}], [{W, B, AR}, {AL}], [{B, AL}, {W}, {AR}],
                                    [{B, AR}, {W}, {AL}], [{AL, B, AR}, {W}]]
# the Drone's DOFs as the original plug-in extracted them (reference Drone.json)
DRONE_DOFS = {"Head": ("xyz", "xyz"), "Wheel": ("x", "xyz"), "Body": ("y", ""), "Arm.L": ("x", ""),
              "Arm.R": ("x", "")}


def canon(parts):
    return frozenset(frozenset(p) for p in parts)


def waldo(capsys, *args):
    rc = main(["map", *args])
    out, err = capsys.readouterr()
    return rc, out, err


def waldo_json(capsys, *args):
    rc, out, err = waldo(capsys, *args, "--json")
    assert rc == 0, err
    return json.loads(out)


def assert_user_error(capsys, *args, words=()):
    rc, out, err = waldo(capsys, *args)
    lines = err.strip().splitlines()
    assert rc == 2, (rc, err)
    assert len(lines) == 1 and lines[0].startswith("waldo: "), err
    assert "Traceback" not in err and out == ""
    for w in words:
        assert w in lines[0], (w, lines[0])
    return lines[0]


# ---------------------------------------------------------------- decompositions

@pytest.mark.parametrize("flag, expected", [((), WITH_SYMMETRY), (("--no-symmetry",), WITHOUT_SYMMETRY)],
                         ids=["symmetry", "no-symmetry"])
def test_drone_decompositions(capsys, flag, expected):
    data = waldo_json(capsys, DRONE, "--elements", ELEMENTS, "--decompositions", *flag)
    assert list(data) == ["decompositions"]
    decs = data["decompositions"]
    assert len(decs) == len(expected)
    got = {canon(d["partitions"]) for d in decs}
    assert got == {canon([{"Head"}, *e]) for e in expected}
    costs = [d["cost"] for d in decs]
    assert costs == sorted(costs)
    k_max = max(d["partition_count"] for d in decs)
    for d in decs:
        assert d["partition_count"] == len(d["partitions"])
        # eq. (7): each of the 5 DOF-bearing bones pays k / K (weight 1)
        assert d["cost"] - d["partition_cost_sum"] == pytest.approx(5 * d["partition_count"] / k_max, abs=1e-5)


def test_decompositions_table(capsys):
    rc, out, err = waldo(capsys, DRONE, "--elements", ELEMENTS, "--decompositions")
    assert rc == 0 and err == ""
    assert "3 candidate decompositions" in out
    assert "{Head}  {Wheel, Body, Arm.L, Arm.R}" in out


# ---------------------------------------------------------------- the rig map

@pytest.fixture(scope="module")
def drone_rigmap():
    import contextlib
    import io
    buf = io.StringIO()
    with contextlib.redirect_stdout(buf):
        assert main(["map", DRONE, "--elements", ELEMENTS, "--json"]) == 0
    return json.loads(buf.getvalue())


def test_rigmap_validates_and_has_the_fig6_configurations(drone_rigmap):
    data = validate_rigmap(drone_rigmap)
    assert data["format"] == "waldo-rigmap" and data["version"] == 1 and data["armature"] == "Drone"
    assert {frozenset(c["bones"]) for c in data["configurations"]} == {frozenset({"Head"}),
                                                                      frozenset({W, B, AL, AR})}
    assert data["total_cost"] == pytest.approx(sum(c["cost"] for c in data["configurations"]), abs=1e-5)
    assert [e["id"] for e in data["elements"]] == ["large1", "large2", "large3", "medium1", "ultrasonic1", "hip"]
    assert data["options"]["mode"] == "tui+nui" and data["options"]["symmetry"] is True


def test_rigmap_binds_every_dof_once(drone_rigmap):
    ids = {"large1", "large2", "large3", "medium1", "ultrasonic1", "hip.x", "hip.y", "hip.z"}
    for c in drone_rigmap["configurations"]:
        used = [b["element"] for b in c["bindings"]]
        assert len(used) == len(set(used)) and set(used) <= ids
        for bone in c["bones"]:
            rot, loc = DRONE_DOFS[bone]
            mine = [b for b in c["bindings"] if b["bone"] == bone]
            r = sorted((b for b in mine if b["channel"] == "rot"), key=lambda b: b["slot"])
            order = c["rotation_orders"].get(bone, "")
            assert len(order) == len(rot) == len(r)
            assert [b["slot"] for b in r] == list(range(len(rot)))
            assert "".join(b["axis"] for b in r) == order
            if len(rot) == 3:   # a valid Euler/Tait-Bryan sequence: no axis twice in a row
                assert order[0] != order[1] and order[1] != order[2]
            else:
                assert sorted(order) == sorted(rot)
            assert sorted(b["axis"] for b in mine if b["channel"] == "loc") == sorted(loc)
            assert all(b["slot"] is None for b in mine if b["channel"] == "loc")
            assert all(b["sign"] in (1, -1) and b["scale"] > 0 for b in mine)
        # motors drive rotations; the ultrasonic sensor and hip drive positions (annoyance table, §5)
        for b in c["bindings"]:
            if b["element"].startswith(("large", "medium")):
                assert b["channel"] == "rot"
            else:
                assert b["channel"] == "loc"


def run_waldo(*args, cwd=None):
    """The CLI in a child process (real stdout/stderr)."""
    return subprocess.run([sys.executable, "-m", "waldo.assist.cli", "map", *args], capture_output=True, text=True,
                          timeout=120, cwd=cwd or ROOT)


def test_table_names_configurations_and_phrases(drone_rigmap, tmp_path):
    out = tmp_path / "rig.json"
    proc = run_waldo(DRONE, "--elements", ELEMENTS, "-o", str(out))
    assert proc.returncode == 0 and proc.stderr == "", proc.stderr
    assert "2 configurations" in proc.stdout
    for c in drone_rigmap["configurations"]:
        assert f'say "{c["phrase"]}" -> {c["name"]}: {", ".join(c["bones"])}' in proc.stdout
    assert len({c["phrase"] for c in drone_rigmap["configurations"]}) == 2
    assert f"rig map written to {out}" in proc.stdout
    assert json.loads(out.read_text(encoding="utf-8")) == drone_rigmap


def test_table_follows_redirected_stdout():
    import contextlib
    import io
    import waldo.assist.commands.map  # noqa: F401  (imported before the redirection, as in any long-lived process)
    buf = io.StringIO()
    with contextlib.redirect_stdout(buf):
        rc = main(["map", DRONE, "--elements", ELEMENTS])
    assert rc == 0 and "2 configurations" in buf.getvalue()


def test_output_file_and_backup(capsys, tmp_path):
    out = tmp_path / "out.json"
    rc, stdout, err = waldo(capsys, DRONE, "--elements", ELEMENTS, "--json", "-o", str(out))
    assert rc == 0, err
    first = out.read_text(encoding="utf-8")
    assert json.loads(first) == json.loads(stdout)
    validate_rigmap(json.loads(first))
    assert not (tmp_path / "out.json.bak").exists()
    rc, _, err = waldo(capsys, DRONE, "--elements", ELEMENTS, "--weights", "node=3", "--json", "-o", str(out))
    assert rc == 0, err
    assert (tmp_path / "out.json.bak").read_text(encoding="utf-8") == first
    second = json.loads(out.read_text(encoding="utf-8"))
    assert second["options"]["weights"]["node"] == 3.0
    assert sorted(p.name for p in tmp_path.iterdir()) == ["out.json", "out.json.bak"]


def test_pin_is_honoured(capsys):
    data = waldo_json(capsys, DRONE, "--elements", ELEMENTS, "--pin", "large3=Arm.L:rot.x")
    validate_rigmap(data)
    binds = [b for c in data["configurations"] for b in c["bindings"] if b["element"] == "large3"]
    assert any(b["bone"] == "Arm.L" and b["channel"] == "rot" and b["axis"] == "x" for b in binds)
    arm_l = [b for c in data["configurations"] for b in c["bindings"] if b["bone"] == "Arm.L"]
    assert [b["element"] for b in arm_l] == ["large3"]


def test_forbid_keeps_the_element_off_the_bone(capsys):
    data = waldo_json(capsys, DRONE, "--elements", ELEMENTS, "--forbid", "ultrasonic1=Head")
    validate_rigmap(data)
    head = [b for c in data["configurations"] for b in c["bindings"] if b["bone"] == "Head"]
    assert "ultrasonic1" not in {b["element"] for b in head}
    assert len(head) == 6                              # all Head DOFs still driven


def test_lamp_gives_one_configuration(capsys):
    data = waldo_json(capsys, LAMP, "--elements", "3xlarge,1xmedium,hip")
    validate_rigmap(data)
    assert len(data["configurations"]) == 1            # paper Fig. 2 / 7a: one configuration
    moving = {"Base", "LowerArm", "UpperArm", "Head"}
    assert set(data["configurations"][0]["bones"]) == moving
    assert len(data["configurations"][0]["bindings"]) == 7   # 4 moving bones, 7 DOFs


def test_console_script_runs(tmp_path):
    exe = Path(sys.executable).with_name("waldo")
    assert exe.exists(), f"console script {exe} is not installed"
    proc = subprocess.run([str(exe), "map", DRONE, "--elements", ELEMENTS, "--decompositions", "--json"],
                          capture_output=True, text=True, timeout=120, cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr
    assert len(json.loads(proc.stdout)["decompositions"]) == 3


# ---------------------------------------------------------------- user errors

def test_missing_file(capsys, tmp_path):
    assert_user_error(capsys, str(tmp_path / "nope.json"), words=["nope.json"])


def test_malformed_json(capsys, tmp_path):
    p = tmp_path / "bad.json"
    p.write_text('{"bones": [\n {"name": "a"\n]}', encoding="utf-8")
    assert_user_error(capsys, str(p), words=["bad.json", "line 3"])


def test_parent_cycle(capsys, tmp_path):
    p = tmp_path / "cyc.json"
    p.write_text(json.dumps({"format": "waldo-armature", "version": 1, "bones": [
        {"name": "A", "parent": "C"}, {"name": "B", "parent": "A"}, {"name": "C", "parent": "B"}]}))
    assert_user_error(capsys, str(p), words=["cycle", "A", "B", "C"])


@pytest.mark.parametrize("args, words", [
    (("--elements", "3xlarge,1xlaser"), ["laser"]),
    (("--elements", "2xlarge", "--mode", "tui"), ["Head", "6"]),     # Head has 6 DOFs, only 2 channels
    (("--bones", "Tail*"), ["Tail*"]),
    (("--weights", "node=lots"), ["lots"]),
    (("--weights", "speed=1"), ["speed"]),
    (("--pin", "large3-Arm.L"), ["large3-Arm.L"]),
    (("--pin", "large3=Arm.L"), ["large3=Arm.L"]),
    (("--pin", "large3=Tail:rot.x"), ["Tail"]),
    (("--pin", "large3=Arm.L:rot.y"), ["Arm.L", "rot.y"]),            # Arm.L rotates on x only
    (("--pin", "large3=Body:loc.x"), ["Body", "loc.x"]),              # Body is connected: no location
    (("--pin", "large9=Arm.L:rot.x"), ["large9"]),
    (("--forbid", "ultrasonic1"), ["ultrasonic1"]),
    (("--forbid", "ultrasonic1=Tail"), ["Tail"]),
    (("--iterations", "0"), ["iterations"]),
    (("--weights", "node=inf"), ["node", "inf"]),                   # not "check pins and forbidden pairings"
    (("--weights", "coverage=1e308"), ["coverage", "1e+308"]),      # no numpy overflow warning on the way
    (("--weights", "chain=nan"), ["chain", "nan"]),
], ids=["unknown-element", "too-many-dofs", "bones-nothing", "weight-value", "weight-name", "pin-syntax",
        "pin-no-dof", "pin-bone", "pin-dof", "pin-connected", "pin-element", "forbid-syntax", "forbid-bone",
        "iterations", "weight-inf", "weight-huge", "weight-nan"])
def test_user_errors(capsys, args, words):
    base = () if "--elements" in args else ("--elements", ELEMENTS)
    assert_user_error(capsys, DRONE, *base, *args, words=words)


def test_pin_unknown_element_for_an_unbound_channel(capsys):
    # ultrasonic2 does not exist with one ultrasonic sensor
    assert_user_error(capsys, DRONE, "--elements", ELEMENTS, "--pin", "ultrasonic2=Head:loc.x",
                      words=["ultrasonic2"])


def test_output_path_that_is_a_directory(capsys, tmp_path):
    assert_user_error(capsys, DRONE, "--elements", ELEMENTS, "-o", str(tmp_path))


def test_catalog_with_bad_value(capsys, tmp_path):
    p = tmp_path / "cat.json"
    p.write_text(json.dumps({"types": {"ultrasonic": {"range_m": "far"}}}), encoding="utf-8")
    assert_user_error(capsys, DRONE, "--elements", ELEMENTS, "--catalog", str(p))


def _bound(data):
    return {(b["element"], b["bone"], b["channel"], b["axis"]) for c in data["configurations"] for b in c["bindings"]}


def test_two_pins_on_a_repeated_euler_axis(capsys):
    paper = waldo_json(capsys, DRONE, "--elements", ELEMENTS, "--paper-euler")
    head_x = sorted(b["element"] for c in paper["configurations"] for b in c["bindings"]
                    if b["bone"] == "Head" and b["channel"] == "rot" and b["axis"] == "x")
    assert len(head_x) == 2                            # the paper's Fig. 4 drives Head's x twice (xyx)
    pins = [a for e in head_x for a in ("--pin", f"{e}=Head:rot.x")]
    rc, out, err = waldo(capsys, DRONE, "--elements", ELEMENTS, "--json", "--paper-euler", *pins)
    assert rc == 0, err
    assert {(e, "Head", "rot", "x") for e in head_x} <= _bound(json.loads(out))


def test_po_pin_on_a_location_dof(capsys):
    free = waldo_json(capsys, DRONE, "--elements", ELEMENTS, "--po")
    assert ("hip.x", "Head", "loc", "x") in _bound(free)
    rc, out, err = waldo(capsys, DRONE, "--elements", ELEMENTS, "--po", "--json", "--pin", "hip.x=Head:loc.x")
    assert rc == 0, err
    assert ("hip.x", "Head", "loc", "x") in _bound(json.loads(out))


def test_bones_filter_maps_only_the_selection(capsys, tmp_path):
    lst = tmp_path / "bones.txt"
    lst.write_text("# just the head\nHead\n", encoding="utf-8")
    data = waldo_json(capsys, DRONE, "--elements", ELEMENTS, "--bones", f"@{lst}")
    validate_rigmap(data)
    assert [c["bones"] for c in data["configurations"]] == [["Head"]]
    assert len(data["configurations"][0]["bindings"]) == 6
