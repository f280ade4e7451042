"""The LEGO parts a Waldo prop is built from, and where their holes are.

Every figure here was read off the official LDraw library (``ldraw-parts``
2206; docs/ldraw.md has the connection-point tables that
:mod:`render.ldraw.connections` extracts from the library's own hole
primitives): positions in LDU (1 LDU = 0.4 mm, one stud = 20 LDU) in the part's
own LDraw frame (−y up).  The tests check the placements built from these
numbers against the connection points the reader finds in the library, so a
wrong figure here fails them.

Parts (LDraw file = LEGO design id; BrickLink item id where it differs):

=====  =========================================  ==========
part   what                                       BrickLink
=====  =========================================  ==========
95646  EV3 intelligent brick                      95646c01
95658  EV3 large motor: hub axis x, rotor x∈±30   95658c01
99455  EV3 medium motor: hub axis z, opening at   99455c01
       z = 0 facing −z, body z ∈ [0, 181]
95652  EV3 ultrasonic sensor                      95652c01
99380  EV3 gyro sensor                            99380c01
95654  EV3 infrared sensor                        95654c01
95648  EV3 touch sensor                           95648c01
32523 32316 32524 40490 32525 41239 32278
       Technic beams 3 5 7 9 11 13 15: holes on z, 20 apart, centred; hole axis y
60483  Technic beam 2 liftarm: axle hole at 0, pin hole at z = 20 (axis y)
2780   Technic pin with friction: along x, x ∈ ±20
64782  Technic panel 5 x 11 (the tag carrier): face normal y, face holes at (±80, 0, ±40)
4519 3705 32073 3706 44294 3707 60485 3737
       Technic axles 3 to 10: along x, centred (60 to 200 LDU)
=====  =========================================  ==========
"""
from __future__ import annotations

import numpy as np

LDU_M = 0.0004                    # metres per LDraw unit
STUD = 20.0                       # LDU between neighbouring holes

NAMES = {
    "95646": "EV3 brick", "95658": "EV3 large motor", "99455": "EV3 medium motor",
    "95652": "EV3 ultrasonic sensor", "99380": "EV3 gyro sensor", "95654": "EV3 infrared sensor",
    "95648": "EV3 touch sensor", "60483": "Technic beam 2 with axle hole", "2780": "Technic pin with friction",
    "64782": "Technic panel 5 x 11",
}
AXLES = {60: "4519", 80: "3705", 100: "32073", 120: "3706", 140: "44294", 160: "3707", 180: "60485", 200: "3737"}
BEAMS = {3: "32523", 5: "32316", 7: "32524", 9: "40490", 11: "32525", 13: "41239", 15: "32278"}
for _n, _p in BEAMS.items():
    NAMES[_p] = f"Technic beam {_n}"
for _n, _p in AXLES.items():
    NAMES[_p] = f"Technic axle {_n // 20}"
BRICKLINK = {"95646": "95646c01", "95658": "95658c01", "99455": "99455c01", "95652": "95652c01",
             "99380": "99380c01", "95654": "95654c01", "95648": "95648c01"}
DEVICE_PART = {"large": "95658", "medium": "99455", "ultrasonic": "95652", "gyro": "99380",
               "infrared": "95654", "touch": "95648"}

# LDraw colour codes (LDConfig.ldr) and the BrickLink colour ids of the same colours.
BLACK, BLUE, RED, YELLOW, WHITE, LBGRAY, DBGRAY, TAN = 0, 1, 4, 14, 15, 71, 72, 19
BRICKLINK_COLOUR = {0: 11, 1: 7, 4: 5, 14: 3, 15: 1, 71: 86, 72: 85, 19: 2}
COLOUR_OF = {"64782": WHITE, "95646": LBGRAY, "95658": LBGRAY, "99455": LBGRAY, "95652": LBGRAY, "99380": LBGRAY,
             "95654": LBGRAY, "95648": LBGRAY, "60483": RED, "2780": BLACK, "4519": DBGRAY, "3705": DBGRAY,
             **{a: DBGRAY for a in AXLES.values()}}


