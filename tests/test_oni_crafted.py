"""Crafted .oni recordings (impossible video modes, timestamps going back, FIFOs): every command that
reads one says what is wrong in one line and exits 2 -- never a traceback, never a hang."""
import os
import re
import struct
import subprocess
import sys

import pytest

from waldo.assist.cli import main
from waldo.capture.rgbd import OniWriter
from waldo.capture.rgbd.openni_runtime import candidate_dirs
from waldo.capture.rgbd.pattern import PatternSource

HAVE_OPENNI = bool(candidate_dirs())
N = 4


def _patch_mode(data, w, h):
    """Rewrite both nodes' xnMapOutputMode / xnSupportedMapOutputModes (found by their names, not our reader)."""
    b = bytearray(data)
    for name in (b"xnMapOutputMode\x00", b"xnSupportedMapOutputModes\x00"):
        for m in re.finditer(re.escape(name), data):
            struct.pack_into("<II", b, m.end() + 4, w, h)
    return bytes(b)


@pytest.fixture(scope="module")
def crafted(tmp_path_factory):
    d = tmp_path_factory.mktemp("crafted")
    frames = list(PatternSource(N))
    with OniWriter(d / "good.oni", frames[0].intrinsics) as w:
        for f in frames:
            w.write(f)
    data = (d / "good.oni").read_bytes()
    files = {"zero": _patch_mode(data, 0, 0), "wzero": _patch_mode(data, 160, 0),
             "huge": _patch_mode(data, 100000, 100000)}
    back = bytearray(data)
    new_data = [m.start() for m in re.finditer(re.escape(b"NIR\x00" + struct.pack("<I", 0x0A)), data)]
    for at in new_data[4:6]:                       # frame 3 (depth and colour) goes back to t = 1 us
        struct.pack_into("<Q", back, at + 28, 1)
    files["backward"] = bytes(back)
    for name, blob in files.items():
        (d / f"{name}.oni").write_bytes(blob)
    os.mkfifo(d / "fifo.oni")
    return d, new_data[4]


def _run(capsys, *argv):
    rc = main(list(argv))
    out, err = capsys.readouterr()
    return rc, out, err


def _commands(path, out):
    cmds = [["camera", "play", "--quiet", str(path)],
            ["camera", "record", "--device", f"onipy:{path}", "-o", str(out)],
            ["body", "watch", "--oni", str(path)]]
    if HAVE_OPENNI:
        cmds += [["camera", "play", "--quiet", "--openni", str(path)],
                 ["camera", "record", "--device", f"oni:{path}", "-o", str(out)]]
    return cmds


@pytest.mark.parametrize("name,mode", [("zero", "0x0"), ("wzero", "160x0"), ("huge", "100000x100000")])
def test_impossible_video_modes(crafted, capsys, tmp_path, name, mode):
    d, _ = crafted
    for argv in _commands(d / f"{name}.oni", tmp_path / "out.oni"):
        rc, _, err = _run(capsys, *argv)
        lines = err.strip().splitlines()
        assert rc == 2 and len(lines) == 1 and lines[0].startswith("waldo: "), (argv, err)
        assert f"{mode} video mode" in lines[0], (argv, err)


def test_timestamps_going_back(crafted, capsys, tmp_path):
    d, at = crafted
    for argv in _commands(d / "backward.oni", tmp_path / "out.oni"):
        rc, out, err = _run(capsys, *argv)
        lines = err.strip().splitlines()
        assert rc == 2 and len(lines) == 1, (argv, err)
        assert "goes back" in lines[0] and f"at byte {at}" in lines[0] and "2 frame(s) before it" in lines[0]
    # the salvage copy (record from the damaged file) kept the two frames before the damage
    rc, out, _ = _run(capsys, "camera", "play", str(tmp_path / "out.oni"))
    assert rc == 0 and "2 frames" in out and "-" not in out.splitlines()[-1].split(", ")[-1]


def test_registration_frames_from_crafted_files(crafted):
    from waldo.assist.registration.inputs import FramesError, read_frames
    d, _ = crafted
    for name, words in (("zero", "0x0 video mode"), ("backward", "goes back"), ("fifo", "not a regular file")):
        with pytest.raises(FramesError, match=words):
            read_frames(d / f"{name}.oni", 10)


def test_fifo_is_refused_not_waited_on(crafted, tmp_path):
    d, _ = crafted
    fifo = d / "fifo.oni"
    argvs = [["camera", "play", str(fifo)], ["camera", "record", "--device", f"onipy:{fifo}", "-o",
                                            str(tmp_path / "o.oni")],
             ["camera", "record", "--device", "pattern:2", "-o", str(fifo)]]
    if HAVE_OPENNI:
        argvs.append(["camera", "play", "--openni", str(fifo)])
    for argv in argvs:
        r = subprocess.run([sys.executable, "-m", "waldo.assist.cli", *argv], capture_output=True, text=True,
                           timeout=60, stdin=subprocess.DEVNULL)
        assert r.returncode == 2 and len(r.stderr.strip().splitlines()) == 1, (argv, r.stderr)
        assert "not a regular file" in r.stderr, (argv, r.stderr)
    assert fifo.exists() and not fifo.is_file()       # the FIFO was not renamed to a backup or replaced
