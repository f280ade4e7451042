"""``waldo register``: automatic rest-pose registration of the prop to the character.

Hold the prop still, roughly in the rest pose, in front of the depth camera;
record a few frames (``waldo camera record`` or a frames folder) and the
element readings; then::

    waldo register --rigmap R.json --armature A.json --prop P.json \\
        --frames DIR_or_ONI --readings readings.json [--config NAME] -o registration.json

writes the zero offsets, the prop-to-character transform and the residuals
(``waldo-registration`` v1, docs/registration.md), or refuses naming the brick
to turn.  An existing output is kept as ``.bak``.
"""
from __future__ import annotations

import json
from pathlib import Path

from waldo.assist.errors import UserError
from waldo.assist.outputs import add_output


def register(subparsers):
    p = subparsers.add_parser("register", help="register the prop to the character's rest pose (tags + readings)")
    p.add_argument("--rigmap", required=True, help="rig map (waldo-rigmap v1, from 'waldo map -o')")
    p.add_argument("--armature", required=True, help="character armature (waldo-armature v1)")
    p.add_argument("--prop", default=None,
                   help="prop model (waldo-prop v1, docs/registration.md); default: prop.json next to the frames")
    p.add_argument("--frames", required=True, help="folder of color_<k>.png/depth_<k>.png, or an .oni recording")
    p.add_argument("--layout", default=None, help="tag layout (waldo-tag-layout v1); default: layout.json in the "
                                                  "frames folder (or next to the .oni file)")
    p.add_argument("--readings", required=True, help="element readings: waldo-readings JSON or a waldo-take file")
    p.add_argument("--config", default=None, help="configuration name (default: the prop model's, else the first)")
    p.add_argument("--max-frames", type=int, default=30, help="use at most this many frames (default 30)")
    p.add_argument("--max-rest-deg", type=float, default=None, help="refuse when an element is further than "
                                                                    "this from rest (default 10)")
    p.add_argument("--max-bone-mm", type=float, default=None, help="refuse when a bone is further than this from "
                                                                   "its rest position (default 25)")
    add_output(p, "-o", "--output", required=True, help="registration JSON to write (an existing one is kept "
                                                         "as .bak)")
    p.set_defaults(func=run)


def _beside(frames: Path, name: str) -> Path:
    return (frames if frames.is_dir() else frames.parent) / name


def _pick_config(rigmap, name, prop_conf):
    confs = rigmap["configurations"]
    want = name or prop_conf
    if want is None:
        return confs[0]
    for c in confs:
        if c["name"] == want or c.get("phrase") == want:
            return c
    raise UserError(f"the rig map has no configuration {want!r} (it has: {', '.join(c['name'] for c in confs)})")


def _write(path: Path, doc) -> Path | None:
    from waldo.mapping.outfile import write_text_atomic
    return write_text_atomic(path, json.dumps(doc, indent=1) + "\n")


def run(args) -> int:
    from dataclasses import replace

    from waldo.capture.tags import load_layout
    from waldo.capture.tags.layout import LayoutError
    from waldo.mapping.armature import load_armature
    from waldo.mapping.rigmap import load_rigmap

    from waldo.assist.registration import RegistrationRefused, Thresholds, load_prop, registration_to_dict
    from waldo.assist.registration.inputs import FramesError, read_frames
    from waldo.assist.registration.model import PropModelError
    from waldo.assist.registration.pipeline import register_frames
    from waldo.assist.registration.readings import ReadingsError, load_readings

    if args.max_frames < 1:
        raise UserError("--max-frames must be at least 1")
    frames_path = Path(args.frames)
    prop_path = Path(args.prop) if args.prop else _beside(frames_path, "prop.json")
    layout_path = Path(args.layout) if args.layout else _beside(frames_path, "layout.json")
    rigmap = load_rigmap(args.rigmap)
    armature = load_armature(args.armature)
    try:
        model = load_prop(prop_path)
    except PropModelError as e:
        hint = "" if args.prop else " (give the prop model with --prop)"
        raise UserError(f"{e}{hint}") from None
    try:
        layout = load_layout(layout_path)
    except LayoutError as e:
        hint = "" if args.layout else " (give the tag layout with --layout)"
        raise UserError(f"{e}{hint}") from None
    missing = [b for b in model.bricks if b not in layout]
    if missing:
        raise UserError(f"brick {missing[0]} of the prop model is not in the tag layout {layout_path}")
    try:
        readings = load_readings(args.readings)
        frames, note = read_frames(frames_path, args.max_frames)
    except (ReadingsError, FramesError) as e:
        raise UserError(str(e)) from None
    config = _pick_config(rigmap, args.config, model.configuration)
    th = Thresholds()
    if args.max_rest_deg is not None:
        th = replace(th, max_rest_deg=args.max_rest_deg)
    if args.max_bone_mm is not None:
        th = replace(th, max_bone_mm=args.max_bone_mm)
    print(f"tracking {len(frames)} frame(s) (intrinsics: {note}); configuration {config['name']!r}")
    try:
        reg, _chain = register_frames(model, frames, layout, readings, armature, config, th)
        reg.require_ok()
    except RegistrationRefused as e:
        lines = [p.message for p in e.problems]
        raise UserError("registration refused: " + lines[0] + "".join(f"; {m}" for m in lines[1:])) from None
    for w in reg.warnings:
        print(f"warning: {w}")
    doc = registration_to_dict(reg, sources={"rigmap": str(args.rigmap), "armature": str(args.armature),
                                             "prop": str(prop_path), "frames": str(frames_path),
                                             "frames_used": len(frames), "readings": str(args.readings)})
    for el, off in reg.offsets.items():
        unit = "m" if el.startswith(("ultrasonic", "infrared", "hip")) else "°"
        print(f"  {el:12s} offset {off:+10.3f} {unit}")
    S = reg.camera_to_character
    print(f"  prop -> character: scale {S.scale:.4f}, fit RMS {reg.fit_rms_mm:.1f} mm over {reg.points} points")
    for b, r in reg.bones.items():
        mm = "-" if r.position_mm is None else f"{r.position_mm:.1f} mm"
        print(f"  {b:12s} from rest: {r.rest_deg:5.2f}°  {mm}")
    bak = _write(Path(args.output), doc)
    if bak is not None:
        print(f"kept the previous {args.output} as {bak.name}")
    print(f"registration written to {args.output}")
    return 0
