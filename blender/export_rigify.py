"""Export Rigify's metarigs as ``waldo-armature`` files.

Run ``python -m waldo.blender.export_rigify -o examples/rigify``: enables the bundled
Rigify add-on, creates each metarig in an empty scene and writes
``<out>/<name>.json`` with :func:`blender.armature_io.armature_to_dict`.
"""
from __future__ import annotations

import argparse
import sys
from pathlib import Path

import bpy
import addon_utils  # noqa: E402  (importable once bpy is)

from .armature_io import armature_to_dict
from waldo.mapping.outfile import write_text_atomic

from .docio import dumps_armature

METARIGS = ("human", "basic_human", "basic_quadruped", "cat", "horse", "wolf", "bird", "shark")


def enable_rigify():
    """Enable the Rigify add-on bundled with bpy (idempotent)."""
    if not addon_utils.check("rigify")[1]:
        addon_utils.enable("rigify", default_set=True)


def create_metarig(kind):
    """Add the Rigify metarig ``kind`` (one of :data:`METARIGS`) and return its object."""
    enable_rigify()
    if bpy.context.object is not None and bpy.context.object.mode != "OBJECT":
        bpy.ops.object.mode_set(mode="OBJECT")
    op = getattr(bpy.ops.object, f"armature_{kind}_metarig_add")
    if op() != {"FINISHED"}:
        raise RuntimeError(f"could not add the {kind} metarig")
    return bpy.context.active_object


def export_metarig(kind):
    """The ``waldo-armature`` dict of a freshly created metarig named ``kind``."""
    obj = create_metarig(kind)
    doc = armature_to_dict(obj)
    doc["name"] = kind
    doc["source"] = f"Rigify {kind} metarig, Blender {bpy.app.version_string}"
    data = obj.data
    bpy.data.objects.remove(obj)
    bpy.data.armatures.remove(data)     # so the next metarig is named "metarig" again
    return doc


def main(argv=None):
    ap = argparse.ArgumentParser(prog="python -m waldo.blender.export_rigify", description=__doc__.splitlines()[0])
    ap.add_argument("-o", "--out", default="examples/rigify", help="output folder (default: %(default)s)")
    ap.add_argument("names", nargs="*", default=list(METARIGS), help="metarigs to export (default: all)")
    args = ap.parse_args(argv)
    bad = [n for n in args.names if n not in METARIGS]
    if bad:
        ap.error(f"unknown metarig {bad[0]!r}; choose from {', '.join(METARIGS)}")
    out = Path(args.out)
    for kind in args.names:
        doc = export_metarig(kind)
        path = out / f"{kind}.json"
        write_text_atomic(path, dumps_armature(doc), skip_unchanged=True)
        print(f"{path}: {len(doc['bones'])} bones")
    return 0


if __name__ == "__main__":
    sys.exit(main())
