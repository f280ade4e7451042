"""Every output a command writes is checked before any work starts (issue 12 items 1 and 2).

An output that cannot be written — a read-only folder, a place under /proc, a
file where a folder must be, a folder where a file is meant — is one ``waldo:``
line and exit 2, and the folder the user gave is never renamed.  The inputs
named here mostly do not exist: the output is refused first, which shows the
check runs before the command reads, renders or records anything.  Tests may run
as root (CI), where a chmod-ed folder does not stop writes; a file used as a
parent folder and /proc stop root too.
"""
import argparse
import os
import subprocess
import sys
from pathlib import Path

import pytest

from waldo.assist.cli import build_parser, main

ROOT = Path(__file__).resolve().parents[1]
SCENE = str(ROOT / "examples" / "scenes" / "prop.json")
DRONE = str(ROOT / "examples" / "drone.json")

# (id, argv with {OUT}, kind of the output: file or folder)
COMMANDS = [
    ("map -o", ["map", DRONE, "-o", "{OUT}"], "file"),
    ("map --png", ["map", DRONE, "--png", "{OUT}"], "file"),
    ("blender export-armature", ["blender", "export-armature", "x.blend", "-o", "{OUT}"], "file"),
    ("blender apply", ["blender", "apply", "r.json", "t.jsonl", "x.blend", "-o", "{OUT}"], "file"),
    ("blender-addon", ["blender-addon", "-o", "{OUT}"], "file"),
    ("camera record", ["camera", "record", "--device", "dummy", "--frames", "2", "-o", "{OUT}"], "file"),
    ("camera play --png", ["camera", "play", "x.oni", "--png", "{OUT}"], "folder"),
    ("render scene", ["render", "scene", SCENE, "-o", "{OUT}"], "folder"),
    ("ev3 record", ["ev3", "record", "--brick", "wifi:127.0.0.1:9:0016535f1234", "-o", "{OUT}"], "file"),
    ("register", ["register", "--rigmap", "r.json", "--armature", "a.json", "--frames", "f", "--readings", "t",
                  "-o", "{OUT}"], "file"),
    ("indicators --png", ["indicators", "x.blend", "--object", "A", "--target", "B", "--png", "{OUT}"], "file"),
    ("indicators --log", ["indicators", "x.blend", "--object", "A", "--target", "B", "--log", "{OUT}"], "file"),
    ("assemble", ["assemble", "r.json", "-o", "{OUT}"], "folder"),
    ("live --take", ["live", "r.json", "--take", "{OUT}"], "file"),
    ("assist --take", ["assist", "r.json", "--take", "{OUT}"], "file"),
]
NAMES = {"file": "out.json", "folder": "frames"}


def _unwritable(tmp_path, how, kind):
    """An output path of ``kind`` that cannot be written, made the ``how`` way."""
    if how == "file-as-parent":
        (tmp_path / "afile.txt").write_text("not a folder")
        return tmp_path / "afile.txt" / NAMES[kind]
    if how == "proc":
        if not Path("/proc/self").is_dir():
            pytest.skip("no /proc here")
        return Path("/proc") / "waldo-test" / NAMES[kind]
    if how == "read-only":
        if os.geteuid() == 0:
            pytest.skip("root writes into a read-only (chmod 555) folder; file-as-parent and /proc cover root")
        ro = tmp_path / "ro"
        ro.mkdir()
        ro.chmod(0o555)
        return ro / NAMES[kind]
    raise AssertionError(how)


def _run(capsys, argv, out):
    rc = main([str(out) if a == "{OUT}" else a for a in argv])
    return rc, capsys.readouterr()


@pytest.mark.parametrize("how", ["file-as-parent", "proc", "read-only"])
@pytest.mark.parametrize("name,argv,kind", COMMANDS, ids=[c[0] for c in COMMANDS])
def test_an_unwritable_output_is_one_line_exit_2_before_any_work(tmp_path, capsys, name, argv, kind, how):
    out = _unwritable(tmp_path, how, kind)
    try:
        rc, cap = _run(capsys, argv, out)
    finally:
        if how == "read-only":
            (tmp_path / "ro").chmod(0o755)
    assert rc == 2, cap
    lines = cap.err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("waldo: cannot write ") and str(out) in lines[0], cap.err
    assert cap.out == ""                                   # nothing done before the refusal
    assert not out.exists()


@pytest.mark.parametrize("name,argv,kind", [c for c in COMMANDS if c[2] == "file"],
                         ids=[c[0] for c in COMMANDS if c[2] == "file"])
def test_a_folder_where_a_file_is_meant_is_refused_and_never_renamed(tmp_path, capsys, name, argv, kind):
    d = tmp_path / "adir"
    d.mkdir()
    (d / "notes.txt").write_text("mine")
    for given in (str(d), str(d) + "/", str(tmp_path / "d2") + "/"):     # an existing folder; one named by a /
        rc, cap = _run(capsys, argv, given)
        assert rc == 2 and "a folder" in cap.err and len(cap.err.strip().splitlines()) == 1, cap.err
    assert sorted(p.name for p in tmp_path.iterdir()) == ["adir"] and (d / "notes.txt").read_text() == "mine"


