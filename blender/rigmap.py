"""A parsed ``waldo-rigmap`` v1 document, shaped for posing (no bpy).

Validation is :func:`mapping.rigmap.validate_rigmap` (the format's owner);
this module turns the checked document into small frozen records that
:class:`blender.posing.Poser` walks every frame.  A rot binding drives slot
``slot`` of ``rotation_orders[bone]`` (``"xyz"``, the proper-Euler ``"xyx"``…).
Problems are :class:`mapping.errors.MappingError` with one readable sentence.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

from waldo.mapping.errors import MappingError
from waldo.mapping.rigmap import load_rigmap as _load_document
from waldo.mapping.rigmap import validate_rigmap


@dataclass(frozen=True)
class Binding:
    """One element → bone channel rule (``slot`` is None for loc bindings)."""
    element: str
    bone: str
    channel: str
    axis: str
    slot: int | None
    sign: int
    scale: float


@dataclass(frozen=True)
class Configuration:
    """A named set of bindings with the rotation order string of each bone."""
    name: str
    phrase: str
    bones: tuple
    rotation_orders: dict
    bindings: tuple


@dataclass(frozen=True)
class RigMap:
    armature: str
    elements: tuple
    configurations: tuple

    def configuration(self, name):
        for c in self.configurations:
            if c.name == name:
                return c
        raise MappingError(f"the rig map has no configuration {name!r} "
                           f"(it has {', '.join(c.name for c in self.configurations)})")

    @property
    def names(self):
        return tuple(c.name for c in self.configurations)


def _configuration(c):
    binds = []
    for b in c["bindings"]:
        scale = b.get("scale", 1.0)
        if not isinstance(scale, (int, float)) or isinstance(scale, bool) or not math.isfinite(scale):
            raise MappingError(f"configuration {c['name']!r}: binding of {b['element']} has scale {scale!r} "
                               "(use a finite number)")
        binds.append(Binding(b["element"], b["bone"], b["channel"], b["axis"],
                             b["slot"] if b["channel"] == "rot" else None, int(b.get("sign", 1)), float(scale)))
    return Configuration(c["name"], str(c.get("phrase") or c["name"]), tuple(c["bones"]),
                         dict(c.get("rotation_orders") or {}), tuple(binds))


def rigmap_from_dict(data):
    """Validate a parsed rig-map document and return a :class:`RigMap`."""
    validate_rigmap(data)
    elements = tuple(e["id"] for e in data.get("elements", []) if isinstance(e, dict) and "id" in e)
    return RigMap(str(data.get("armature", "")), elements, tuple(_configuration(c) for c in data["configurations"]))


def load_rigmap(path):
    """Read and validate a rig-map JSON file; every problem is a :class:`MappingError`."""
    data = _load_document(path)
    try:
        return rigmap_from_dict(data)
    except MappingError as e:
        raise MappingError(f"{path}: {e}") from None
