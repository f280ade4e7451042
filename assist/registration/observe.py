"""Brick poses for registration: track RGB-D frames with the tag tracker and average per brick.

The prop is held still while registering, so each brick's pose is averaged
over the frames in which it was tracked (chordal mean of the rotations,
median of the translations, which shrugs off a stray frame).
"""
from __future__ import annotations

import numpy as np
from scipy.spatial.transform import Rotation

from .core import BrickObservation
from .geometry import make_T


def aggregate(per_frame: list, layout: dict, bricks=None) -> dict:
    """{brick id: :class:`BrickObservation`} from a list of ``{brick id: BrickPose}`` tracker results.

    Parameters
    ----------
    per_frame : list of dict
        One tracker result per frame (``capture.tags.PropTracker.track``).
    layout : dict
        The tag layout, brick id -> ``BrickLayout`` (for the tag ids in messages).
    bricks : iterable of str, optional
        Bricks to report (default: every brick of the layout).
    """
    ids = list(layout) if bricks is None else list(bricks)
    out = {}
    for bid in ids:
        Ts = [r[bid].T_cam_brick for r in per_frame
              if bid in r and r[bid].status == "tracked" and r[bid].T_cam_brick is not None]
        tags = tuple(t.id for t in layout[bid].tags) if bid in layout else ()
        if not Ts:
            out[bid] = BrickObservation(None, 0, len(per_frame), tags)
            continue
        Ts = np.asarray(Ts, float)
        R = Rotation.from_matrix(Ts[:, :3, :3]).mean().as_matrix()
        t = np.median(Ts[:, :3, 3], axis=0)
        out[bid] = BrickObservation(make_T(R, t), len(Ts), len(per_frame), tags)
    return out


def with_tag_sizes(observations: dict, sightings: list, layout: dict, fx_px: float) -> dict:
    """The observations with each brick's tag size in the image (for the messages about range).

    ``tag_px`` is the median over frames of the longest edge (pixels) of the
    brick's detected tags; ``tag_size_m`` its largest tag (metres).
    """
    from dataclasses import replace
    out = {}
    for bid, ob in observations.items():
        edges = [float(np.max(np.linalg.norm(s.corners - np.roll(s.corners, 1, axis=0), axis=1)))
                 for s in sightings if s.brick == bid]
        sizes = [t.size for t in layout[bid].tags] if bid in layout else []
        out[bid] = replace(ob, tag_px=float(np.median(edges)) if edges else None,
                           tag_size_m=max(sizes) if sizes else None, fx_px=float(fx_px))
    return out


def track_frames(frames, layout: dict, use_icp=False) -> list:
    """Run :class:`capture.tags.PropTracker` on every frame; returns the per-frame results."""
    return observe_frames(frames, layout, use_icp=use_icp)[0]


def observe_frames(frames, layout: dict, use_icp=False) -> tuple[list, list]:
    """(per-frame tracker results, tag sightings) of every frame.

    Every whole frame is searched at full resolution (the prop is still: no
    need for the tracker's region-of-interest shortcuts), the detections go to
    :class:`capture.tags.PropTracker` (per-brick poses: visibility and the start
    of the chain fit) and, with the depth samples inside each tag
    (:func:`capture.tags.depthfit.tag_samples`), become the
    :class:`~assist.registration.chainfit.TagSighting` s that
    :func:`~assist.registration.chainfit.fit_chain` fits.
    """
    from waldo.capture.tags import PropTracker, make_detector
    from waldo.capture.tags.depthfit import tag_samples

    from .chainfit import TagSighting
    detector = make_detector("pupil")
    tracker = PropTracker(layout, detector=detector, use_icp=use_icp)
    tag_of = {t.id: (b.id, t) for b in layout.values() for t in b.tags}
    per_frame, sightings = [], []
    for k, fr in enumerate(frames):
        dets = detector.detect(fr.color)
        per_frame.append(tracker.track(fr, detections=dets))
        mine = [(tag_of[d.id], d) for d in dets if d.id in tag_of]
        samples = {s.tag.id: s for s in tag_samples([(t, d) for (_, t), d in mine], fr.depth)}
        for (bid, t), d in mine:
            s = samples.get(t.id)
            uv, z = (s.uv, s.z) if s is not None else (np.zeros((0, 2)), np.zeros(0))
            sightings.append(TagSighting(bid, k, t, np.asarray(d.corners, float), uv, z))
    return per_frame, sightings
