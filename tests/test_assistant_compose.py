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
