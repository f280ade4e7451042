"""The assistant's ghost drawn in its own window only, and again only when it moved.

Facts, not from the code under test: the whole-frame picture of the same placement (the rasteriser's
full pass), blended as the page's ghost is specified (the part's pixels, amber-tinted, at
``GHOST_ALPHA`` over the frame; every other pixel the frame's own).  The drawing runs in a spawned child,
whose one GL thread owns its EGL context (:mod:`assist.assistant.glthread`).
"""
import multiprocessing as mp

import numpy as np
import pytest

from ldraw_fixtures import lib  # noqa: F401  (fixture: skips without an LDraw library)

W, H = 640, 480
K = np.array([[525.0, 0, 319.5], [0, 525.0, 239.5], [0, 0, 1]])


def _placement(shift_px=0.0):
    """The large motor 0.5 m ahead, turned a little, moved ``shift_px`` pixels to the right."""
    from scipy.spatial.transform import Rotation
    M = np.eye(4)
    M[:3, :3] = Rotation.from_euler("xyz", [20, 35, 10], degrees=True).as_matrix()
    z = 0.5 / 0.0004                                   # LDU
    M[:3, 3] = (40.0 + shift_px * z / K[0, 0], -30.0, z)
    return "95658.dat", 71, M


def _child(conn, root):
    from waldo.assist.assistant import compose
    from waldo.assist.assistant.glthread import on_gl
    from waldo.render.ldraw import Library
    from waldo.render.ldraw.draw import projected_region, render_placements
    lib = Library(root, disk_cache=False)
    rng = np.random.default_rng(3)
    frame = rng.integers(0, 256, (H, W, 3), dtype=np.uint8)
    pl = _placement()
    out = {}
    full = on_gl(render_placements, lib, [pl], K, np.eye(4), W, H, highlight=(0,), background=compose.KEY,
                 supersample=1, edges=True)
    region = projected_region(lib, [pl], K, np.eye(4), W, H)
    win = on_gl(render_placements, lib, [pl], K, np.eye(4), W, H, highlight=(0,), background=compose.KEY,
                supersample=1, edges=True, region=region)
    out.update(full=full, region=region, win=win)
    cache = {}
    out["ghost"], _ = compose.ghost(frame, lib, pl, K, cache=cache)
    again, _ = compose.ghost(frame[::-1].copy(), lib, pl, K, cache=cache)      # same pose, a new frame
    out["again_drawn"] = cache["drawn"]
    out["again"] = again
    moved, _ = compose.ghost(frame, lib, _placement(2.0), K, cache=cache)
    out["moved_drawn"] = cache["drawn"]
    out["moved_full"] = on_gl(render_placements, lib, [_placement(2.0)], K, np.eye(4), W, H, highlight=(0,),
                              background=compose.KEY, supersample=1, edges=True)
    out["moved"] = moved
    out["frame"] = frame
    out["alpha"] = compose.GHOST_ALPHA
    out["key"] = tuple(int(round(v * 255)) for v in compose.KEY)
    conn.send(out)


@pytest.fixture(scope="module")
def drawn(lib):  # noqa: F811
    ctx = mp.get_context("spawn")
    a, b = ctx.Pipe()
    p = ctx.Process(target=_child, args=(b, str(lib.root)), daemon=True)
    p.start()
    assert a.poll(120), "the drawing child did not answer"
    out = a.recv()
    p.join(10)
    return out


def _expected(frame, full, key, alpha):
    """The ghost over ``frame`` from the whole-frame picture: blended where the picture is not the key."""
    mask = np.any(full != np.array(key, np.uint8), axis=2)
    mixed = np.round(alpha * full.astype(float) + (1 - alpha) * frame.astype(float))
    out = frame.astype(float).copy()
    out[mask] = mixed[mask]
    return out, mask


def test_the_window_holds_the_whole_part_and_the_same_pixels(drawn):
    x0, y0, x1, y1 = drawn["region"]
    full, win, key = drawn["full"], drawn["win"], np.array(drawn["key"], np.uint8)
    part = np.any(full != key, axis=2)
    ys, xs = np.nonzero(part)
    assert len(xs) > 500                                              # the motor is in the picture
    assert x0 <= xs.min() and xs.max() < x1 and y0 <= ys.min() and ys.max() < y1
    assert (x1 - x0) * (y1 - y0) < 0.25 * W * H                       # a window, not the frame
    assert np.array_equal(win, full[y0:y1, x0:x1])


def test_the_ghost_is_the_part_blended_over_the_frame(drawn):
    exp, mask = _expected(drawn["frame"], drawn["full"], drawn["key"], drawn["alpha"])
    got = drawn["ghost"].astype(float)
    assert np.abs(got - exp)[~mask].max() == 0                        # the rest of the frame untouched
    assert np.abs(got - exp)[mask].max() <= 1                         # rounding of the blend


def test_a_still_ghost_is_not_drawn_again_and_a_moved_one_is(drawn):
    assert drawn["again_drawn"] == 1                                  # same pose: the last drawing
    exp, _ = _expected(drawn["frame"][::-1], drawn["full"], drawn["key"], drawn["alpha"])
    assert np.abs(drawn["again"].astype(float) - exp).max() <= 1      # ... blended onto the new frame
    assert drawn["moved_drawn"] == 2                                  # 2 px to the right: drawn again
    exp, mask = _expected(drawn["frame"], drawn["moved_full"], drawn["key"], drawn["alpha"])
    assert np.abs(drawn["moved"].astype(float) - exp).max() <= 1


# ------------------------------------------------------------------ the LEGO plan's ghost

LDRAW_TO_PROP = np.array([[1.0, 0, 0, 0], [0, 0, 1, 0], [0, -1, 0, 0], [0, 0, 0, 1]])   # docs/assembly.md: LDraw
#                                                               x = prop x, LDraw y = -prop z (up), z = prop y


