"""Gains with units: how far a bone moves per unit of its element's reading.

Readings come in the element's own unit (``docs/take-format.md``): motors and
gyros in degrees, the ultrasonic and infrared sensors and the hip in metres;
the Kinect skeleton's joints in degrees (rotation) and metres (position).  A
bone's rotation DOFs are in degrees, its location DOFs in metres.  The gain of
a binding is the factor ``DOF value = sign · gain · (reading − offset)``, in
``DOF unit / element unit``:

* same quantity (degrees → degrees, metres → metres): **1**, the element moves
  the bone as it moves itself;
* a position channel driving a rotation (``deg/m``): the element's range covers
  the DOF's range, ``gain = DOF span / element range``, the DOF span being the
  bone's Limit Rotation range on that axis, else 180° (±90° about rest);
* a rotation channel driving a location (``m/deg``): a quarter turn (90°) of the
  element covers the DOF's span, ``gain = span / 90°``, the span being the
  bone's Limit Location range on that axis (both limits set), else the bone's
  length (the character's own scale), else 0.1 m for a zero-length bone.

Overrides (``--gain ELEMENT=VALUE``): a number in the binding's unit, for every
binding of that element; or ``gear:R`` for a rotation element turning a pinion
of radius ``R`` metres on a rack (``gain = 2πR / 360°`` m/deg), for its bindings
that drive a location.
"""
from __future__ import annotations

import math
import re

from .errors import MappingError

QUARTER_TURN_DEG = 90.0
DEFAULT_ROT_SPAN_DEG = 180.0
DEFAULT_LOC_SPAN_M = 0.1
_NUMBER = re.compile(r"^[+-]?(\d+(\.\d*)?|\.\d+)([eE][+-]?\d+)?$")


def element_unit(channel_id, elements):
    """``"deg"`` or ``"m"``: the unit of a channel's readings."""
    if channel_id.startswith("kinect."):
        return "deg" if ".rot." in channel_id else "m"
    return "deg" if elements.channel(channel_id).rotational else "m"


def _limit_span(bone, kind, axis):
    """The bone's active Limit Rotation (degrees) / Limit Location (metres) span on ``axis``, or None."""
    spans = []
    for c in bone.raw.get("constraints") or []:
        if not isinstance(c, dict) or c.get("mute") is True or c.get("influence", 1.0) == 0:
            continue
        lo, hi = c.get(f"min_{axis}", 0.0), c.get(f"max_{axis}", 0.0)
        if not all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in (lo, hi)):
            continue
        if kind == "rot" and c.get("type") == "LIMIT_ROTATION" and c.get(f"use_limit_{axis}") is True:
            spans.append(math.degrees(abs(hi - lo)))
        elif (kind == "loc" and c.get("type") == "LIMIT_LOCATION"
              and c.get(f"use_min_{axis}") is True and c.get(f"use_max_{axis}") is True):
            spans.append(abs(hi - lo))
    spans = [s for s in spans if s > 1e-9 and math.isfinite(s)]
    return min(spans) if spans else None


def default_gain(bone, kind, axis, el_unit, el_range_m):
    """(gain, unit, reason) for one binding of a bone DOF to an element."""
    dof_unit = "deg" if kind == "rot" else "m"
    unit = f"{dof_unit}/{el_unit}"
    if dof_unit == el_unit:
        return 1.0, unit, "same quantity"
    if kind == "rot":                        # metres -> degrees
        span = _limit_span(bone, "rot", axis)
        why = f"Limit Rotation {axis} span {span:.4g}°" if span else f"{DEFAULT_ROT_SPAN_DEG:.0f}° (±90°)"
        span = span or DEFAULT_ROT_SPAN_DEG
        rng = el_range_m if el_range_m else 1.0
        return span / rng, unit, f"{why} over the element's {rng:.4g} m range"
    span = _limit_span(bone, "loc", axis)       # degrees -> metres
    if span:
        why = f"Limit Location {axis} span {span:.4g} m"
    else:
        length = math.dist(bone.head, bone.tail)
        span = length if length > 1e-6 else DEFAULT_LOC_SPAN_M
        why = f"bone length {span:.4g} m" if length > 1e-6 else f"{span:.4g} m (zero-length bone)"
    return span / QUARTER_TURN_DEG, unit, f"{why} per quarter turn"


def parse_gains(items, channel_ids):
    """``["large1=0.002", "large2=gear:0.012"]`` -> {channel id: spec}.

    A spec is ``("value", g)`` or ``("gear", radius_m)``; errors are
    :class:`MappingError` naming the item.
    """
    out = {}
    for text in items or ():
        if "=" not in text:
            raise MappingError(f"--gain {text!r}: write ELEMENT=VALUE (in the binding's unit) or ELEMENT=gear:RADIUS_M")
        cid, val = (s.strip() for s in text.split("=", 1))
        if channel_ids is not None and cid not in channel_ids:
            raise MappingError(f"--gain {text!r}: no element channel {cid!r} (have {', '.join(sorted(channel_ids))})")
        kind, num = ("gear", val[5:].strip()) if val.lower().startswith("gear:") else ("value", val)
        if not _NUMBER.match(num) or not math.isfinite(float(num)) or float(num) == 0:
            raise MappingError(f"--gain {text!r}: {num!r} is not a finite non-zero number")
        if kind == "gear" and float(num) <= 0:
            raise MappingError(f"--gain {text!r}: a gear radius must be positive (metres)")
        out[cid] = (kind, float(num))
    return out


def assign_gains(arm, elements, configurations, overrides=None):
    """Set ``gain``, ``unit`` and ``gain_from`` on every binding, in place."""
    overrides = dict(overrides or {})
    geared = {cid for cid, (kind, _) in overrides.items() if kind == "gear"}
    for c in configurations:
        for b in c.bindings:
            kinect = b.channel.startswith("kinect.")
            rng = None if kinect else elements.channel(b.channel).range_m
            g, unit, why = default_gain(arm[b.bone], b.kind, b.axis, element_unit(b.channel, elements), rng)
            spec = overrides.get(b.channel)
            if spec is not None:
                kind, v = spec
                if kind == "value":
                    g, why = v, "--gain"
                elif unit == "m/deg":
                    g, why = 2 * math.pi * v / 360.0, f"gear of radius {v:g} m"
                    geared.discard(b.channel)
            b.gain, b.unit, b.gain_from = g, unit, why
    if geared:
        cid = sorted(geared)[0]
        raise MappingError(f"--gain {cid}=gear:{overrides[cid][1]:g}: a gear turns a rotation into a position, "
                           f"but {cid} drives no location in this mapping (give a plain VALUE instead)")
