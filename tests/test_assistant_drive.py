"""Voice and touch drive the assistant; the side-by-side view without a camera (the assistant in a child
process, the simulated brick over the real EV3 protocol, the real voice grammar of the rig map)."""
import json
from pathlib import Path

import pytest

from waldo.assist.assembly import make_plan
from waldo.assist.assistant.rig import AssistantRig
from waldo.assist.cli import main

ROOT = Path(__file__).resolve().parents[1]
pytestmark = pytest.mark.xdist_group("assistant")


def _wait(rig, cond, timeout=6.0):
    import time
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        st = rig.call("state")
        if st["state"] and cond(st):
            return st
        time.sleep(0.1)
    raise AssertionError(f"not reached: {st}")


def test_touch_and_voice_step_the_side_by_side_assembly(tmp_path):
    path = tmp_path / "lamp.rigmap.json"
    assert main(["map", str(ROOT / "examples" / "lamp.json"), "--elements", "3xlarge,1xmedium,1xtouch,hip",
                 "-o", str(path)]) == 0
    rigmap = json.loads(path.read_text())
    plan = make_plan(rigmap)
    touch_port = next(p for p, v in plan["ports"].items() if v and v["type"] == "touch")
    with AssistantRig(plan, rigmap, camera=False, session={"advance_s": 60.0}) as rig:
        st = _wait(rig, lambda s: s["state"]["devices"]["camera"].startswith("none"))
        assert st["state"]["stage"] == "assembly" and st["step"] == 1
        rig.call("plug", **{touch_port: "touch"})
        rig.call("set", **{touch_port: 0})
        _wait(rig, lambda s: any(r["id"] == "touch1" for r in s["state"]["readings"]))
        rig.call("set", **{touch_port: 1})                     # a press: the next step
        _wait(rig, lambda s: s["step"] == 2)
        rig.call("say", phrase="next frame")                  # voice: on
        _wait(rig, lambda s: s["step"] == 3)
        rig.call("say", phrase="previous frame")              # and back
        _wait(rig, lambda s: s["step"] == 2)
        rig.call("say", phrase="register")                   # not in the assembly stage: it says so
        st = _wait(rig, lambda s: "rest-pose stage" in (s["state"]["message"] or ""))
        assert st["stage"] == "assembly" and st["state"]["registered"] is None


def test_a_take_being_recorded_survives_the_brick_going_away(tmp_path):
    import time
    from waldo.capture.take import read_take
    path = tmp_path / "lamp.rigmap.json"
    assert main(["map", str(ROOT / "examples" / "lamp.json"), "--elements", "3xlarge,1xmedium,hip",
                 "-o", str(path)]) == 0
    plan = make_plan(json.loads(path.read_text()))
    take = tmp_path / "take.jsonl"
    with AssistantRig(plan, camera=False, take=str(take)) as rig:
        rig.call("plug", D="medium")
        rig.call("set", D=10.0)
        st = _wait(rig, lambda s: "take" in s["state"]["devices"] and s["state"]["devices"]["brick"] == "connected")
        time.sleep(0.5)
        rig.call("brick", on=False)
        _wait(rig, lambda s: s["state"]["devices"]["brick"] == "gone")
        time.sleep(0.5)
        rig.call("set", D=20.0)
        rig.call("brick", on=True)
        _wait(rig, lambda s: s["state"]["devices"]["brick"] == "connected")
        time.sleep(0.5)
        assert "records" in st["state"]["devices"]["take"]
    t = read_take(take)                                        # the project's own reader
    samples = t.samples
    vals = [s["values"].get("medium1") for s in samples if not s.get("stale")]
    assert 10.0 in vals and 20.0 in vals                       # before and after the brick came back
    assert any(s.get("stale") for s in samples)                # the gap is recorded as such
    seqs = [s["seq"] for s in samples]
    assert seqs == sorted(seqs) and len(set(seqs)) == len(seqs)