@pytest.mark.parametrize("name,argv,kind", [c for c in COMMANDS if c[2] == "folder"],
                         ids=[c[0] for c in COMMANDS if c[2] == "folder"])
def test_a_file_where_a_folder_is_meant_is_refused_and_left_alone(tmp_path, capsys, name, argv, kind):
    f = tmp_path / "frames"
    f.write_text("my notes")
    rc, cap = _run(capsys, argv, f)
    assert rc == 2 and "is a file, not a folder" in cap.err and len(cap.err.strip().splitlines()) == 1
    assert f.read_text() == "my notes" and sorted(p.name for p in tmp_path.iterdir()) == ["frames"]


OUTPUT_FLAGS = {"-o", "--output", "--out", "--png", "--take", "--log"}


def _leaf_parsers(parser, prog=()):
    subs = [a for a in parser._actions if isinstance(a, argparse._SubParsersAction)]
    if not subs:
        yield " ".join(prog), parser
    for a in subs:
        for name, p in a.choices.items():
            yield from _leaf_parsers(p, prog + (name,))


def test_every_output_option_of_every_command_is_checked():
    """Walk every command's parser: each output option is declared through assist.outputs.add_output."""
    seen, unchecked = set(), []
    for prog, p in _leaf_parsers(build_parser()):
        declared = {dest for dest, _ in (p.get_default("_outputs") or ())}
        for a in p._actions:
            if OUTPUT_FLAGS & set(a.option_strings):
                seen.add(f"{prog} {a.option_strings[-1]}")
                if a.dest not in declared:
                    unchecked.append(f"waldo {prog} {'/'.join(a.option_strings)}")
    assert not unchecked, unchecked
    covered = {" ".join(argv[: argv.index("{OUT}") - 1]) for _, argv, _ in COMMANDS}
    assert len(seen) >= len(COMMANDS) and all(any(c.startswith(s.split(" -")[0]) for c in covered) for s in seen)


@pytest.mark.parametrize("argv", [["ev3-sim", "--port", "99999"], ["ev3-sim", "--port", "-1"],
                                  ["ev3-sim", "--beacon-port", "65536"], ["ev3", "scan", "--beacon-port", "x"],
                                  ["live", "r.json", "--blender-port", "70000"], ["assist", "r.json", "--port", "1e9"]])
def test_a_bad_port_number_is_one_line_exit_2(capsys, argv):
    with pytest.raises(SystemExit) as e:
        main(argv)
    err = capsys.readouterr().err
    assert e.value.code == 2 and err.startswith("waldo: ") and "port number" in err
    assert len(err.strip().splitlines()) == 1


def test_a_bad_port_inside_a_brick_address_is_one_line_exit_2(capsys):
    assert main(["ev3", "ports", "--brick", "wifi:127.0.0.1:99999:0016535f1234"]) == 2
    err = capsys.readouterr().err
    assert err.startswith("waldo: ") and "not a port number" in err


def test_through_a_real_process_no_traceback(tmp_path):
    """The same refusals in a child process: stderr is exactly one waldo: line (ev3-sim --port 99999 used to
    end in an OverflowError traceback, blender-addon -o RO/w.zip in an OSError one)."""
    (tmp_path / "afile.txt").write_text("x")
    for argv in (["ev3-sim", "--port", "99999"], ["blender-addon", "-o", str(tmp_path / "afile.txt" / "w.zip")],
                 ["render", "scene", SCENE, "-o", str(tmp_path / "afile.txt" / "frames")]):
        r = subprocess.run([sys.executable, "-m", "waldo.assist.cli", *argv], cwd=ROOT, capture_output=True,
                           text=True, timeout=120)
        assert r.returncode == 2 and "Traceback" not in r.stderr, r.stderr
        assert r.stderr.startswith("waldo: ") and len(r.stderr.strip().splitlines()) == 1, r.stderr


def test_rebuilding_the_same_extension_makes_no_backup(tmp_path, capsys):
    out = tmp_path / "waldo.zip"
    assert main(["blender-addon", "-o", str(out)]) == 0
    first = out.read_bytes()
    assert main(["blender-addon", "-o", str(out)]) == 0
    assert "previous file kept" not in capsys.readouterr().out
    assert sorted(p.name for p in tmp_path.iterdir()) == ["waldo.zip"] and out.read_bytes() == first


def test_missing_parent_folders_are_made_not_refused(tmp_path, capsys):
    out = tmp_path / "new" / "deep" / "t.oni"
    assert main(["camera", "record", "--device", "pattern:2", "-o", str(out)]) == 0, capsys.readouterr().err
    assert "wrote 2 frames" in capsys.readouterr().out and out.is_file()
    with pytest.raises(SystemExit):                         # argparse: bad option, before the output check
        main(["camera", "record", "--device", "pattern:2", "-o", str(tmp_path / "n2" / "t.oni"), "--fps", "x"])
    assert not (tmp_path / "n2").exists()                  # a refused command makes no folders
