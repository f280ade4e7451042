"""The assistant page in a real browser (Debian's chromium driven by Playwright), on rendered scenes.

Facts, none from the code under test: the renderer's ground truth (tag corners, brick poses) projected
here with the intrinsics, the LDraw part's own vertices (``projected_bbox``) at the plan's pose on the
*true* parent pose, the image the browser displays (read back from its canvas), the simulated brick
speaking the real EV3 protocol.  The assistant runs in a child process (:mod:`assist.assistant.rig`).
"""
import base64
import json
import time
from pathlib import Path

import cv2
import numpy as np
import pytest

pytest.importorskip("playwright")
if not Path("/usr/bin/chromium").exists():
    pytest.skip("Debian's chromium is not installed (tools/install-apt.sh)", allow_module_level=True)

from assistant_fixtures import lamp_rigmap, open_page  # noqa: E402
from waldo.assist.assembly import make_plan  # noqa: E402
from waldo.assist.assistant.compose import ARROW_RADIUS_M as ARM  # noqa: E402
from waldo.assist.assistant.ghost import placement  # noqa: E402
from waldo.assist.assistant.rig import AssistantRig  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
ANGLES = {"medium1": 12.0, "large2": -15.0, "large3": 30.0, "large1": 35.0}
NEAR_REST = {"medium1": 1.0, "large2": -1.5, "large3": 1.5, "large1": -1.0}     # well within the 5° tolerance
OUT = ROOT / "out" / "assistant-tests"
pytestmark = pytest.mark.xdist_group("assistant")


@pytest.fixture(scope="module")
def plan(tmp_path_factory):
    return make_plan(lamp_rigmap(tmp_path_factory.mktemp("asst")))


@pytest.fixture(scope="module")
def rig(plan):
    with AssistantRig(plan, session={"advance_s": 0.3}) as r:
        yield r


@pytest.fixture(scope="module")
def page(rig):
    with open_page(rig.url, viewport={"width": 1280, "height": 720}) as pg:
        yield pg


def displayed(page, after=None):
    """The image on the page's canvas (RGB) once a frame newer than ``after`` is shown."""
    return shown(page, after)[0]


def _rgb(data_url):
    png = np.frombuffer(base64.b64decode(data_url.split(",", 1)[1]), np.uint8)
    return cv2.cvtColor(cv2.imdecode(png, cv2.IMREAD_COLOR), cv2.COLOR_BGR2RGB)


def shown(page, after=None):
    """(the image on the page's canvas (RGB), the state sent with that very frame), read at one instant."""
    if after is not None:
        page.wait_for_function(f"window.waldo.frame > {after}", timeout=5000)
    url, st = page.evaluate("[document.getElementById('view').toDataURL('image/png'), window.waldo.shownState]")
    return _rgb(url), st


def shown_when(page, cond_js, timeout=20.0):
    """:func:`shown` of the first picture whose own state meets ``cond_js`` (a JS condition on ``st``): the
    picture and the state are read in one evaluation, so a later frame cannot stand in for the one awaited."""
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        url, st = page.evaluate("(() => { const st = window.waldo.shownState;"
                                f" return (st && ({cond_js})) ? [document.getElementById('view')"
                                ".toDataURL('image/png'), st] : [null, null]; })()")
        if url is not None:
            return _rgb(url), st
        time.sleep(0.05)
    st = page.evaluate("window.waldo.shownState") or {}
    brief = {k: st.get(k) for k in ("stage", "tags", "tracking", "all_ok", "text")}
    brief["motors"] = [(m.get("brick"), m.get("seen"), m.get("turn_deg")) for m in st.get("motors", [])]
    raise AssertionError(f"no picture on the page met {cond_js} within {timeout} s; the last shown: {brief}")


def settled(page, results=3, timeout=20000):
    """(image, its state) once the picture shows poses from ``results`` tracking results newer than now's
    (the tracker runs beside the compositor: a scene just changed is tracked a little later)."""
    seq0 = page.evaluate("((window.waldo.state || {}).tracking || {}).seq || 0")
    page.wait_for_function("window.waldo.shownState && (window.waldo.shownState.tracking || {}).seq >= "
                           f"{seq0 + results}", timeout=timeout)
    return shown(page)


def settled_seeing(page, n, also="true", timeout=30000):
    """:func:`settled`, then the first picture whose state sees at least ``n`` motors (``also``: a further JS
    condition on each motor ``m``): bricks lost when the scene changed are searched for a band of the frame
    per tracking result (capture.tags.search), so finding them all again takes a few results."""
    settled(page)
    return shown_when(page, f"(st.motors || []).filter(m => m.seen && ({also})).length >= {n}", timeout / 1000)


