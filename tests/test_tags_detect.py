"""Both detectors report the same corners in the same convention as the scene's projection."""
import numpy as np
import pytest

from waldo.capture.tags import make_detector
from waldo.render.random_scene import random_scene
from waldo.render.renderer import SceneRenderer
from waldo.render.scene import scene_from_dict


@pytest.mark.parametrize("name", ["pupil", "aruco"])
def test_detector_corners_match_ground_truth_order_and_origin(name):
    rng = np.random.default_rng(21)
    sc = scene_from_dict(random_scene(rng, 0.6, 35.0, seed=3, noise=False, wall=False))
    with SceneRenderer(sc) as r:
        f = r.frame(0)
    gt = np.array(f.truth["bricks"]["large1"]["tags"]["0"]["corners_px"])
    dets = make_detector(name).detect(f.color)
    assert [d.id for d in dets] == [0]
    assert np.abs(dets[0].corners - gt).max() < 0.4


def test_unknown_detector_name():
    with pytest.raises(ValueError, match="unknown tag detector"):
        make_detector("magic")
