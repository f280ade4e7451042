"""The EV3 sensors on the LEGO prop: pinned to a beam through their pin–axle–pin row.

Every EV3 sensor (95652 ultrasonic, 95654 infrared, 99380 gyro, 95648 touch) has, in its part frame, pin
holes along x at (0, 0, ±20) (20 deep, x ∈ ±10) with an axle hole between; two friction pins join it to
a beam beside it (centre 20 LDU away along x) through two holes two apart.  Where it goes
(docs/assembly.md):

* a **distance sensor** (ultrasonic, infrared) bound to a bone's location rides on the link *upstream* of
  that bone (a location is in the parent's frame) and looks along the negative location axis, at a wall
  or the floor, so that moving the bone along +axis grows the reading; it looks along its −z (the
  LDraw convention: a part's front faces −z);
* a **gyro** bound to a bone's rotation rides on the link that stands for the bone, its measuring axis
  (its top face's normal, −y in its part frame) along the rotation axis;
* a **touch sensor** (a command: ``commands`` of the configuration) sits on the base.

Each is placed where :mod:`.clearance` finds it clear, else a note says so.
"""
from __future__ import annotations

import numpy as np

from ..ports import element_type
from . import parts as P
from .attach import fits, try_attach
from .design import AXES, BONE_TO_PROP, LegoProp, Piece, _T, _frame, _perp

SENSOR_TYPES = ("ultrasonic", "infrared", "gyro", "touch")


def _want(config, element, prop):
    """(link to ride on, which local axis must point where (or None), that direction) for a sensor."""
    t = element_type(element)
    if t == "touch":
        return "base", None, None
    bd = next((b for b in config["bindings"] if b["element"] == element), None)
    if bd is None:
        return None, None, None
    bone_link = next((k for k, v in prop.links.items() if bd["bone"] in v.bones), None)
    if bone_link is None:
        return None, None, None
    axis = bd.get("sign", 1) * BONE_TO_PROP[:, AXES[bd["axis"]]]
    if t == "gyro":
        return bone_link, np.array([0.0, -1.0, 0.0]), axis
    parent = prop.links[bone_link].parent or "base"
    return parent, np.array([0.0, 0.0, -1.0]), -axis


def _placements(c, j, local_axis, direction):
    """Sensor frames on carrier ``c`` at hole ``j``: x along ±h, z along ±d (4 ways), filtered."""
    for sx in (1.0, -1.0):
        for sz in (1.0, -1.0):
            R = _frame([(1, 0, 0), (0, 0, 1)], [sx * c.h, sz * c.d])
            if local_axis is not None and (R @ local_axis) @ direction < 0.999:
                continue
            yield R


def add_sensors(prop: LegoProp, config: dict, carriers: dict, checker=None) -> dict:
    """Pin the configuration's sensors; returns {element: block id}."""
    els = {b["element"] for b in config["bindings"]} | set(config.get("commands") or {})
    out = {}
    for el in sorted(e for e in els if element_type(e) in SENSOR_TYPES):
        link, local_axis, direction = _want(config, el, prop)
        blk = None
        for c in carriers.get(link, []) if link else []:
            for j in range(c.lo - 6, c.hi + 7):
                if not fits(c, {j - 1, j + 1}):
                    continue
                for R in _placements(c, j, local_axis, direction):
                    x = R[:, 0]
                    part = P.DEVICE_PART[element_type(el)]
                    sensor = Piece(part, P.LBGRAY, _T(R, c.hole(j) - 20.0 * x), link, "", "sensor")
                    pieces = [sensor]
                    for k in (-1, 1):
                        Rp = _frame([(1, 0, 0), (0, 1, 0)], [x, _perp(x, c.d)])
                        pieces.append(Piece("2780", P.BLACK, _T(Rp, c.hole(j + k) - 10.0 * x), link, "", "pin"))
                    blk = try_attach(prop, c, pieces, [1, 2], {j - 1, j + 1}, f"block_{el}",
                                     f"{el}: {P.NAMES[part].lower()}", {"element": el, "sensor": element_type(el)},
                                     checker)
                    if blk is not None:
                        break
                if blk is not None:
                    break
            if blk is not None:
                break
        if blk is None:
            prop.notes.append(f"no clear place for {el} on the prop: mount it by hand as docs/assembly.md says")
        else:
            out[el] = blk.id
    return out