def wait_state(page, cond_js, timeout=6000):
    try:
        page.wait_for_function(f"window.waldo.state && ({cond_js})", timeout=timeout)
    except Exception:
        st = page.evaluate("window.waldo.state")
        raise AssertionError(f"the page's state did not meet {cond_js} within {timeout} ms: stage "
                             f"{st.get('stage')!r}, message {st.get('message')!r}, text {st.get('text')!r}") from None
    return page.evaluate("window.waldo.state")


def changed(img, raw, thr=80):
    """Pixels the overlay changed: a large difference that is not a lone pixel of JPEG noise."""
    m = (np.abs(img.astype(int) - raw.astype(int)).sum(axis=2) > thr).astype(np.uint8)
    return cv2.morphologyEx(m, cv2.MORPH_OPEN, np.ones((2, 2), np.uint8)).astype(bool)


def amber(img):
    """The ghost's tint: red and green alike, blue well below (the tag outlines are green, their dots red)."""
    R, G, B = (img[..., i].astype(int) for i in range(3))
    return (R > 60) & (np.abs(R - G) < 0.35 * np.maximum(R, G)) & (B < 0.75 * np.minimum(R, G))


def near(mask, u, v, r=3.0):
    ys, xs = np.nonzero(mask)
    return len(xs) and float(np.min(np.hypot(xs - u, ys - v))) <= r


def project(K, P):
    P = np.atleast_2d(P)
    uv = P @ np.asarray(K).T
    return uv[:, :2] / uv[:, 2:3]


def save(name, img, state=None):
    """The picture (and the state shown with it, beside it as JSON) in out/assistant-tests, to look at."""
    OUT.mkdir(parents=True, exist_ok=True)
    cv2.imwrite(str(OUT / name), cv2.cvtColor(img, cv2.COLOR_RGB2BGR))
    if state is not None:
        (OUT / name).with_suffix(".json").write_text(json.dumps(state, indent=1))


def shot_tags(rig, upto):
    """(tag id, truth) of box1's tags in the scene of steps 1..``upto``."""
    return list(rig.call("show", upto=upto)["truth"]["bricks"]["box1"]["tags"].items())


def test_assembly_ghost_and_tags_where_the_truth_projects_and_the_step_advances(rig, page, plan):
    from waldo.render.ldraw import Library
    from waldo.render.ldraw.draw import projected_bbox
    rig.call("plug", D="none")
    shot = rig.call("show", upto=1)
    st = wait_state(page, "window.waldo.state.step === 2", timeout=20000)   # the base alone verifies step 1
    assert st["stage"] == "assembly"
    settled(page)
    ids = [int(t) for t, tag in shot_tags(rig, 1) if tag["visible_fraction"] > 0.8]
    img, st = shown_when(page, f"{ids}.every(t => (st.tags || []).includes(t))")   # once its tags are detected
    assert st["step"] == 2
    save("assembly.png", img, st)
    raw, K, truth = shot["color"], np.array(shot["K"]), shot["truth"]
    diff = changed(img, raw)
    step = plan["steps"][1]
    T_box = np.array(truth["bricks"]["box1"]["T_cam_brick"])
    lib = Library()
    u0, v0, u1, v1 = projected_bbox(lib, placement(lib, step, T_box), K, np.eye(4))
    a, b = int(np.floor(u0)) - 3, int(np.ceil(u1)) + 4
    c, d = int(np.floor(v0)) - 3, int(np.ceil(v1)) + 4
    outlines = np.zeros(diff.shape, np.uint8)                           # leave out the tag outlines' pixels
    for tb in truth["bricks"].values():
        for tag in tb["tags"].values():
            if tag["corners_px"] is not None:
                cv2.polylines(outlines, [np.round(np.array(tag["corners_px"])).astype(np.int32)], True, 1, 7)
    # the ghost: amber, and changed from the camera's picture (a lower floor: its shaded side over a
    # background of much its own brightness changes a pixel by less than the overlays' lines do)
    ghost = changed(img, raw, thr=40) & amber(img) & ~outlines.astype(bool)
    ys, xs = np.nonzero(ghost[c:d, a:b])
    assert len(xs) > 200
    got = (xs.min() + a, ys.min() + c, xs.max() + a, ys.max() + c)
    # the part's own silhouette at the true pose, with the same tag-outline pixels left out (where the
    # ghost's edge runs under an outline, the picture cannot show it): its extents are the ghost's (3 px)
    from waldo.assist.assistant.compose import KEY
    from waldo.render.ldraw.draw import render_placements
    sil = render_placements(lib, [placement(lib, step, T_box)], K, np.eye(4), raw.shape[1], raw.shape[0],
                            background=KEY, supersample=1)
    sil = np.any(sil != np.round(np.array(KEY) * 255).astype(np.uint8), axis=2) & ~outlines.astype(bool)
    sy, sx = np.nonzero(sil)
    assert (u0 - 1 <= sx.min() and sx.max() <= u1 + 1 and v0 - 1 <= sy.min() and sy.max() <= v1 + 1)
    want = (sx.min(), sy.min(), sx.max(), sy.max())
    assert np.allclose(got, want, atol=3.0), (got, want, (u0, v0, u1, v1))
    left = ghost[int(v0):int(v1), max(0, a - 12):a - 1]                # nothing of the ghost beyond its edges
    top = ghost[max(27, c - 12):c - 1, int(u0):int(u1)]
    assert left.mean() < 0.05 and (top.size == 0 or top.mean() < 0.05)
    for tag in truth["bricks"]["box1"]["tags"].values():               # the tag outline on its true corners
        if tag["visible_fraction"] > 0.8:
            for u, v in tag["corners_px"]:
                assert near(diff, u, v), (u, v)
    # the part in place but not plugged: no advance; plugged too: the tick, then step 3
    shot = rig.call("show", upto=2)
    settled(page)
    page.wait_for_function("((window.waldo.shownState || {}).checks || {}).pose === true", timeout=20000)
    time.sleep(1.0)                                                   # more than confirm_frames results
    st = page.evaluate("window.waldo.state")
    assert st["step"] == 2 and st["checks"]["ports"] is False
    assert "port D has nothing" in page.inner_text("#text")
    rig.call("plug", D="medium")
    st = wait_state(page, "window.waldo.state.step === 3", timeout=20000)
    assert st["title"] == "Assembly: step 3 of 5"


