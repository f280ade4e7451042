"""Which EV3 port each element of a rig map plugs into, and how devices are named to the user.

The streamed element ids come from the brick's port inventory
(:func:`capture.ev3.stream.elements_for`): per element type, numbered from 1 in
port order A-D then 1-4.  So that those ids are the rig map's, the ports are
handed out in the order of the rig map's element list (whose ids are numbered
per type in that same order, docs/formats.md §2.1): motors on A, B, C, D,
sensors on 1, 2, 3, 4.  The assignment is the rig map's, not one
configuration's, so switching configurations never means re-cabling.
"""
from __future__ import annotations

from waldo.capture.ev3 import opcodes as op
from waldo.capture.ev3.devices import BY_ELEMENT, kind_of, type_label

from .errors import AssemblyError

MOTOR_TYPES = ("large", "medium")
SENSOR_TYPES = ("gyro", "ultrasonic", "infrared", "touch")
EV3_TYPES = MOTOR_TYPES + SENSOR_TYPES
PORTS = op.ALL_PORTS                     # "A".."D", "1".."4"


def element_type(element_id: str) -> str:
    """``large2`` -> ``large``; ``hip.x`` -> ``hip``."""
    return "hip" if element_id.startswith("hip") else element_id.rstrip("0123456789")


def short_name(type_or_id) -> str:
    """What the user calls a device: ``large`` / type id 7 -> ``large motor``; 126 -> ``nothing``."""
    if isinstance(type_or_id, int):
        if kind_of(type_or_id) is None:
            return type_label(type_or_id)
        return kind_of(type_or_id).label.removeprefix("EV3 ")
    if type_or_id in BY_ELEMENT:
        return BY_ELEMENT[type_or_id].label.removeprefix("EV3 ")
    return {"box": "base box", "beam": "Technic beam"}.get(type_or_id, type_or_id)


def a(name: str) -> str:
    """``a`` or ``an`` before a device name."""
    return ("an " if name[:1].lower() in "aeiou" else "a ") + name


def type_id(element_type_name: str) -> int:
    """The EV3 firmware's device type code of an element type (7 large, 8 medium, 30 ultrasonic, ...)."""
    return BY_ELEMENT[element_type_name].type_id


def assign_ports(rigmap: dict) -> dict:
    """{element id: port} for every EV3 element of the rig map's element list.

    Raises
    ------
    AssemblyError
        More than four motors or four sensors (one EV3 brick has ports A-D and 1-4).
    """
    motors, sensors = [], []
    for e in rigmap.get("elements", []):
        t = e.get("type")
        if t in MOTOR_TYPES:
            motors.append(e["id"])
        elif t in SENSOR_TYPES:
            sensors.append(e["id"])
    for ids, ports, what in ((motors, op.MOTOR_PORTS, "motor"), (sensors, op.SENSOR_PORTS, "sensor")):
        if len(ids) > len(ports):
            raise AssemblyError(f"the rig map lists {len(ids)} {what}s ({', '.join(ids)}), but an EV3 brick has "
                                f"only {len(ports)} {what} ports ({'-'.join((ports[0], ports[-1]))})")
    out = dict(zip(motors, op.MOTOR_PORTS))
    out.update(zip(sensors, op.SENSOR_PORTS))
    return out


def plugged_elements(rigmap: dict, used: set, ports: dict) -> tuple[list, list]:
    """(spares, unused): EV3 elements of the rig map that a configuration does not use.

    A *spare* must still be plugged in: a used element of the same type sits on a
    later port, and without the spare the brick would number that one lower
    (``large3`` on C reads as ``large2`` when B is empty).  The others may stay out.
    """
    spares, unused = [], []
    for el, port in ports.items():
        if el in used:
            continue
        t = element_type(el)
        later = [u for u in used if element_type(u) == t and PORTS.index(ports[u]) > PORTS.index(port)]
        (spares if later else unused).append(el)
    return spares, unused


def inventory_entry(element_id: str, port: str) -> dict:
    """The expected-inventory record of one plugged element."""
    t = element_type(element_id)
    return {"element": element_id, "type": t, "type_id": type_id(t), "device": short_name(t)}
