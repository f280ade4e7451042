"""Registration from RGB-D frames: track, check visibility, fit the chain, register.

:func:`register_frames` is what ``waldo register`` runs: every frame is
searched for tags (:func:`~assist.registration.observe.observe_frames`); a brick
of the prop model that is not tracked in at least half of the frames refuses
registration at once, naming it (nothing is guessed for it); the prop's
kinematic chain is then fitted to every tag corner and in-tag depth sample of
all frames (:func:`~assist.registration.chainfit.fit_chain`) and
:func:`~assist.registration.core.register` turns the fit into offsets, the
prop-to-character transform and residuals.
"""
from __future__ import annotations

from .chainfit import fit_chain
from .core import Thresholds, check_visibility, register
from .observe import aggregate, observe_frames, with_tag_sizes
from .result import RegistrationRefused


def register_frames(model, frames, layout, readings, armature, config, thresholds: Thresholds = Thresholds()):
    """(Registration, ChainFit) from RGB-D frames of the still prop (see the module docstring).

    Raises
    ------
    RegistrationRefused
        When a brick is not seen often enough (the problems name it and its tags).
    """
    per_frame, sightings = observe_frames(frames, layout)
    K = frames[0].intrinsics.matrix()
    obs = with_tag_sizes(aggregate(per_frame, layout, bricks=list(model.bricks)), sightings, layout, K[0, 0])
    unseen = check_visibility(model, obs, thresholds)
    if unseen:
        raise RegistrationRefused(unseen)
    init = {b: o.T_cam_brick for b, o in obs.items() if o.T_cam_brick is not None}
    chain = fit_chain(model, sightings, K, init)
    return register(model, obs, readings, armature, config, thresholds, chain=chain), chain