def _bone_truth(plan, truth):
    out = []
    for b in plan["prop"]["bricks"]:
        tb = truth["bricks"].get(b["id"])
        if tb is None or not tb["visible_px"]:
            continue
        T = np.array(tb["T_cam_brick"])
        pts = {(p["bone"], p["at"]): T[:3, :3] @ p["position"] + T[:3, 3] for p in b.get("points", [])}
        for (bone, at), P in pts.items():
            if at == "head":
                out.append((bone, b["id"], P, pts[(bone, "tail")]))
    return out


def test_alignment_bones_on_the_prop_and_arrows_that_turn_it_to_rest(rig, page, plan):
    rig.call("action", name="stage", args={"name": "alignment"})
    shot = rig.call("show", upto=None, angles=ANGLES)
    wait_state(page, "window.waldo.state.stage === 'alignment'")
    # every motor of the lamp in view: one lost when the scene changed is found again within a few tracking
    # results (a band of the frame per result); on a loaded machine the first picture seeing 3 may come first
    img, st = settled_seeing(page, 4)
    assert len([m for m in st["motors"] if m["seen"]]) == 4
    save("alignment.png", img, st)
    raw, K, truth = shot["color"], np.array(shot["K"]), shot["truth"]
    diff = changed(img, raw)
    seen = {m["brick"]: m for m in st["motors"] if m["seen"]}
    drawn = {(b["bone"], at): np.array(b[at]) for b in st["bones"] for at in ("head", "tail")}
    off, checked = [], 0
    for bone, bid, head, tail in _bone_truth(plan, truth):
        if bid not in seen and bid != "box1":
            continue
        for at, P in (("head", head), ("tail", tail)):
            (u, v), = project(K, P)
            if 30 < u < 630 and 30 < v < 470:
                # the picture draws the bone where its tracked pose puts it (the state sent with this frame) ...
                (ud, vd), = project(K, drawn[(bone, at)])
                assert near(diff, ud, vd, 1.5), (bone, at, ud, vd)
                # ... and that is where the truth projects it: bones are 0.2 m levers on a brick's rotation,
                # so their far ends carry its error (bench/overlay.py: p90 1.0 px, max 2.7 px over 5 views; a
                # brick tracked from one of its two tags is ~1.3° off, 6 px at the head and 12 at the tail)
                off.append(float(np.hypot(ud - u, vd - v)))
                checked += 1
    assert checked >= 4
    assert np.median(off) <= 1.5 and max(off) <= 13.0, off
    steps = {s["brick"]: s for s in plan["steps"] if s["brick"]}
    magenta = (img[..., 0] > 170) & (img[..., 2] > 170) & (img[..., 1] < 110)
    for bid, m in seen.items():
        assert abs(m["turn_deg"] + ANGLES[bid]) < 4.0, (bid, m["turn_deg"])     # back by the angle turned (tags: ±4°)
        s = steps[bid]
        T_par = np.array(truth["bricks"][s["parent"]]["T_cam_brick"])
        arm = np.r_[np.asarray(s["joint"]["pivot"]) + ARM * np.array([0, 0, 1.0]), 1]   # the +z arm
        rest = (T_par @ np.array(s["mount"]["T_parent_brick"]) @ arm)[:3]
        now = (np.array(truth["bricks"][bid]["T_cam_brick"]) @ arm)[:3]
        (ur, vr), (un, vn) = project(K, [rest, now])
        assert near(magenta, ur, vr), (bid, ur, vr)                  # the arrowhead is at the rest position
        assert np.hypot(ur - un, vr - vn) > 5                       # and the arc has a length

    # following the arrows halfway halves the turn left; register is refused until all are at rest
    rig.call("action", name="register")
    rig.call("show", upto=None, angles={k: v / 2 for k, v in ANGLES.items()})
    _img, st = settled(page)
    half = {m["brick"]: m for m in st["motors"] if m["seen"]}
    for bid in set(half) & set(seen):
        assert abs(half[bid]["turn_deg"]) < abs(seen[bid]["turn_deg"]) - 3, bid
    assert st["stage"] == "alignment" and not st["all_ok"]
    page.keyboard.press("3")                                          # posing: the bones on the prop as it is
    st = wait_state(page, "window.waldo.state.stage === 'posing'")
    img = displayed(page, after=st["frame"] + 2)
    save("posing.png", img)
    assert st["registered"] is None and len(st["bones"]) >= 3


