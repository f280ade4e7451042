"""Baking a recorded take into keyframes (headless or in the UI).

Sample times map to scene frames as ``start_frame + round(t · fps)``; every
frame that receives samples is keyed once, with the pose of its last sample;
the scene's frame range becomes the keyed frames' (issue 12: a 1–97 bake no
longer plays on to frame 250).
"""
from __future__ import annotations

import bpy

from .recording import FastKeyer
from .posing import Poser


def bake_samples(obj, rigmap, samples, configuration=None, fps=None, start_frame=1, register_first=False,
                 what="both", scene=None, key_at=None):
    """Apply ``samples`` (``[(t seconds, {element: value}), ...]``) and key them.

    Parameters
    ----------
    configuration : str, optional
        Rig-map configuration whose bones are driven and keyed (default: the first).
    fps : float, optional
        Frames per second (default: the scene's).
    register_first : bool
        Use the first sample's readings as registration offsets (rest pose).
    key_at : iterable of int, optional
        Indices into ``samples``: key only the poses of these samples (pose to
        pose, e.g. where a touch sensor was pressed), each at its own frame.

    Returns
    -------
    list of int
        The frames keyed, in order.
    """
    scene = scene or bpy.context.scene
    fps = fps or scene.render.fps / (scene.render.fps_base or 1.0)
    poser = Poser(obj, rigmap, configuration)
    if register_first and samples:
        poser.register(samples[0][1])
    keyed = []
    keyer = FastKeyer(obj, list(poser.bones), what)
    frames = [start_frame + int(round(t * fps)) for t, _ in samples]
    wanted = None if key_at is None else set(key_at)
    for i, ((_t, values), f) in enumerate(zip(samples, frames)):
        poser.apply(values)
        if wanted is not None:
            if i not in wanted or (keyed and keyed[-1] == f):
                continue
        elif i + 1 < len(frames) and frames[i + 1] == f:
            continue
        keyer.key(f)
        keyed.append(f)
    keyer.finish()
    if keyed:                    # the scene plays the take: its frame range is the take's
        scene.frame_start = keyed[0]
        scene.frame_end = keyed[-1]
    return keyed
