"""Element readings at registration time: a ``waldo-readings`` file or a ``waldo-take`` recording.

``waldo-readings`` v1 is one JSON object ``{"format": "waldo-readings",
"version": 1, "values": {"large1": 12.0, "ultrasonic1": 0.31, ...}}`` (degrees
for motors and gyros, metres otherwise).  From a take, each element's reading
is the median of its non-stale samples (the prop is held still).
"""
from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
from waldo.mapping.jsonfile import read_text_file

FORMAT = "waldo-readings"
VERSION = 1


class ReadingsError(ValueError):
    """Unusable readings; the message is meant for the user."""


def _check_values(values, where):
    if not isinstance(values, dict) or not values:
        raise ReadingsError(f"{where}: 'values' must be a non-empty object of element id -> number")
    out = {}
    for k, v in values.items():
        if not isinstance(v, (int, float)) or isinstance(v, bool) or not math.isfinite(v):
            raise ReadingsError(f"{where}: the reading of {k} must be a finite number, got {v!r}")
        out[str(k)] = float(v)
    return out


def readings_from_take(path) -> dict:
    """Median of each element's non-stale samples in a take file."""
    from waldo.capture.take import TakeError, read_take
    try:
        take = read_take(path)
    except (TakeError, OSError) as e:
        raise ReadingsError(f"{path}: {e}") from None
    vals = {}
    for s in take.samples:
        if s.get("stale"):
            continue
        for k, v in s["values"].items():
            if v is not None:
                vals.setdefault(k, []).append(v)
    if not vals:
        raise ReadingsError(f"{path}: the take holds no usable sample")
    return {k: float(np.median(v)) for k, v in vals.items()}


def load_readings(path) -> dict:
    """{element id: reading} from a ``waldo-readings`` JSON or a ``waldo-take`` JSONL file."""
    p = Path(path)
    text = read_text_file(path, ReadingsError)
    first = text.split("\n", 1)[0]
    try:
        head = json.loads(first)
    except ValueError:
        head = None
    if isinstance(head, dict) and head.get("format") == "waldo-take":
        return readings_from_take(p)
    try:
        doc = json.loads(text)
    except json.JSONDecodeError as e:
        raise ReadingsError(f"{path}: not valid JSON (line {e.lineno}, column {e.colno}: {e.msg})") from None
    if not isinstance(doc, dict) or doc.get("format") != FORMAT:
        raise ReadingsError(f"{path}: not a readings file (expected {FORMAT!r} JSON or a waldo-take recording)")
    if doc.get("version") != VERSION:
        raise ReadingsError(f"{path}: readings version {doc.get('version')!r} is not supported (this Waldo reads "
                            f"{VERSION})")
    return _check_values(doc.get("values"), str(path))
