"""The Kinect v1 depth model against the published error model (Khoshelham & Elberink 2012)."""
import numpy as np
import pytest

from waldo.render.noise import KinectV1Noise, kinect_v1_depth

FX = 525.0


def _wall(z, shape=(120, 160)):
    return np.full(shape, z, np.float32), np.ones(shape, np.float32)


@pytest.mark.parametrize("z", [0.8, 1.5, 2.5])
def test_depth_steps_grow_with_the_square_of_range(z):
    zz, cos = _wall(z)
    d = kinect_v1_depth(zz, cos, FX, np.random.default_rng(1))
    vals = np.unique(d[d > 0]).astype(float) / 1000.0
    steps = np.diff(vals)
    step = np.median(steps[steps > 0.0005])
    # quantisation of disparity to 1/8 px with f·b = fx·0.075: Δz = z² / (8·f·b)
    expected = z * z / (8 * FX * 0.075)
    assert step == pytest.approx(expected, rel=0.25)


def test_noise_level_and_unbiased_mean_at_one_metre():
    zz, cos = _wall(1.0, (240, 320))
    d = kinect_v1_depth(zz, cos, FX, np.random.default_rng(2)).astype(float) / 1000.0
    v = d[d > 0]
    assert 0.0008 < v.std() < 0.004          # published: ~1.5 mm at 1 m
    assert abs(v.mean() - 1.0) < 0.0005


def test_out_of_range_and_edges_drop_out():
    z = np.full((100, 160), 2.0, np.float32)
    z[:, 140:] = 0.3                 # too near for a Kinect v1
    z[:, :10] = 5.0                  # too far
    z[30:70, 60:80] = 1.0            # a box in front of the wall
    cos = np.ones_like(z)
    d = kinect_v1_depth(z, cos, FX, np.random.default_rng(3))
    assert (d[:, 141:] == 0).all() and (d[:, :9] == 0).all()
    edge = np.zeros_like(z, bool)
    edge[29:31, 62:78] = edge[69:71, 62:78] = True
    interior = np.zeros_like(z, bool)
    interior[40:60, 65:75] = True
    assert (d[edge] == 0).mean() > 0.3
    assert (d[interior] == 0).mean() < 0.02
    # projector shadow: a band of the wall beside the box is unlit; its width is f·b·(1/z1 - 1/z2) px
    width = FX * 0.075 * (1 / 1.0 - 1 / 2.0)
    band = d[40:60, 81:int(80 + width) - 1]
    assert (band == 0).mean() > 0.9
    assert (d[40:60, int(80 + width) + 2:135] > 0).mean() > 0.9
    assert (d[40:60, 15:58] > 0).mean() > 0.9


def test_grazing_surfaces_drop_out():
    zz, _ = _wall(1.0)
    cos = np.full(zz.shape, np.cos(np.radians(88.0)), np.float32)
    assert (kinect_v1_depth(zz, cos, FX, np.random.default_rng(4)) == 0).all()
    cos[:] = np.cos(np.radians(40.0))
    assert (kinect_v1_depth(zz, cos, FX, np.random.default_rng(4)) > 0).mean() > 0.99


def test_same_seed_same_noise():
    zz, cos = _wall(1.2)
    a = kinect_v1_depth(zz, cos, FX, np.random.default_rng(5))
    b = kinect_v1_depth(zz, cos, FX, np.random.default_rng(5))
    assert np.array_equal(a, b)
    assert a.dtype == np.uint16 and KinectV1Noise().min_range_m == 0.4


def _disparity_errors(window, shape=(240, 320), seed=6):
    """Depth errors of a wall at 1 m turned back into disparity errors (px), with a fine quantiser."""
    zz, cos = _wall(1.0, shape)
    p = KinectV1Noise(correlation_window_px=window, disparity_step_px=1 / 4096, random_dropout=0.0)
    d = kinect_v1_depth(zz, cos, FX, np.random.default_rng(seed), p).astype(float) / 1000.0
    assert (d > 0).all()
    return FX * 0.075 / d - FX * 0.075 / 1.0


@pytest.mark.parametrize("window", [1, 9])
def test_disparity_noise_is_correlated_over_the_window(window):
    e = _disparity_errors(window)
    # per-pixel sigma stays the published 1/16 px whatever the window (mm rounding adds ~0.02 px)
    assert e.std() == pytest.approx(1 / 16, rel=0.15)
    e = e - e.mean()

    def corr(dx, dy):
        a = e[: e.shape[0] - dy, : e.shape[1] - dx]
        b = e[dy:, dx:]
        return float((a * b).mean() / e.var())
    # a box window of side w correlates pixels l apart by (w - l)/w per axis (independent: 0)
    for dx, dy in ((1, 0), (4, 0), (0, 3), (2, 2), (10, 0)):
        expected = max(0.0, 1 - dx / window) * max(0.0, 1 - dy / window) if window > 1 else 0.0
        assert corr(dx, dy) == pytest.approx(expected, abs=0.08), (dx, dy)


def test_correlated_noise_tilts_small_patches_independent_noise_averages_out():
    """The reason for the model: a plane fitted to a 15x15 px patch is tilted by correlated noise."""
    def tilt_sigma(window):
        e = _disparity_errors(window, shape=(300, 300), seed=7)
        slopes = []
        for i in range(0, 285, 15):
            for j in range(0, 285, 15):
                patch = e[i:i + 15, j:j + 15]
                slopes.append(np.polyfit(np.arange(15), patch.mean(axis=0), 1)[0])
        return np.std(slopes)
    assert tilt_sigma(9) > 2.0 * tilt_sigma(1)
