"""Step-by-step assembly of the prop a rig-map configuration needs (``waldo-assembly`` v1, docs/assembly.md).

The paper builds the prop's assembly from the mapping result (Lamberti et al.
2018, §4.1.5 and Appendix A: every motor or sensor an *elementary block*
joined to its parent at standard mounting points, on the axis it drives).
:func:`make_plan` orders the bricks of that prop so that a parent always comes
before its children (depth first from the base), and for each step says which
EV3 device to take, which port it plugs into (:mod:`.ports`: the ids the brick
will report are then the rig map's), where it mounts on its parent
(:func:`.mounts.describe_mount`), which bone it drives and how, and what the
brick's port inventory must be once the step is done.  Pure data: the result
is a JSON-serialisable dict.
"""
from __future__ import annotations

import numpy as np

from waldo.assist.registration.geometry import invert
from waldo.assist.registration.model import FORMAT as PROP_FORMAT, VERSION as PROP_VERSION

from .derive import derived_bricks, model_bricks
from .errors import AssemblyError
from .mounts import FEATURE, complete, describe_mount
from .ports import EV3_TYPES, PORTS, a, assign_ports, element_type, inventory_entry, plugged_elements, short_name

FORMAT = "waldo-assembly"
VERSION = 1


def pick_configuration(rigmap: dict, name: str | None) -> dict:
    """The configuration called ``name`` (its name or voice phrase); the first when ``name`` is None."""
    confs = rigmap["configurations"]
    if name is None:
        return confs[0]
    for c in confs:
        if name in (c["name"], c.get("phrase")):
            return c
    raise AssemblyError(f"the rig map has no configuration {name!r} (it has: {', '.join(c['name'] for c in confs)})")


def _order(bricks) -> list:
    """Depth first from each root, children in their given order: every parent before its children."""
    kids = {}
    for b in bricks:
        kids.setdefault(b.parent, []).append(b)
    out = []

    def walk(b):
        out.append(b)
        for c in kids.get(b.id, []):
            walk(c)
    for r in kids.get(None, []):
        walk(r)
    if len(out) != len(bricks):
        raise AssemblyError("the prop model's bricks do not form trees hanging from root bricks")
    return out


def _drive_text(bd, order, t) -> str:
    bone, axis = bd["bone"], bd["axis"]
    if bd["channel"] == "rot":
        slot = f" (slot {bd['slot']} of its rotation order {order!r})" if len(order) > 1 else ""
        how = "turning it" if t in ("large", "medium", "gyro") else "the distance it measures"
        return f"{how} rotates {bone} about the bone's {axis} axis{slot}"
    if t in ("large", "medium", "gyro"):
        return f"turning its output (a wheel or a rack) moves {bone} along the bone's {axis} axis"
    return (f"it measures {bone}'s location along the bone's {axis} axis: moving the prop away from the wall "
            f"or floor its {FEATURE[t]} face grows the reading")


def _drives(element, config) -> list:
    t = element_type(element)
    out = []
    for bd in config["bindings"]:
        if bd["element"] == element:
            order = config.get("rotation_orders", {}).get(bd["bone"], "")
            out.append({"bone": bd["bone"], "channel": bd["channel"], "axis": bd["axis"], "slot": bd.get("slot"),
                        "sign": bd.get("sign", 1), "text": _drive_text(bd, order, t)})
    return out


def _step_text(b, port, mount, drives, command) -> str:
    name = short_name(b.type)
    if b.element is None:
        head = f"Take {a(name)} ({b.id})" + (" as the base of the prop." if mount is None else f" and mount it {mount['text']}.")
    else:
        alias = "" if b.id == b.element else f", brick {b.id} of the prop model"
        head = f"Plug {a(name)} ({b.element}{alias}) into port {port}, then " + \
            ("stand it as a base of the prop." if mount is None else f"mount it {mount['text']}.")
    tail = [d["text"] for d in drives]
    if command:
        tail.append(f"press it to {command.replace('_', ' ')}")
    return head + "".join(f" {s[0].upper()}{s[1:]}." for s in tail)


def prop_document(bricks, config_name) -> dict:
    """The ``waldo-prop`` v1 model of the planned prop (for ``waldo register``)."""
    by_id = {b.id: b for b in bricks}
    out = []
    for b in bricks:
        d = {"id": b.id, "element": b.element, "parent": b.parent}
        if b.joint is not None:
            d["joint"] = b.joint
        if b.parent is not None:
            d["T_parent_brick"] = np.round(invert(by_id[b.parent].T_prop) @ b.T_prop, 9).tolist()
        if b.points:
            d["points"] = b.points
        out.append(d)
    return {"format": PROP_FORMAT, "version": PROP_VERSION, "name": f"prop for {config_name}",
            "configuration": config_name, "bricks": out}