def _arm_tip_px(plan, truth, K, bid):
    """Where the tip of a motor's +z arm (the arrow's circle) is on the picture, from the scene's truth."""
    s = next(s for s in plan["steps"] if s["brick"] == bid)
    arm = np.r_[np.asarray(s["joint"]["pivot"]) + ARM * np.array([0, 0, 1.0]), 1]
    return project(K, (np.array(truth["bricks"][bid]["T_cam_brick"]) @ arm)[:3])[0]


def test_rest_pose_arrows_turn_each_motor_towards_rest_and_register_once_within_tolerance(rig, page, plan):
    motors = {s["brick"]: s for s in plan["steps"] if s.get("joint") is not None and s.get("brick")}
    for s in motors.values():
        rig.call("plug", **{s["port"]: s["type"]})
    rig.call("action", name="stage", args={"name": "alignment"})
    shot = rig.call("show", upto=None, angles=ANGLES)
    wait_state(page, "window.waldo.state.stage === 'alignment'")
    img, st = settled_seeing(page, 3, "!m.ok")
    assert len([m for m in st["motors"] if m["seen"] and not m["ok"]]) >= 3
    assert page.is_disabled("#register") and not st["all_ok"]          # not at rest: register is not offered
    K, truth = np.array(shot["K"]), shot["truth"]
    magenta = (img[..., 0] > 170) & (img[..., 2] > 170) & (img[..., 1] < 110)
    ys, xs = np.nonzero(magenta)
    seen = [m["brick"] for m in st["motors"] if m["seen"] and not m["ok"]]
    way = {}
    for bid in seen:
        # the arrow's way, read off the picture: the magenta arc leaving the arm's tip where it is now
        u0 = _arm_tip_px(plan, truth, K, bid)
        r = np.hypot(xs - u0[0], ys - u0[1])
        ring = (r > 4) & (r < 16)
        assert ring.sum() >= 5, bid
        d = np.array([xs[ring].mean(), ys[ring].mean()]) - u0
        # where the tip goes when the motor turns 8 degrees either way (the renderer's truth)
        moved = {}
        for sign in (-1, 1):
            t = rig.call("show", upto=None, angles={**ANGLES, bid: ANGLES[bid] + 8.0 * sign})["truth"]
            moved[sign] = _arm_tip_px(plan, t, K, bid) - u0
        way[bid] = max(moved, key=lambda sg: float(d @ moved[sg]) / np.linalg.norm(moved[sg]))
        assert float(d @ moved[way[bid]]) > 0, (bid, d, moved)
    # turning each motor 10 degrees the way its arrow points leaves less to turn, for every one still seen
    turned = {**ANGLES, **{b: ANGLES[b] + 10.0 * way[b] for b in seen}}
    rig.call("show", upto=None, angles=turned)
    after = {m["brick"]: m for m in settled(page)[1]["motors"] if m["seen"]}
    before = {m["brick"]: m for m in st["motors"]}
    for bid in seen:
        assert abs(turned[bid]) < abs(ANGLES[bid])                     # the arrows point towards rest ...
    assert len(set(seen) & set(after)) >= 2
    for bid in set(seen) & set(after):                                 # ... and the page sees less left to turn
        assert abs(after[bid]["turn_deg"]) < abs(before[bid]["turn_deg"]) - 5, (bid, after[bid], before[bid])
    # at rest (within tolerance): register is offered, and takes the brick's readings as the rest
    readings = {motors[b]["port"]: 3.0 + 10 * i for i, b in enumerate(sorted(motors))}
    rig.call("set", **readings)
    rig.call("show", upto=None, angles=NEAR_REST)
    img, st = shown_when(page, "!document.getElementById('register').disabled && st.all_ok")
    assert st["all_ok"] and all(m["ok"] for m in st["motors"] if m["seen"])
    save("alignment-at-rest.png", img, st)
    page.click("#register")
    st = wait_state(page, "window.waldo.state.stage === 'posing' && window.waldo.state.registered")
    assert st["registered"] == {motors[b]["element"]: readings[motors[b]["port"]] for b in motors}
    assert page.is_disabled("#register")


