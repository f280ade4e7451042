"""The LEGO ghost in a real browser: the next step's LEGO parts where the scene's truth puts them (3 px).

The scene is the LEGO prop (:func:`assist.assembly.lego.design_prop`) being built, each link's tag where its
``layout.json`` puts it (:class:`assist.assistant.scenes.LegoScenes`), tracked by the real tracker with
that layout.  Facts, not from the code under test: the renderer's truth (the links' poses), the step's parts
read back from ``prop.mpd`` (type-1 lines parsed here, per the LDraw spec), the LDraw parts' own vertices
projected with the intrinsics (``projected_bbox``), the picture the browser shows.
"""
import json
from pathlib import Path

import cv2
import numpy as np
import pytest

pytest.importorskip("playwright")
if not Path("/usr/bin/chromium").exists():
    pytest.skip("Debian's chromium is not installed (tools/install-apt.sh)", allow_module_level=True)

from assistant_fixtures import ROOT, lamp_rigmap, open_page  # noqa: E402
from ldraw_fixtures import lib  # noqa: E402,F401  (fixture: skips without an LDraw library)
from test_assistant_browser import changed, save, settled, shown  # noqa: E402
from test_assistant_compose import LDRAW_TO_PROP, _mpd_parts  # noqa: E402
from waldo.assist.assembly import make_plan  # noqa: E402
from waldo.assist.assembly.lego import design_prop  # noqa: E402
from waldo.assist.assembly.lego.mpd import write_mpd  # noqa: E402
from waldo.assist.assistant.rig import AssistantRig  # noqa: E402
from waldo.assist.assistant.scenes import LegoScenes  # noqa: E402

GHOST_THR = 30        # summed |RGB| change: the ghost over a background of much its own colour (JPEG noise < 30)
pytestmark = pytest.mark.xdist_group("assistant")


@pytest.fixture(scope="module")
def lamp(tmp_path_factory):
    doc = lamp_rigmap(tmp_path_factory.mktemp("lego"))
    arm = json.loads((ROOT / "examples" / "lamp.json").read_text())
    return make_plan(doc), doc["configurations"][0], {b["name"]: b["parent"] for b in arm["bones"]}


@pytest.fixture(scope="module")
def rig(lamp):
    plan, config, parents = lamp
    with AssistantRig(plan, lego={"config": config, "parents": parents}, session={"advance_s": 1e9}) as r:
        yield r


@pytest.fixture(scope="module")
def page(rig):
    with open_page(rig.url) as pg:
        yield pg


def goto_step(rig, page, step):
    """The user steps on ("next", "back") until the page shows assembly step ``step``."""
    while page.evaluate("window.waldo.state.step") != step:
        k = page.evaluate("window.waldo.state.step")
        rig.call("action", name="next" if k < step else "back")
        page.wait_for_function(f"window.waldo.state.step !== {k}", timeout=5000)


