"""Voice phrases a person would say (issue 12 item 8): plain dictionary words, unique, the side first.

The dictionary is pocketsphinx's own cmudict file, read here line by line (not through the
recogniser's grammar code); the command phrases are the recogniser's fixed list.
"""
import copy
import json
import os
import re
import subprocess
import sys
from pathlib import Path

import pytest

from waldo.mapping.armature import load_armature
from waldo.mapping.configuration import rename
from waldo.mapping.elements import parse_elements
from waldo.mapping.options import MappingOptions
from waldo.mapping.phrases import body_part, number_words, region, spoken
from waldo.mapping.solver import solve

ROOT = Path(__file__).resolve().parents[1]
RIGS = {"wolf": ("examples/rigify/wolf.json", "3xlarge,1xmedium,hip"),
        "drone": ("examples/drone.json", "3xlarge,1xmedium,1xultrasonic,hip"),
        "lamp": ("examples/lamp.json", "3xlarge,1xmedium,hip"),
        "human": ("examples/rigify/human.json", "3xlarge,1xmedium,hip")}


@pytest.fixture(scope="module")
def cmudict_words():
    ps = pytest.importorskip("pocketsphinx")
    path = os.path.join(ps.get_model_path(), "en-us", "cmudict-en-us.dict")
    with open(path, encoding="utf-8") as f:
        return {re.sub(r"\(\d+\)$", "", line.split()[0]) for line in f if line.strip()}


@pytest.fixture(scope="module")
def solved():
    out = {}
    for name, (path, elements) in RIGS.items():
        arm = load_armature(ROOT / path)
        out[name] = (arm, solve(arm, parse_elements(elements), MappingOptions()).configurations)
    return out


def _namings(arm, configs):
    body = rename(copy.deepcopy(configs), arm, "body")
    return {"bones": configs, "body": body}


def test_every_word_of_every_phrase_is_in_cmudict_and_phrases_are_unique(solved, cmudict_words):
    from waldo.assist.speech.grammar import COMMAND_PHRASES
    for rig, (arm, configs) in solved.items():
        for naming, confs in _namings(arm, configs).items():
            phrases = [c.phrase for c in confs]
            assert len(set(phrases)) == len(phrases), (rig, naming)
            assert len({c.name for c in confs}) == len(confs), (rig, naming)
            assert not set(phrases) & set(COMMAND_PHRASES), (rig, naming)
            for p in phrases:
                words = p.split()
                assert words and all(w.isalpha() and w.islower() for w in words), (rig, naming, p)
                missing = [w for w in words if w not in cmudict_words]
                assert not missing, (rig, naming, p, missing)
                assert not [w for w in words if len(w) == 1], (rig, naming, p)      # no "r palm", "lip t"
                if "left" in words or "right" in words:
                    assert words[0] in ("left", "right"), (rig, naming, p)          # the side first


def test_the_paper_examples_keep_their_phrases(solved):
    assert [c.phrase for c in solved["drone"][1]] == ["head", "wheel"]
    assert [c.phrase for c in solved["lamp"][1]] == ["base"]


def test_rigify_names_become_words():
    wolf = load_armature(ROOT / "examples/rigify/wolf.json")
    human = load_armature(ROOT / "examples/rigify/human.json")
    assert spoken("r_palm.04.R", wolf) == "right rear palm four"
    assert spoken("f_palm.04.L", wolf) == "left front palm four"
    assert spoken("f_index.01.L", human) == "left index one"       # the human's f_ is a finger
    assert spoken("lip.T.L.001") == "left upper lip one"
    assert spoken("upper_arm.L") == "left upper arm"
    assert spoken("spine.010") == "spine ten" and number_words(42) == "forty two"
    assert body_part(wolf, "f_pinky.02.R") == "right front paw pinky"
    assert body_part(wolf, "r_palm.01.L") == "left hind paw palm"
    assert body_part(wolf, "front_shin.L") == "left front leg"
    assert body_part(human, "f_index.02.R") == "right hand index"
    assert region(wolf, "f_ring.03.L") == "left front paw" and region(wolf, "lid.T.L") == "face"


def test_names_by_body_part_in_the_rig_map_and_the_recogniser(tmp_path, cmudict_words):
    out = tmp_path / "wolf.rigmap.json"
    r = subprocess.run([sys.executable, "-m", "waldo.assist.cli", "map", str(ROOT / RIGS["wolf"][0]), "--elements",
                        RIGS["wolf"][1], "--names", "body", "-o", str(out)], capture_output=True, text=True,
                       cwd=ROOT, timeout=300)
    assert r.returncode == 0, r.stderr
    doc = json.loads(out.read_text())
    phrases = [c["phrase"] for c in doc["configurations"]]
    assert "left front paw pinky" in phrases and "right hind paw palm" in phrases
    assert len(set(phrases)) == len(phrases) == len(doc["configurations"])
    assert f'say "left front paw pinky" -> left front paw pinky:' in r.stdout
    pytest.importorskip("pocketsphinx")
    from waldo.assist.speech.grammar import COMMAND_PHRASES, build_grammar
    g = build_grammar(doc)                                          # the recogniser takes it as it is
    own = {w for p in COMMAND_PHRASES for w in p.split()}
    assert set(g.added) <= own                                      # no phrase word needed a made-up pronunciation
    for c in doc["configurations"]:
        assert g.parse(c["phrase"]).configuration == c["name"]