def test_keyboard_moves_between_stages_and_steps(rig, page):
    page.keyboard.press("1")
    st = wait_state(page, "window.waldo.state.stage === 'assembly'")
    k = st["step"]
    page.keyboard.press("ArrowLeft")
    wait_state(page, f"window.waldo.state.step === {k - 1}")
    page.keyboard.press("3")
    wait_state(page, "window.waldo.state.stage === 'posing'")


def test_faults_are_said_within_a_second_and_clear_when_the_device_returns(rig, page):
    for what, on, off, word in (("camera", {"plugged": False}, {"plugged": True}, "camera"),
                                ("brick", {"on": False}, {"on": True}, "brick")):
        wait_state(page, "(window.waldo.state.faults || []).length === 0", timeout=5000)
        t = time.perf_counter()
        rig.call(what, **on)
        page.wait_for_function(f"document.getElementById('alert').textContent.includes('{word}')", timeout=1000)
        said = time.perf_counter() - t
        assert said < 1.0, (what, said)
        rig.call(what, **off)
        page.wait_for_function("document.getElementById('alert').textContent === ''", timeout=5000)


def test_the_side_panel_is_rebuilt_only_when_what_it_says_changes(rig, page):
    """A state comes with every picture (up to 60 a second); rebuilding the panel's rows for each cost the
    browser's core more than the picture did (bench/assist.py, Chromium's ms per frame shown).  In the
    assembly stage the panel's words change only when a part comes into view or leaves it, so the panel is
    rebuilt (one batch of DOM changes) far less often than pictures come, and it says the newest state."""
    page.keyboard.press("1")
    wait_state(page, "window.waldo.state.stage === 'assembly'")
    page.wait_for_timeout(500)
    counted = page.evaluate("""() => new Promise((done) => {
        let batches = 0;
        const frames0 = window.waldo.shown;
        const obs = new MutationObserver(() => { batches += 1; });
        obs.observe(document.querySelector('aside'), {subtree: true, childList: true, characterData: true});
        setTimeout(() => { obs.disconnect(); done({rebuilds: batches, frames: window.waldo.shown - frames0}); }, 2000);
    })""")
    assert counted["frames"] >= 15, counted            # pictures (and their states) kept coming
    assert counted["rebuilds"] <= counted["frames"] / 4, counted
    page.wait_for_function("document.getElementById('title').textContent === window.waldo.state.title", timeout=2000)
    step = page.evaluate("window.waldo.state.step")
    title = page.evaluate("document.getElementById('title').textContent")
    page.keyboard.press("ArrowLeft" if step > 1 else "ArrowRight")     # another step: new words, drawn
    page.wait_for_function(f"window.waldo.state.step !== {step} && document.getElementById('title').textContent"
                           f" === window.waldo.state.title && window.waldo.state.title !== {json.dumps(title)}",
                           timeout=5000)
