"""``waldo map --decompositions`` on a big rig: a summary a person can read, nothing of the best lost.

The facts are the JSON listing of the same command (every candidate in full) and the armature file.
"""
import contextlib
import io
import json
from pathlib import Path

import pytest

from waldo.assist.cli import main

ROOT = Path(__file__).resolve().parents[1]
WOLF = [str(ROOT / "examples/rigify/wolf.json"), "--elements", "3xlarge,1xmedium,hip", "--decompositions"]


def _run(*argv):
    buf = io.StringIO()
    with contextlib.redirect_stdout(buf):
        assert main(["map", *argv]) == 0
    return buf.getvalue()


@pytest.fixture(scope="module")
def wolf():
    return _run(*WOLF), json.loads(_run(*WOLF, "--json"))["decompositions"]


def test_wolf_decompositions_are_summarised(wolf):
    text, decs = wolf
    lines = text.splitlines()
    assert len(text) < 15000 and max(map(len, lines)) <= 120        # it was 177 000 characters on 72 lines
    assert f"{len(decs)} candidate decompositions" in text
    assert f"cost {decs[0]['cost']:.3f} to {decs[-1]['cost']:.3f}" in text
    best = decs[0]["partitions"]
    listing = text[text.index("   1. cost"):text.index("   2. cost")]
    for part in best:                                                # every partition of the best, once
        assert listing.count("{" + ", ".join(part) + "}") == 1, part
    groups = [ln.split(" (")[0].strip() for ln in listing.splitlines()[1:] if "): {" in ln]
    assert {"face", "left front paw", "right hind paw", "spine"} <= set(groups)
    assert len(groups) == len(set(groups))                           # one line group per region
    for i, d in enumerate(decs[1:12], 2):                            # the others: what they change
        row = text[text.index(f"{i:>4}. cost"):]
        row = row[:row.index(f"{i + 1:>4}. cost")] if i < 12 else row
        assert f"{d['cost']:.3f}" in row and "as 1, but" in row
        changed = [p for p in d["partitions"] if p not in best]
        assert all("{" + ", ".join(p) + "}" in " ".join(row.split()) for p in changed)
    assert f"and {len(decs) - 12} more" in text and "--json lists every one" in text


def test_drone_decompositions_stay_whole():
    text = _run(str(ROOT / "examples/drone.json"), "--elements", "3xlarge,1xmedium,1xultrasonic,hip",
                "--decompositions")
    assert "{Head}  {Wheel, Body, Arm.L, Arm.R}" in text and "3 candidate decompositions" in text
    assert "as 1, but {Wheel, Body} {Arm.L} {Arm.R} for {Wheel, Body, Arm.L, Arm.R}" in " ".join(text.split())