class MotorGeometry:
    """Where a motor's hub and mounting holes are (part frame, LDU).

    ``hub``: unit axis the output turns about, pointing from the housing to the
    side the child link is on; ``face``: the point on that axis where the
    output side's first free layer starts.  ``parallel``: pins of a mount beam
    whose holes are parallel to the hub (the beam lies flat against ``face``,
    the axle passing through one of its holes), ``parallel_run``: the beam's
    direction from the hub hole, ``parallel_holes``: the holes it needs on
    that side of the hub (pins go in ``parallel_pins``, indices along the run).
    ``perpendicular``: pins of a mount beam whose holes are perpendicular to
    the hub, ``perp_centre``: the centre of its middle hole, ``perp_run``: its
    direction, ``perp_axis``: its hole axis, ``perp_pins``: hole offsets
    (along the run, holes) that take pins, ``perp_side``: the housing lies on
    ``perp_side * perp_axis`` of that beam.  ``hub_depth``: how deep the axle
    goes into the hub behind ``face`` (LDU).
    """

    def __init__(self, part, hub, face, hub_depth, parallel_run, parallel_pins, parallel_span,
                 perp_centre, perp_run, perp_axis, perp_pins, perp_side):
        self.part = part
        self.hub = np.asarray(hub, float)
        self.face = np.asarray(face, float)
        self.hub_depth = float(hub_depth)
        self.parallel_run = np.asarray(parallel_run, float)
        self.parallel_pins = tuple(parallel_pins)
        self.parallel_span = tuple(parallel_span)
        self.perp_centre = np.asarray(perp_centre, float)
        self.perp_run = np.asarray(perp_run, float)
        self.perp_axis = np.asarray(perp_axis, float)
        self.perp_pins = tuple(perp_pins)
        self.perp_side = float(perp_side)


MOTORS = {
    # large: the rotor's axle hole runs through x in [-30, 30]; the housing's bottom-rear holes at
    # (+-20, 0, -140) and (+-20, 0, -180) (connhole, axis x) take a beam on the side x in [30, 50] whose
    # holes run from the hub (z = 0) to z = -180; the back face's top row (x = -20, 0, 20; y = -100;
    # z = -200, axis z) takes a beam across the back at z = -220.
    "large": MotorGeometry("95658", hub=(1, 0, 0), face=(30, 0, 0), hub_depth=60,
                           parallel_run=(0, 0, -1), parallel_pins=(7, 9), parallel_span=(0, 9),
                           perp_centre=(0, -100, -220), perp_run=(1, 0, 0), perp_axis=(0, 0, 1),
                           perp_pins=(-1, 1), perp_side=1),
    # medium: the hub's axle hole opens at z = 0 and is 20 deep; the front face's holes (+-20, 0, 0) (axis z)
    # take a beam across the face; the side holes (30, +-20, 10) (axis x) a beam at x = 40 along y.
    "medium": MotorGeometry("99455", hub=(0, 0, -1), face=(0, 0, 0), hub_depth=20,
                            parallel_run=(1, 0, 0), parallel_pins=(-1, 1), parallel_span=(-1, 1),
                            perp_centre=(40, 0, 10), perp_run=(0, 1, 0), perp_axis=(1, 0, 0),
                            perp_pins=(-1, 1), perp_side=-1),
}


def beam_part(holes: int) -> str:
    """The shortest stocked beam with at least ``holes`` holes (odd lengths 3..15)."""
    for n in sorted(BEAMS):
        if n >= holes:
            return BEAMS[n]
    raise ValueError(f"no single beam has {holes} holes (15 at most)")


def beam_holes(part: str) -> int:
    return next(n for n, p in BEAMS.items() if p == part)


def axle_part(length_ldu: float) -> tuple[str, float]:
    """The shortest axle at least ``length_ldu`` long, and its length."""
    for n in sorted(AXLES):
        if n >= length_ldu - 1e-6:
            return AXLES[n], float(n)
    raise ValueError(f"no axle is {length_ldu} LDU long")
