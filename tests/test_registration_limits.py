"""Registration says what limits it: tags too small in the image (pixels against the size needed)."""
import numpy as np
import pytest

from waldo.assist.registration import BrickObservation, RegistrationRefused, Thresholds, register
from waldo.capture.tags.size import MIN_TAG_PX

from test_registration_core import lamp, swung_poses  # noqa: F401  (the fixture)

FX = 525.0


def _swung(prop):
    return swung_poses(prop, d=2.0)


def _obs(poses, size_m):
    # the tag's edge in pixels as a pinhole camera sees it, from each brick's own distance
    return {b: BrickObservation(T, 5, 5, (1,), tag_px=FX * size_m / float(np.linalg.norm(T[:3, 3])),
                                tag_size_m=size_m, fx_px=FX) for b, T in poses.items()}


def test_small_tags_are_named_as_the_limit_with_what_to_do(lamp):
    arm, cfg, prop = lamp
    poses, victim = _swung(prop)
    d = float(np.median([np.linalg.norm(T[:3, 3]) for T in poses.values()]))
    readings = {"large1": 0.0, "large2": 0.0, "large3": 0.0, "medium1": 0.0}
    reg = register(prop.model, _obs(poses, 0.0448), readings, arm, cfg, Thresholds(max_bone_mm=500))
    swing = next(p for p in reg.problems if p.kind == "swing" and p.brick == victim)
    px = FX * 0.0448 / np.linalg.norm(poses[victim][:3, 3])
    assert px < MIN_TAG_PX
    assert f"only {px:.0f} px across" in swing.message and f"under the {MIN_TAG_PX:.0f} px" in swing.message
    # what to do, in numbers a pinhole camera gives: the distance where 44.8 mm spans MIN_TAG_PX, the size
    # that spans it at this distance
    assert f"within {FX * 0.0448 / MIN_TAG_PX:.2f} m" in swing.message
    assert f"print tags of {1000 * MIN_TAG_PX * d / FX:.0f} mm" in swing.message
    # big enough tags: the attachment is the suspect
    reg = register(prop.model, _obs(poses, 0.2), readings, arm, cfg, Thresholds(max_bone_mm=500))
    swing = next(p for p in reg.problems if p.kind == "swing" and p.brick == victim)
    assert "px across" not in swing.message and swing.message.endswith("check how it is attached")


def test_unseen_brick_with_small_tags_says_so(lamp):
    arm, cfg, prop = lamp
    poses, _ = _swung(prop)
    obs = _obs(poses, 0.0448)
    obs["large2"] = BrickObservation(None, 0, 5, (4,), tag_size_m=0.0448, fx_px=FX)
    with pytest.raises(RegistrationRefused) as e:
        register(prop.model, obs, {}, arm, cfg)
    msg = str(e.value)
    assert "brick large2 is not seen (tag 4)" in msg and "px across" in msg and "move the camera within" in msg
