"""The rig map: the mapping result as a versioned JSON document.

Format ``waldo-rigmap`` version 1 (documented in ``docs/formats.md``): per
configuration its name, voice phrase, bones, rotation orders, and per element
channel the bound bone, DOF kind, axis, rotation-order slot, sign and scale
(the gain, also written as ``gain`` with its ``unit``, :mod:`mapping.gains`);
with the configuration cost and the per-metric terms per bone.
"""
from __future__ import annotations

import math

from .errors import MappingError
from .jsonfile import check_header, load_json_file

FORMAT = "waldo-rigmap"
VERSION = 1
_METRICS = ("node", "coverage", "range", "annoyance", "chain", "symmetry", "partitions")


def _r(x):
    return round(float(x), 6)


def _g(x):
    """A gain to 6 significant digits (m/deg gains are small)."""
    return float(f"{float(x):.6g}")


UNITS = ("deg/deg", "m/m", "deg/m", "m/deg")


def rigmap_to_dict(result):
    """Serialise a :class:`mapping.solver.MappingResult`."""
    opt = result.options
    els = []
    if result.elements is not None:
        for e in result.elements.elements:
            item = {"id": e.id, "type": e.type, "kind": e.kind}
            if e.type == "hip":
                item["channels"] = [c.id for c in result.elements.channels if c.element == e.id]
            els.append(item)
    touch = {e.id: "insert_keyframe" for e in (result.elements.commands if result.elements else [])}
    configs = []
    for c in result.configurations:
        configs.append({
            "name": c.name,
            "phrase": c.phrase,
            "controls": c.controls,
            "bones": list(c.bones),
            "rotation_orders": dict(c.rotation_orders),
            "bindings": [{"element": b.channel, "bone": b.bone, "channel": b.kind, "axis": b.axis,
                          "slot": b.slot, "sign": 1, "scale": _g(b.gain), "gain": _g(b.gain), "unit": b.unit,
                          "gain_from": b.gain_from, "cost": _r(b.cost)} for b in c.bindings],
            "cost": _r(c.cost),
            "terms": {k: _r(c.terms.get(k, 0.0)) for k in _METRICS},
            "bone_terms": {b: {k: _r(v.get(k, 0.0)) for k in _METRICS} for b, v in c.bone_terms.items()},
            "prop": c.prop,
            "commands": dict(touch),
        })
    return {
        "format": FORMAT,
        "version": VERSION,
        "armature": result.armature.name,
        "options": {"mode": opt.mode, "po": opt.po, "symmetry": opt.symmetry, "weights": dict(opt.weights),
                    "iterations": opt.iterations, "ns_scale": opt.ns_scale,
                    "paper_euler": opt.paper_euler},
        "elements": els,
        "total_cost": _r(result.total_cost),
        "configurations": configs,
        "notes": list(result.notes),
    }


def validate_rigmap(data):
    """Check a parsed rig map; raises :class:`MappingError` naming the problem."""
    check_header(data, FORMAT, VERSION, "rig map")
    confs = data.get("configurations")
    if not isinstance(confs, list) or not confs:
        raise MappingError("a rig map needs a non-empty 'configurations' list")
    for i, c in enumerate(confs):
        where = f"configuration #{i}"
        if not isinstance(c, dict) or not isinstance(c.get("name"), str):
            raise MappingError(f"{where}: needs a string 'name'")
        where = f"configuration {c['name']!r}"
        if not isinstance(c.get("bones"), list) or not isinstance(c.get("bindings"), list):
            raise MappingError(f"{where}: needs 'bones' and 'bindings' lists")
        orders = c.get("rotation_orders", {})
        seen = set()
        for b in c["bindings"]:
            if not isinstance(b, dict):
                raise MappingError(f"{where}: every binding must be an object")
            for key in ("element", "bone", "channel", "axis"):
                if not isinstance(b.get(key), str):
                    raise MappingError(f"{where}: a binding lacks a string {key!r}")
            if b["channel"] not in ("rot", "loc") or b["axis"] not in ("x", "y", "z"):
                raise MappingError(f"{where}: binding of {b['element']} has channel {b['channel']!r} "
                                   f"axis {b['axis']!r}")
            if b["bone"] not in c["bones"]:
                raise MappingError(f"{where}: binding of {b['element']} names bone {b['bone']!r} "
                                   f"outside the configuration")
            if b["element"] in seen:
                raise MappingError(f"{where}: element {b['element']} is bound twice")
            seen.add(b["element"])
            if b["channel"] == "rot":
                o = orders.get(b["bone"], "")
                s = b.get("slot")
                if not isinstance(s, int) or not 0 <= s < len(o) or o[s] != b["axis"]:
                    raise MappingError(f"{where}: binding of {b['element']} to {b['bone']} slot {s!r} "
                                       f"does not match rotation order {o!r}")
            if b.get("sign", 1) not in (1, -1):
                raise MappingError(f"{where}: binding of {b['element']} has sign {b.get('sign')!r} (use 1 or -1)")
            _check_gain(b, where)
    return data


def _finite(v):
    return isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v)


def _check_gain(b, where):
    """``scale`` is the factor readers apply; ``gain`` (with ``unit``) names it and must agree."""
    what = f"{where}: binding of {b['element']}"
    if "scale" in b and not _finite(b["scale"]):
        raise MappingError(f"{what} has scale {b['scale']!r} (use a finite number)")
    if "gain" in b:
        if not _finite(b["gain"]):
            raise MappingError(f"{what} has gain {b['gain']!r} (use a finite number)")
        if "scale" in b and not math.isclose(b["gain"], b["scale"], rel_tol=1e-9, abs_tol=1e-12):
            raise MappingError(f"{what} has gain {b['gain']!r} but scale {b['scale']!r}: they must be equal")
    if "unit" in b and b["unit"] not in UNITS:
        raise MappingError(f"{what} has unit {b['unit']!r} (use one of {', '.join(UNITS)})")


def load_rigmap(path):
    """Read and validate a rig map file; errors are :class:`MappingError`."""
    return load_json_file(path, validate_rigmap)
