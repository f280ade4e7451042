"""Faults said on the page within a second, and gone once the device is back: Blender closed, a recording
that ended (the camera unplugged and the brick gone: test_assistant_browser.py).

Blender is stood in for by the live link's own server (the real protocol, its real tick loop, no bpy);
the assistant links to it as ``waldo assist --blender`` does.  The page is Debian's chromium.
"""
import json
import time
from pathlib import Path

import pytest

pytest.importorskip("playwright")
if not Path("/usr/bin/chromium").exists():
    pytest.skip("Debian's chromium is not installed (tools/install-apt.sh)", allow_module_level=True)

from assistant_fixtures import ROOT, lamp_rigmap, open_page  # noqa: E402
from waldo.assist.assembly import make_plan  # noqa: E402
from waldo.assist.assistant.rig import AssistantRig  # noqa: E402

TOKEN = "faults-test-token-0123456789"
OUT = ROOT / "out" / "assistant-tests"
pytestmark = pytest.mark.xdist_group("assistant")


@pytest.fixture(scope="module")
def rig(tmp_path_factory):
    doc = lamp_rigmap(tmp_path_factory.mktemp("faults"))
    with AssistantRig(make_plan(doc), rigmap=doc, blender=True, blender_token=TOKEN) as r:
        yield r


@pytest.fixture(scope="module")
def page(rig):
    with open_page(rig.url) as pg:
        yield pg


def alert(page):
    return page.inner_text("#alert")


def said_within(page, words, seconds=1.0):
    """Seconds until the page's alert says ``words`` (fails past ``seconds``)."""
    t = time.perf_counter()
    page.wait_for_function(f"document.getElementById('alert').textContent.includes({json.dumps(words)})",
                           timeout=int(1000 * seconds))
    return time.perf_counter() - t


def test_blender_closed_is_said_within_a_second_and_the_link_comes_back(rig, page):
    page.wait_for_function("window.waldo.state && window.waldo.state.devices.Blender === 'linked'", timeout=15000)
    # nothing said before Blender closes (on a loaded machine the simulated brick can miss its 0.25 s reply
    # deadline once, and the page says so until it answers again: wait for that to clear)
    page.wait_for_function("document.getElementById('alert').textContent === ''", timeout=10000)
    assert "configuration" in rig.call("blender", on=True)["applied"]    # the link selected one in "Blender"
    rig.call("blender", on=False)                                        # Blender closed
    assert said_within(page, "Blender") < 1.0
    assert page.evaluate("window.waldo.state.devices.Blender") == "not linked"
    OUT.mkdir(parents=True, exist_ok=True)
    page.screenshot(path=str(OUT / "fault-blender-closed.png"))      # the page as the user sees it
    rig.call("blender", on=True)                                         # Blender open again
    page.wait_for_function("window.waldo.state.devices.Blender === 'linked'", timeout=10000)
    page.wait_for_function("document.getElementById('alert').textContent === ''", timeout=5000)


def test_a_recording_that_ends_is_said_within_a_second_and_plays_again(rig, page):
    page.wait_for_function("document.getElementById('alert').textContent === ''", timeout=10000)
    rig.call("camera", end=True)
    assert said_within(page, "the recording has ended") < 1.0
    page.screenshot(path=str(OUT / "fault-recording-ended.png"))
    f = page.evaluate("window.waldo.frame")
    page.wait_for_function(f"window.waldo.frame > {f + 5}", timeout=5000)           # the view goes on
    page.wait_for_function("document.getElementById('alert').textContent === ''", timeout=5000)