@pytest.mark.parametrize("step,element,on", [(2, "medium1", "base"), (3, "large2", "medium1")])
def test_the_lego_ghost_is_where_the_truth_puts_the_steps_parts(lamp, rig, page, lib, step, element, on):  # noqa: F811
    from waldo.render.ldraw.draw import projected_bbox
    plan, config, parents = lamp
    prop = design_prop(config, parents=parents)
    scenes = LegoScenes(prop, plan)
    rig.call("action", name="stage", args={"name": "assembly"})
    goto_step(rig, page, step)
    shot = rig.call("show", upto=step - 1)
    settled(page)
    page.wait_for_function("(window.waldo.shownState || {}).ghost && window.waldo.shownState.ghost.kind === 'lego'",
                           timeout=20000)                              # once the link it goes on is tracked
    img, st = shown(page)
    assert st["step"] == step and st["ghost"]["kind"] == "lego" and st["ghost"]["on"] == on
    save(f"assembly-lego-step{step}.png", img)
    K, truth = np.array(shot["K"]), shot["truth"]
    # the parent link's true pose: the box standing in for it (scene order = the layout's links)
    box = f"box{list(scenes.tags).index(on) + 1}"
    T_link = scenes.T_cam_link(on, truth["bricks"][box]["T_cam_brick"])
    blk = next(b for b in prop.blocks if b.element == element)
    T_cam_prop = T_link @ np.linalg.inv(scenes.frames[on])
    S = T_cam_prop.copy()
    S[:3, 3] /= 0.0004                                                  # metres -> LDU
    mpd = write_mpd(prop)
    files = [f"{blk.id}.ldr", f"{prop.tags[blk.child]['block']}.ldr"]
    parts = [(p, c, S @ LDRAW_TO_PROP @ M) for f in files for p, c, M in _mpd_parts(mpd, f)]
    assert sorted(p.removesuffix(".dat") for p, _c, _M in parts) == sorted(st["ghost"]["parts"])
    boxes = np.array([projected_bbox(lib, pl, K, np.eye(4)) for pl in parts])
    u0, v0 = boxes[:, 0].min(), boxes[:, 1].min()
    u1, v1 = boxes[:, 2].max(), boxes[:, 3].max()
    diff = changed(img, shot["color"], thr=GHOST_THR)
    diff[:27] = False                                                  # the banner
    outlines = np.zeros(diff.shape, np.uint8)                          # and the tags' outlines and ids
    for tb in truth["bricks"].values():
        for tag in tb["tags"].values():
            if tag["corners_px"] is not None:
                q = [np.round(np.array(tag["corners_px"])).astype(np.int32)]
                cv2.polylines(outlines, q, True, 1, 7)
                cx, cy = np.mean(tag["corners_px"], axis=0).astype(int)           # its id, written there
                outlines[cy - 9:cy + 8, cx - 9:cx + 10] = 1
    diff &= ~outlines.astype(bool)
    a, b = int(np.floor(u0)) - 3, int(np.ceil(u1)) + 4
    c, d = int(np.floor(v0)) - 3, int(np.ceil(v1)) + 4
    ys, xs = np.nonzero(diff[max(c, 0):d, max(a, 0):b])
    assert len(xs) > 300
    got = (xs.min() + max(a, 0), ys.min() + max(c, 0), xs.max() + max(a, 0), ys.max() + max(c, 0))
    assert np.allclose(got, (u0, v0, u1, v1), atol=3.0), (got, (u0, v0, u1, v1))


def test_a_lego_step_verifies_when_its_link_is_tracked_on_its_parent_and_its_port_is_plugged(lamp, rig, page):
    """Step 2 (the medium motor on the base): not verified while its link is not built (its tag panel
    unseen) or its port is empty; verified (the tick) once the rendered scene shows the link in place on
    the base and the simulated brick reports the motor in its port."""
    plan, _config, _parents = lamp
    step = plan["steps"][1]
    rig.call("action", name="stage", args={"name": "assembly"})
    goto_step(rig, page, 2)
    rig.call("plug", **{step["port"]: "none"})
    rig.call("show", upto=1)                                           # the base alone
    settled(page)
    page.wait_for_function("((window.waldo.shownState || {}).checks || {}).pose === false", timeout=20000)
    st = page.evaluate("window.waldo.shownState")
    assert not st["verified"] and any(f"{step['element']} is not seen" in p for p in st["problems"])
    rig.call("show", upto=2)                                           # its link in place: the pose holds
    settled(page)
    page.wait_for_function("((window.waldo.shownState || {}).checks || {}).pose === true", timeout=20000)
    assert page.evaluate("window.waldo.state.verified") is False       # the port is still empty
    rig.call("plug", **{step["port"]: step["type"]})
    page.wait_for_function("window.waldo.state.verified === true", timeout=20000)
    assert page.evaluate("window.waldo.state.step") == 2               # (advance_s: the user steps on here)
