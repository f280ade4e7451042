"""The body trackers' box around the last person (capture/body/roi.py) against the same trackers on the
whole image: the same skeleton, frame by frame, on rendered people the trackers never tuned on; and a
person who jumps out of the box between two frames, found in the whole image."""
import numpy as np
import pytest

from waldo.capture.body.roi import DepthView
from waldo.capture.body.floor import backproject
from waldo.capture.body.hip import HipTracker, _depth_m
from waldo.capture.body.tracker import SkeletonTracker
from waldo.capture.rgbd.frames import Intrinsics, RGBDFrame
from waldo.render.body import BodyShape
from waldo.render.person import PersonRenderer, PersonScene
from waldo.render.poses import LIBRARY, motion, place

pytestmark = pytest.mark.xdist_group("body-skeleton")
INTR = Intrinsics(525.0, 525.0, 320.0, 240.0, 640, 480)
SCENE_INTR = {"fx": 525.0, "fy": 525.0, "cx": 320.0, "cy": 240.0, "width": 640, "height": 480}


def _frames(poses, seed, shape=None):
    sc = PersonScene(poses, model=shape or BodyShape(stature=1.68, girth=1.05), camera_height=1.1, pitch_deg=3.0,
                     wall_y=4.3, seed=seed, intrinsics=dict(SCENE_INTR))
    with PersonRenderer(sc) as r:
        return [RGBDFrame(f.color, f.depth, f.timestamp, k, INTR) for k, f in
                ((k, r.frame(k)) for k in range(sc.frames))]


def test_a_box_cut_from_the_frame_is_the_whole_images_pixels_and_points():
    """DepthView's box: the same depth and back-projection, to the bit, as floor.backproject on the whole image
    and cut; a mask pasted back lies where it was; the edge test and the next box."""
    rng = np.random.default_rng(4)
    depth = rng.integers(500, 4000, (480, 640)).astype(np.uint16)
    depth[rng.uniform(size=depth.shape) < 0.1] = 0
    z = _depth_m(depth[::2, ::2])
    X, Y = backproject(z, 525.0, 526.0, 319.5, 241.0, 2)
    box = (slice(30, 170), slice(55, 260))
    v = DepthView(depth, 525.0, 526.0, 319.5, 241.0, 2, box)
    assert v.cropped and v.z.shape == (140, 205)
    for a, b in ((v.z, z), (v.X, X), (v.Y, Y)):
        assert np.array_equal(a, b[box], equal_nan=True)
    m = np.zeros(v.z.shape, bool)
    m[10:50, 20:40] = True
    full = v.paste(m)
    assert full.shape == (240, 320) and full.sum() == m.sum() and full[40:80, 75:95].all()
    assert not v.touches_edge(m)
    m[0, 25] = True
    assert v.touches_edge(m)                          # the box's top row is not the image's
    nb = v.box_around(m, 2.0)                         # 0.3 m at 2 m: 40 pixels of the stride image
    assert (nb[0].start, nb[0].stop, nb[1].start, nb[1].stop) == (0, 30 + 50 + 40, 55 + 20 - 40, 55 + 40 + 40)
    v.to_full()
    assert not v.cropped and np.array_equal(v.X, X, equal_nan=True)


def test_the_skeleton_in_the_box_is_the_skeleton_in_the_whole_image(capsys):
    """An arm raised and lowered 3.5 m away: with the box (a third of the image) every frame's 20 joints are
    those of the tracker on the whole image (within 1 mm: the distance transform of a box sums its float32
    steps in another order, which moves a joint by 1e-7 m), and the box follows the person."""
    rest, up = place(LIBRARY["rest"], 0.1, 3.5), place(LIBRARY["raise_side_R"], 0.1, 3.5)
    frames = _frames([rest, rest] + motion(rest, up, 5) + motion(up, rest, 4), seed=77)
    a, b = SkeletonTracker(smooth=False, roi=False), SkeletonTracker(smooth=False)
    worst, areas = 0.0, []
    for k, f in enumerate(frames):
        ea, eb = a.update(f), b.update(f)
        assert ea.status == eb.status == "tracked"
        worst = max(worst, float(np.abs(ea.raw_user - eb.raw_user).max()))
        assert ea.hip.box is None
        if k:
            (r, c) = eb.hip.box
            areas.append((r.stop - r.start) * (c.stop - c.start) / (240 * 320))
    with capsys.disabled():
        print(f"\nbox vs whole image, {len(frames)} frames at 3.5 m: joints differ by at most {1000 * worst:.4f} mm; "
              f"the box is {100 * min(areas):.0f}-{100 * max(areas):.0f} % of the image")
    assert worst < 1e-3
    assert len(areas) == len(frames) - 1 and max(areas) < 0.5


def test_a_person_who_jumps_out_of_the_box_is_found_in_the_whole_image():
    """Between two frames the person moves 0.9 m to the side (three times the box's margin): that frame is
    worked in the whole image, the same hip and skeleton as a tracker without the box, and the next box is
    around the new place."""
    here, there = place(LIBRARY["rest"], -0.45, 3.0), place(LIBRARY["rest"], 0.45, 3.0)
    frames = _frames([here, here, here, there, there], seed=78)
    a, b = SkeletonTracker(smooth=False, roi=False), SkeletonTracker(smooth=False)
    ha, hb = HipTracker(smooth=False, roi=False), HipTracker(smooth=False)
    for k, f in enumerate(frames):
        ea, eb = a.update(f), b.update(f)
        pa, pb = ha.update(f), hb.update(f)
        assert ea.status == eb.status == pa.status == pb.status == "tracked"
        assert np.abs(ea.raw_user - eb.raw_user).max() < 1e-3
        assert np.abs(pa.raw_user - pb.raw_user).max() < 1e-6
        if k == 3:
            assert eb.hip.box is None and pb.box is None          # the jump: the whole image
            assert abs(eb.raw_user[0, 0] - ea.raw_user[0, 0]) < 1e-3
        elif k:
            assert eb.hip.box is not None and pb.box is not None
    rows, cols = np.nonzero(ea.hip.mask)                # the person in the whole image: inside the next box
    r, c = b.hip.box
    assert r.start <= rows.min() and rows.max() < r.stop and c.start <= cols.min() and cols.max() < c.stop
