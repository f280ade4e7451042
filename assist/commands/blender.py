"""``waldo blender export-armature | apply`` and ``waldo blender-addon``.

The .blend handling (and bpy) lives in blender/files.py; bpy loads only when a Blender command runs.
Outputs that already exist are kept as ``<name>.bak`` before being replaced.
"""
from __future__ import annotations

from pathlib import Path

from waldo.assist.errors import UserError
from waldo.assist.outputs import add_output
from waldo.blender import files
from waldo.mapping.outfile import install_file, temporary_name, write_text_atomic


def cmd_export_armature(args):
    files.open_blend(args.blend)
    from waldo.blender.armature_io import armature_to_dict
    from waldo.blender.docio import dumps_armature
    obj = files.armature_object(args.object)
    doc = armature_to_dict(obj)
    doc["source"] = f"{Path(args.blend).name}, Blender {files.version_string()}"
    try:
        bak = write_text_atomic(args.output, dumps_armature(doc))
    except OSError as e:
        raise UserError(f"cannot write {args.output}: {e.strerror or e}") from None
    print(f"{args.output}: {obj.name}, {len(doc['bones'])} bones" + (f" (previous file kept as {bak})" if bak else ""))
    return 0


def _read_samples(path):
    try:
        from waldo.capture.take import TakeError, read_take
    except ImportError as e:
        raise UserError(f"cannot read takes: {e}") from None
    try:
        take = read_take(path)
    except FileNotFoundError:
        raise UserError(f"{path}: no such take file") from None
    except (TakeError, OSError) as e:
        raise UserError(f"{path}: {e}") from None
    samples = [(float(r["t"]), r["values"]) for r in take.samples]
    if not samples:
        raise UserError(f"{path}: the take has no samples")
    return samples, take.malformed, take


def _press_indices(take, element):
    """Sample indices at which ``element`` (a touch sensor) was pressed.

    An event carries the ``seq`` of the sample that saw the change; a press
    whose sample is missing keys the last sample before it in time.
    """
    samples = take.samples
    by_seq = {r["seq"]: i for i, r in enumerate(samples)}
    out = []
    for e in take.events:
        if e.get("element") != element or e.get("state") != "pressed":
            continue
        i = by_seq.get(e["seq"])
        if i is None:
            before = [k for k, r in enumerate(samples) if r["t"] <= e["t"]]
            if not before:
                continue
            i = before[-1]
        out.append(i)
    return out


def cmd_apply(args):
    from waldo.mapping.errors import MappingError
    from waldo.blender.rigmap import load_rigmap
    rigmap = load_rigmap(args.rigmap)          # MappingError → one line, exit 2
    samples, malformed, take = _read_samples(args.take)
    key_at = None
    if args.keys_at:
        key_at = _press_indices(take, args.keys_at)
        if not key_at:
            raise UserError(f"{args.take}: no press of {args.keys_at} in the take, so no pose to key "
                            f"(leave out --keys-at to key every frame)")
    if Path(args.output).resolve() == Path(args.blend).resolve():
        raise UserError("write the baked animation to a new file, not over the input .blend")
    files.open_blend(args.blend)
    from waldo.blender.bake import bake_samples
    obj = files.armature_object(args.object or (rigmap.armature if files.has_object(rigmap.armature) else None))
    try:
        frames = bake_samples(obj, rigmap, samples, configuration=args.configuration, fps=args.fps,
                              start_frame=args.start_frame, register_first=args.register_first, key_at=key_at)
    except MappingError as e:
        raise UserError(str(e)) from None
    out = Path(args.output)
    tmp = temporary_name(out)
    try:
        out.parent.mkdir(parents=True, exist_ok=True)
        files.save_copy(tmp)
        bak = install_file(tmp, out)
    except (OSError, files.BlenderFileError) as e:
        raise UserError(f"cannot write {out}: {e.strerror if isinstance(e, OSError) else e}") from None
    finally:
        tmp.unlink(missing_ok=True)
    note = f"; {malformed} malformed line(s) skipped" if malformed else ""
    print(f"{args.output}: {len(frames)} frame{'' if len(frames) == 1 else 's'} keyed on {obj.name} "
          f"({frames[0]}–{frames[-1]}) from {len(samples)} samples{note}"
          + (f" (previous file kept as {bak})" if bak else ""))
    return 0


def cmd_addon(args):
    from waldo.blender.addon_build import build_zip
    out, bak, n = build_zip(args.output)
    print(f"{out}: Waldo extension, {n} files" + (f" (previous file kept as {bak})" if bak else ""))
    print("install: Blender > Edit > Preferences > Get Extensions > Install from Disk")
    return 0


def register(subparsers):
    p = subparsers.add_parser("blender", help="Blender files: export an armature, bake a take")
    sub = p.add_subparsers(dest="blender_command", metavar="ACTION", parser_class=type(p))
    e = sub.add_parser("export-armature", help="write a .blend's armature as waldo-armature JSON")
    e.add_argument("blend", metavar="FILE.blend")
    e.add_argument("--object", help="armature object name (needed when the file has several)")
    add_output(e, "-o", "--output", required=True, metavar="armature.json")
    e.set_defaults(func=cmd_export_armature)
    a = sub.add_parser("apply", help="bake a recorded take into keyframes through a rig map")
    a.add_argument("rigmap", metavar="RIGMAP.json")
    a.add_argument("take", metavar="TAKE")
    a.add_argument("blend", metavar="FILE.blend")
    add_output(a, "-o", "--output", required=True, metavar="out.blend")
    a.add_argument("--object", help="armature object (default: the rig map's armature, or the only one)")
    a.add_argument("--configuration", help="rig-map configuration to drive (default: the first)")
    a.add_argument("--fps", type=float, help="frames per second (default: the scene's)")
    a.add_argument("--start-frame", type=int, default=1, help="frame of t = 0 (default: 1)")
    a.add_argument("--keys-at", metavar="TOUCH", help="key only the poses where this touch sensor (e.g. touch1) "
                                                      "was pressed: pose-to-pose keyframes")
    a.add_argument("--register-first", action="store_true",
                   help="take the first sample as the rest pose (registration offsets)")
    a.set_defaults(func=cmd_apply)
    p.set_defaults(func=lambda args: (p.print_help(), 2)[1])
    z = subparsers.add_parser("blender-addon", help="build the Waldo Blender extension zip")
    add_output(z, "-o", "--output", default="waldo.zip", metavar="waldo.zip")
    z.set_defaults(func=cmd_addon)