def make_plan(rigmap: dict, configuration: str | None = None, prop=None, armature=None, scale: float = 0.15) -> dict:
    """The ``waldo-assembly`` document for one configuration of a validated rig map.

    Parameters
    ----------
    rigmap : dict
        A ``waldo-rigmap`` v1 document (``mapping.rigmap.load_rigmap``).
    configuration : str, optional
        Name or voice phrase; default the first configuration.
    prop : assist.registration.model.PropModel, optional
        Build the prop as this model says; missing sensors are added (:func:`.mounts.complete`).
    armature : mapping.armature.Armature, optional
        Without ``prop``: shape the derived prop as the character at ``scale`` (prop metres per armature
        unit); without either, the canonical upright layout (:func:`.derive.canonical_armature`).
    """
    if rigmap.get("options", {}).get("mode") == "nui":
        raise AssemblyError("this rig map is NUI-only: your body drives it, there is no prop to build")
    config = pick_configuration(rigmap, configuration)
    ports = assign_ports(rigmap)
    needed = [bd["element"] for bd in config["bindings"]] + list(config.get("commands") or {})
    for el in needed:
        if element_type(el) in EV3_TYPES and el not in ports:
            raise AssemblyError(f"configuration {config['name']!r} uses {el}, which the rig map's element list lacks")
    if prop is not None:
        bricks = model_bricks(prop)
        for b in bricks:
            if b.element is not None and element_type(b.element) in EV3_TYPES and b.element not in ports:
                raise AssemblyError(f"brick {b.id} of the prop model carries {b.element}, which the rig map's "
                                    f"element list lacks")
    else:
        bricks = derived_bricks(config, armature, scale)
    bricks = _order(complete(bricks, config))
    if not any(b.element for b in bricks):
        raise AssemblyError(f"configuration {config['name']!r} uses no EV3 motor or sensor: there is no prop to build")
    used = {b.element for b in bricks if b.element and element_type(b.element) in EV3_TYPES}
    spares, unused = plugged_elements(rigmap, used, ports)
    by_id = {b.id: b for b in bricks}
    inventory = {p: None for p in PORTS}
    steps = []
    for b in bricks:
        port = ports.get(b.element) if b.element else None
        if port is not None:
            inventory[port] = inventory_entry(b.element, port)
        mount = describe_mount(b, by_id[b.parent]) if b.parent is not None else None
        drives = _drives(b.element, config) if b.element else []
        command = (config.get("commands") or {}).get(b.element) if b.element else None
        steps.append({"index": len(steps) + 1, "brick": b.id, "element": b.element, "type": b.type,
                      "shape": dict(b.shape), "device": short_name(b.type), "port": port,
                      "type_id": inventory[port]["type_id"] if port else None, "parent": b.parent,
                      "added": b.added, "mount": mount, "joint": b.joint,
                      "T_prop_brick": np.round(b.T_prop, 6).tolist(), "drives": drives, "command": command,
                      "inventory": dict(inventory), "text": _step_text(b, port, mount, drives, command)})
    for el in sorted(spares, key=lambda e: PORTS.index(ports[e])):
        port = ports[el]
        inventory[port] = inventory_entry(el, port)
        t = element_type(el)
        steps.append({"index": len(steps) + 1, "brick": None, "element": el, "type": t, "shape": {"type": t},
                      "device": short_name(t), "port": port, "type_id": inventory[port]["type_id"],
                      "parent": None, "added": True, "mount": None, "joint": None, "T_prop_brick": None,
                      "drives": [], "command": None, "inventory": dict(inventory),
                      "text": (f"Plug {a(short_name(t))} ({el}) into port {port} and keep it beside the prop: it "
                               f"drives nothing here, but without it the brick would number the later "
                               f"{short_name(t)}s one lower.")})
    body = sorted({bd["element"] for bd in config["bindings"] if element_type(bd["element"]) == "hip"})
    notes = []
    if prop is not None and prop.configuration not in (None, config["name"]):
        notes.append(f"the prop model was made for configuration {prop.configuration!r}, not {config['name']!r}")
    if unused:
        notes.append("not used by this configuration (plug them in or leave them out): "
                     + ", ".join(f"{e} on port {ports[e]}" for e in unused))
    if body:
        notes.append(f"{', '.join(body)}: your hips, tracked by the depth camera (no brick)")
    return {"format": FORMAT, "version": VERSION, "armature": rigmap.get("armature"),
            "configuration": config["name"], "phrase": config.get("phrase"),
            "source": "prop model" if prop is not None else ("armature" if armature is not None else "canonical"),
            "ports": {p: dict(v) if v else None for p, v in inventory.items()},
            "port_of": dict(ports), "spares": spares, "unused": unused, "body": body,
            "prop": prop_document(bricks, config["name"]), "steps": steps, "notes": notes}


def validate_plan(doc) -> dict:
    """Check the header and the shape of a ``waldo-assembly`` document; raises :class:`AssemblyError`."""
    from waldo.mapping.jsonfile import check_header
    check_header(doc, FORMAT, VERSION, "assembly plan", AssemblyError)
    steps = doc.get("steps")
    if not isinstance(steps, list) or not steps or not isinstance(doc.get("ports"), dict):
        raise AssemblyError("an assembly plan needs a non-empty 'steps' list and a 'ports' object")
    seen = set()
    for i, s in enumerate(steps):
        if not isinstance(s, dict) or s.get("index") != i + 1:
            raise AssemblyError(f"step #{i + 1} must be an object with 'index' {i + 1}")
        if s.get("parent") is not None and s["parent"] not in seen:
            raise AssemblyError(f"step {i + 1}: its parent {s['parent']!r} is not built by an earlier step")
        if s.get("brick"):
            seen.add(s["brick"])
    return doc
