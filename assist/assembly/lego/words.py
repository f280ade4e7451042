"""The instructions in words, in the builder's frame: right/left, up/down, towards you/away from you.

The builder holds the prop as the pictures show it: its front (−y) towards them, z up.  Parts are named
as a LEGO booklet would ("the 15-long beam you added in step 2"), never by a part's own faces.
"""
from __future__ import annotations

import numpy as np

from . import parts as P
from .design import LegoProp

WORDS = {(0, 1): "right", (0, -1): "left", (1, 1): "away from you", (1, -1): "towards you",
         (2, 1): "up", (2, -1): "down"}


def direction(v) -> str:
    """The builder's word for the direction ``v`` (prop frame), by its largest component."""
    v = np.asarray(v, float)
    k = int(np.argmax(np.abs(v)))
    return WORDS[(k, 1 if v[k] > 0 else -1)]


def _beam_name(prop: LegoProp, i: int) -> str:
    part = prop.pieces[i].part
    return f"{P.beam_holes(part)}-long beam" if part in P.BEAMS.values() else P.NAMES.get(part, part)


def _where(prop: LegoProp, i: int, step_of: dict) -> str:
    p = prop.pieces[i]
    if p.link == "base":
        x = p.T[0, 3]
        side = "right" if x > 1 else "left" if x < -1 else "front"
        kind = {"base mast": "upright beam", "base beam": "beam"}.get(p.role, "beam")
        return f"the {kind} on the {side} of the EV3 brick (step 1)"
    return f"the {_beam_name(prop, i)} you added in step {step_of[i]}"


def step_texts(prop: LegoProp, ports: dict | None = None) -> list[str]:
    """One paragraph per block, in build order."""
    ports = ports or {}
    step_of = {}
    out = []
    for k, blk in enumerate(prop.blocks, 1):
        for i in blk.pieces:
            step_of[i] = k
        info = blk.info
        if blk.id == "block_base":
            out.append("Lay the EV3 brick screen up, buttons towards you. Pin the beams to its sides and under its "
                       "front with friction pins, as the picture shows.")
            continue
        if blk.id.startswith("tags_"):
            t = prop.tags.get(blk.link)
            tag = f" and stick tag {t['id']} from the tag sheet in the middle of its face" if t else ""
            facing = direction(t["T_prop_tag"][:3, 2]) if t else ""
            where = _where(prop, info["carrier"], step_of) if "carrier" in info else "its beam"
            out.append(f"Pin a white 5 x 11 panel flat on {where} with two pins{tag}; the tag faces {facing}.")
            continue
        if "sensor" in info:
            part = prop.pieces[blk.pieces[0]]
            look = {"gyro": "its top face (the arrows)", "touch": "its button"}.get(info["sensor"], "its eyes")
            axis = part.T[:3, 1] * -1 if info["sensor"] == "gyro" else -part.T[:3, 2]
            port = ports.get(blk.element)
            plug = f" Plug it into port {port} of the brick." if port else ""
            out.append(f"Take the {P.NAMES[part.part]} ({blk.element}). Pin it beside "
                       f"{_where(prop, info['carrier'], step_of)} with two pins, {look} facing {direction(axis)}.{plug}")
            continue
        motor = P.NAMES[P.MOTORS[info['motor']].part]
        where = _where(prop, info["carrier"], step_of)
        hole = abs(info["hole"])
        beyond = " on the other side of its axle" if info["hole"] < 0 else " from its axle"
        at = f", at its hole {hole}{beyond}" if prop.pieces[info["carrier"]].link != "base" and hole else ""
        port = ports.get(blk.element)
        plug = f" Plug it into port {port} of the brick." if port else ""
        how = ("flat against it, the axle passing through the beam" if info["mode"] == "parallel"
               else "across its back")
        out.append(
            f"Take the {motor} ({blk.element}). Pin it to {where}{at}, {how}, its red hub facing "
            f"{direction(info['hub'])}. Push a {P.NAMES[info['axle']].lower()} into the hub, slide the red liftarm "
            f"onto the axle, then the {_beam_name(prop, info['child_beam'])} pointing {direction(info['direction'])}; "
            f"pin it to the liftarm. Turning this motor turns {info['bone']} about its {info['axis']} axis.{plug}")
    return out