def _mpd_parts(text, file):
    """(part, colour, 4x4 part -> LDraw world, LDU) of every type-1 line of one FILE of an MPD (LDraw spec)."""
    out, inside = [], False
    for line in text.splitlines():
        tok = line.split()
        if tok[:2] == ["0", "FILE"]:
            inside = tok[2] == file
        elif inside and tok and tok[0] == "1":
            v = [float(x) for x in tok[2:14]]
            M = np.eye(4)
            M[:3, 3] = v[:3]
            M[:3, :3] = np.array(v[3:]).reshape(3, 3)
            out.append((tok[14], int(tok[1]), M))
    return out


def _lego_child(conn, root, config, parents):
    from waldo.assist.assembly.lego import design_prop
    from waldo.assist.assembly.lego.mpd import write_mpd
    from waldo.assist.assistant import compose
    from waldo.assist.assistant.ghost import LegoGhost
    from waldo.assist.assistant.glthread import on_gl
    from waldo.render.ldraw import Library
    from waldo.render.ldraw.draw import render_placements
    lib = Library(root, disk_cache=False)
    prop = design_prop(config, parents=parents)
    # the camera: 0.6 m in front of the prop's origin (the base link's frame), above it, looking at it
    from scipy.spatial.transform import Rotation
    T = np.eye(4)
    T[:3, :3] = Rotation.from_euler("x", -110, degrees=True).as_matrix()  # prop z up -> camera -y (up)
    T[:3, 3] = (0.0, 0.03, 0.6)
    S = T.copy()
    S[:3, 3] /= 0.0004
    mpd = write_mpd(prop)
    frame = np.full((H, W, 3), 90, np.uint8)
    out = {"key": tuple(int(round(v * 255)) for v in compose.KEY), "frame": frame}
    g = LegoGhost(prop)
    for element, index in (("medium1", 2), ("large2", 3)):
        blk = next(b for b in prop.blocks if b.element == element)
        files = [f"{blk.id}.ldr", f"{prop.tags[blk.child]['block']}.ldr"]     # the block, its child's tag panel
        # the link it goes on, tracked at rest: its brick frame has the prop's axes, origin on its pivot
        # (docs/assembly.md; the base's is the prop's origin)
        lk = prop.links[blk.link]
        Tb = np.eye(4)
        if lk.pivot is not None:
            Tb[:3, 3] = np.asarray(lk.pivot) * 0.0004
        bid = "base" if lk.element is None else lk.element
        step = {"element": element, "index": index}
        pl = g.placements(step, {bid: T @ Tb})
        d = {"placements": pl, "none": g.placements(step, {"box1": T}), "parent": g.parent(element), "bid": bid}
        d["ghost"], _ = compose.ghost(frame, lib, pl, K)
        exp = [(p, c, S @ LDRAW_TO_PROP @ M) for f in files for p, c, M in _mpd_parts(mpd, f)]
        d["expected"] = on_gl(render_placements, lib, exp, K, np.eye(4), W, H, highlight=range(len(exp)),
                              background=compose.KEY, supersample=1, edges=True)
        d["n_expected"] = len(exp)
        out[element] = d
    conn.send(out)


@pytest.fixture(scope="module")
def lego_drawn(lib, tmp_path_factory):  # noqa: F811
    import json
    from pathlib import Path
    from waldo.assist.cli import main
    root = Path(__file__).resolve().parents[1]
    path = tmp_path_factory.mktemp("lego") / "lamp.rigmap.json"
    assert main(["map", str(root / "examples" / "lamp.json"), "--elements", "3xlarge,1xmedium,hip",
                 "-o", str(path)]) == 0
    arm = json.loads((root / "examples" / "lamp.json").read_text())
    parents = {b["name"]: b["parent"] for b in arm["bones"]}
    ctx = mp.get_context("spawn")
    a, b = ctx.Pipe()
    p = ctx.Process(target=_lego_child, args=(b, str(lib.root), json.loads(path.read_text())["configurations"][0],
                                              parents), daemon=True)
    p.start()
    assert a.poll(120), "the drawing child did not answer"
    out = a.recv()
    p.join(10)
    return out


@pytest.mark.parametrize("element,motor", [("medium1", "99455"), ("large2", "95658")])
def test_the_lego_ghost_is_the_steps_parts_from_the_model_file_on_the_tracked_link(lego_drawn, element, motor):
    d = lego_drawn[element]
    assert d["parent"] == d["bid"] and d["none"] is None      # tracked by the LEGO layout's ids, else none
    assert len(d["placements"]) == d["n_expected"] >= 5          # the motor, pins, axle, liftarm, beam, panel
    parts = sorted(p for p, _c, _M in d["placements"])
    assert motor in parts and "64782" in parts                   # the motor and the tag panel
    from pathlib import Path
    import cv2
    out = Path(__file__).resolve().parents[1] / "out" / "assistant-tests"
    out.mkdir(parents=True, exist_ok=True)
    cv2.imwrite(str(out / f"lego-ghost-{element}.png"), cv2.cvtColor(d["ghost"], cv2.COLOR_RGB2BGR))
    exp = np.any(d["expected"] != np.array(lego_drawn["key"], np.uint8), axis=2)
    got = np.any(d["ghost"] != lego_drawn["frame"], axis=2)
    assert exp.sum() > 2000
    assert (exp & got).sum() / (exp | got).sum() > 0.99, ((exp & got).sum(), (exp | got).sum())
    ys, xs = np.nonzero(exp)
    gy, gx = np.nonzero(got)
    assert np.allclose((gx.min(), gy.min(), gx.max(), gy.max()), (xs.min(), ys.min(), xs.max(), ys.max()), atol=1)
