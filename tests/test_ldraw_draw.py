"""Drawing placed LDraw parts (EGL offscreen): silhouettes against the pinhole projection of the
parts' published sizes, colours from LDConfig, highlight/fade, occlusion in the id pass."""
import cv2
import numpy as np
import pytest

from ldraw_fixtures import lib  # noqa: F401  (fixture)
from waldo.render.ldraw.draw import look_at, placement_mask, projected_bbox, render_ids, render_placements

W, H = 320, 240
K = np.array([[400.0, 0, (W - 1) / 2], [0, 400.0, (H - 1) / 2], [0, 0, 1]])




def at(x=0.0, y=0.0, z=0.0):
    M = np.eye(4)
    M[:3, 3] = (x, y, z)
    return M


def brick_box_px(T_cam_world, M):
    """Pixel box of a 2x4 brick from its published shape: a body 80 x 24 x 40 LDU (top face y = 0)
    and 2 x 4 studs of radius 6 LDU, 4 LDU high, on a 20 LDU pitch."""
    c = [[x, y, z] for x in (-40, 40) for y in (0, 24) for z in (-20, 20)]
    a = np.linspace(0, 2 * np.pi, 721)
    for sx in (-30, -10, 10, 30):
        for sz in (-10, 10):
            c += [[sx + 6 * np.cos(t), y, sz + 6 * np.sin(t)] for t in a for y in (-4, 0)]
    c = np.array(c, float)
    w = c @ M[:3, :3].T + M[:3, 3]
    cam = w @ T_cam_world[:3, :3].T + T_cam_world[:3, 3]
    u = K[0, 0] * cam[:, 0] / cam[:, 2] + K[0, 2]
    v = K[1, 1] * cam[:, 1] / cam[:, 2] + K[1, 2]
    return u.min(), v.min(), u.max(), v.max()


def test_brick_silhouette_and_colour(lib):
    T = look_at((0, -150, -400), (0, 10, 0))
    pl = [("3001.dat", 4, at())]
    img = render_placements(lib, pl, K, T, W, H)
    assert img.shape == (H, W, 3) and img.dtype == np.uint8
    box = brick_box_px(T, pl[0][2])
    assert np.allclose(projected_bbox(lib, pl[0], K, T), box, atol=0.3)   # studs are 16-gons
    m = placement_mask(lib, pl, 0, K, T, W, H)
    ys, xs = np.nonzero(m)
    # every drawn pixel lies inside the box (pixel centres, 1 px of rasterisation slack) and fills it
    assert xs.min() >= box[0] - 1 and xs.max() <= box[2] + 1 and ys.min() >= box[1] - 1 and ys.max() <= box[3] + 1
    assert xs.max() - xs.min() > box[2] - box[0] - 3
    assert np.all(img[0, 0] == 255) and np.all(img[-1, -1] == 255)      # white background
    r, g, b = img[ys, xs].astype(int).mean(axis=0)                      # LDConfig red #B40000, shaded
    assert r > 80 and r > 3 * g and r > 3 * b
    faded = render_placements(lib, pl, K, T, W, H, fade=[0])
    lit = render_placements(lib, pl, K, T, W, H, highlight=[0])
    assert faded[ys, xs].astype(int).mean() > img[ys, xs].astype(int).mean() + 60   # towards white
    assert lit[ys, xs, 1].astype(int).mean() > img[ys, xs, 1].astype(int).mean() + 30  # towards yellow
    dark = render_placements(lib, pl, K, T, W, H, background=(0, 0, 0))
    assert np.all(dark[0, 0] == 0)


def test_occlusion_and_ids(lib):
    T = look_at((0, 10, -400), (0, 10, 0))
    pl = [("3001", 4, at(0, 0, 400)), ("3001", 1, at())]      # the blue one in front hides the red one
    ids, depth = render_ids(lib, pl, K, T, W, H)
    assert (ids == 0).sum() == 0 and (ids == 1).sum() > 1000
    assert depth[ids == 1].min() == pytest.approx(400 - 20, abs=0.5)    # the front face z = -20 LDU
    assert placement_mask(lib, pl, 0, K, T, W, H, occluded=False).sum() > 500


def test_edge_lines_in_edge_colour(lib):
    # a white brick on white: its LDraw edge lines come out in white's edge colour (#333333 in LDConfig)
    assert lib.colours[15].edge == pytest.approx((0x33 / 255,) * 3)
    T = look_at((80, -80, -160), (0, 10, 0))
    pl = [("3001", 15, at())]
    on = render_placements(lib, pl, K, T, W, H, edges=True).astype(int)
    off = render_placements(lib, pl, K, T, W, H, edges=False).astype(int)
    darker = (off - on).min(axis=2) > 40            # every channel darker: grey lines
    assert darker.sum() > 300
    ids, _ = render_ids(lib, pl, K, T, W, H)
    near = cv2.dilate((ids == 0).astype(np.uint8), np.ones((3, 3), np.uint8)) > 0
    assert (darker & ~near).sum() == 0                # the lines lie on the brick


def test_fit_camera_frames_a_small_part(lib):
    # a 2-stud pin (40 LDU long) is smaller than the near plane's distance: still framed whole
    from waldo.render.ldraw.draw import fit_camera
    pl = [("2780", 0, at())]
    K2, T = fit_camera(lib, pl, W, H)
    m = placement_mask(lib, pl, 0, K2, T, W, H)
    ys, xs = np.nonzero(m)
    assert xs.min() > 0 and ys.min() > 0 and xs.max() < W - 1 and ys.max() < H - 1
    # framed to fill the picture but for the 10 % border (either its width or its height)
    fill = max((xs.max() - xs.min() + 1) / W, (ys.max() - ys.min() + 1) / H)
    assert 0.85 < fill <= 1 / 1.1 + 0.01


def test_flat_shading_program_draws_the_same_picture(lib):
    # per-vertex shading of flat-normal triangles is the per-pixel shading of the same triangles
    from waldo.render.gl import Rasteriser
    from waldo.render.ldraw.draw import M_PER_LDU
    p = lib.part("95648")
    n = len(p.triangles)
    args = (p.triangles.reshape(-1, 3), np.repeat(p.normals, 3, axis=0), np.arange(3 * n).reshape(n, 3),
            np.tile([0.3, 0.6, 0.9], (3 * n, 1)))
    T = look_at((150, -120, -250), (0, -30, -20))
    T[:3] *= M_PER_LDU                              # the rasteriser's camera space is in metres
    pics = []
    for flat in (False, True):
        r = Rasteriser(W, H, 1)
        r.add_mesh(*args, obj_id=0, flat=flat)
        pics.append(r.render(T, K, background=(1, 1, 1), passes=("color",))[0].astype(int))
        r.release()
    assert (pics[0] < 250).any(axis=2).sum() > 2000
    assert np.abs(pics[0] - pics[1]).max() <= 2
