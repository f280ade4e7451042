"""Which rig-map elements the prop can move itself (no scipy: Blender's side reads it too)."""
from __future__ import annotations

import re

MOTOR_TYPES = ("large", "medium")


def element_type(element_id):
    """The element type a rig-map element id names: ``large2`` -> ``large``, ``hip.x`` -> ``hip``."""
    return re.sub(r"\d+$", "", element_id.split(".")[0])


def is_motor(element_id):
    """True for an element the prop can turn itself (an EV3 large or medium motor); sensors, the hip
    and the body cannot be moved, so the bones they drive are set by hand."""
    return element_type(element_id) in MOTOR_TYPES
