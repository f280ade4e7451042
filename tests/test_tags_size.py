"""Tag sizes for a distance: the pinhole arithmetic, checked against the renderer's projected corners."""
import doctest

import numpy as np
import pytest

import waldo.capture.tags.size as size_mod
from waldo.capture.tags.size import MIN_TAG_PX, max_distance_for_tag, min_tag_px, tag_px, tag_size_for_distance
from waldo.render.random_scene import random_scene
from waldo.render.renderer import SceneRenderer
from waldo.render.scene import scene_from_dict


def test_size_for_distance_inverts_the_pixel_size():
    for d in (0.5, 1.0, 2.0, 3.0):
        s = tag_size_for_distance(d, 525.0)
        assert tag_px(s, d, 525.0) == pytest.approx(MIN_TAG_PX)
        assert max_distance_for_tag(s, 525.0) == pytest.approx(d)
    assert min_tag_px() == MIN_TAG_PX
    assert tag_size_for_distance(2.0, 1050.0, min_px=20) == pytest.approx(2.0 * 20 / 1050.0)
    with pytest.raises(ValueError):
        tag_size_for_distance(0.0)
    assert doctest.testmod(size_mod).failed == 0


def test_pixel_size_matches_a_rendered_tag_facing_the_camera():
    rng = np.random.default_rng(2)
    for d in (0.6, 1.2):
        doc = random_scene(rng, d, 0.0, seed=1, lateral_m=0.0, noise=False)
        sc = scene_from_dict(doc)
        with SceneRenderer(sc) as r:
            f = r.frame(0)
        c = np.asarray(f.truth["bricks"]["large1"]["tags"]["0"]["corners_px"])
        edge = np.linalg.norm(c - np.roll(c, 1, axis=0), axis=1).mean()
        z = np.array(f.truth["bricks"]["large1"]["tags"]["0"]["T_cam_tag"])[2, 3]
        assert edge == pytest.approx(tag_px(0.0448, z, sc.intrinsics["fx"]), rel=0.01)
