"""``waldo assemble``: build the prop a configuration needs, step by step, and check the build.

    waldo assemble RIGMAP.json [--configuration NAME] [--prop prop.json | --armature A.json] -o booklet/
    waldo assemble RIGMAP.json --check [--brick SPEC] [--frames DIR [--layout L]] [--step N]

The first writes the booklet (``index.html``, ``step_NN.png``, ``prop.png``,
``assembly.json``, ``prop.json``; docs/assembly.md); the second reads the brick's
port inventory (and, with ``--frames``, tracks the prop's tags) and prints, per
step, OK or what to fix; exit status 2 when the prop is not as planned.
"""
from __future__ import annotations

import sys
from pathlib import Path

import numpy as np

from waldo.assist.errors import UserError
from waldo.assist.outputs import add_output
from waldo.assist.commands.ev3 import add_brick_arguments


def register(subparsers):
    p = subparsers.add_parser("assemble", help="step-by-step instructions for a configuration's prop; check a build",
                              description="Write an illustrated booklet for building the prop of one rig-map "
                                          "configuration, or check a build against it (ports and tag poses).")
    p.add_argument("rigmap", help="rig map (waldo-rigmap v1, from 'waldo map -o')")
    p.add_argument("--configuration", "--config", default=None, help="configuration name or phrase (default: the first)")
    p.add_argument("--prop", default=None, help="prop model to follow (waldo-prop v1); default: derive one")
    p.add_argument("--armature", default=None, help="shape the derived prop as this character (waldo-armature v1)")
    p.add_argument("--scale", type=float, default=0.15, help="with --armature: prop metres per armature unit (0.15)")
    add_output(p, "-o", "--out", kind="folder", default=None, help="booklet folder to write (existing files are kept as .bak)")
    p.add_argument("--check", action="store_true", help="check a build against the plan (exit 2 if it is not as planned)")
    add_brick_arguments(p)
    p.add_argument("--no-ports", action="store_true", help="with --check: do not talk to the brick")
    p.add_argument("--frames", default=None, help="with --check: RGB-D frames (folder or .oni) to check tag poses")
    p.add_argument("--layout", default=None, help="tag layout (default: layout.json beside the frames)")
    p.add_argument("--max-frames", type=int, default=10, help="track at most this many frames (default 10)")
    p.add_argument("--step", type=int, default=None, help="with --check: check steps 1..N only (a build in progress)")
    p.add_argument("--max-deg", type=float, default=10.0, help="rotation tolerance of a pose check (degrees, 10)")
    p.add_argument("--max-mm", type=float, default=10.0, help="position tolerance of a pose check (mm, 10)")
    p.set_defaults(func=run)


def _plan(args):
    from waldo.assist.assembly import make_plan
    from waldo.assist.registration.model import PropModelError, load_prop
    from waldo.mapping.armature import load_armature
    from waldo.mapping.rigmap import load_rigmap
    rigmap = load_rigmap(args.rigmap)
    prop = armature = None
    if args.prop and args.armature:
        raise UserError("give --prop or --armature, not both")
    if args.prop:
        try:
            prop = load_prop(args.prop)
        except PropModelError as e:
            raise UserError(str(e)) from None
    if args.armature:
        armature = load_armature(args.armature)
    if not args.scale > 0:
        raise UserError("--scale must be a positive number")
    plan = make_plan(rigmap, args.configuration, prop, armature, args.scale)
    others = [c["name"] for c in rigmap["configurations"] if c["name"] != plan["configuration"]]
    if others and args.configuration is None:
        print(f"configuration {plan['configuration']!r} (others: {', '.join(others)}; pick one with --configuration)")
    return plan, rigmap, armature


def run(args) -> int:
    if not args.check and not args.out:
        raise UserError("give -o FOLDER to write the booklet, or --check to check a build")
    plan, rigmap, armature = _plan(args)
    if args.out:
        from waldo.assist.assembly.booklet import write_booklet
        from waldo.mapping.progress import Progress
        out = Path(args.out)
        stage = "the booklet"
        try:
            with Progress(f"assemble {out}", quiet_under_s=1.0) as bar, bar.ticking():
                try:
                    res = write_booklet(plan, out)
                except OSError as e:
                    raise UserError(f"cannot write into {out}: {e}") from None
                bar.say(f"{len(plan['steps'])} steps for {plan['configuration']!r} written to {out}/index.html "
                        f"({res['ms_per_image']:.0f} ms per picture)", sys.stdout)
                stage = "the LEGO model and its pictures"
                _write_lego(args, out, rigmap, armature, bar)
        except KeyboardInterrupt:
            kept = "the booklet is complete; " if stage != "the booklet" else ""
            print(f"waldo: assemble interrupted while writing {stage}: {kept}the files finished so far are in "
                  f"{out} (each whole; run it again to finish)", file=sys.stderr)
            return 130
    if not args.check:
        return 0
    return _check(args, plan)


def lego_design(rigmap, configuration, armature=None, scale=0.15):
    """``(LegoProp, LDraw Library or None)``: the prop in real LEGO parts for one configuration, as the booklet
    builds it (the character's hierarchy and bone lengths with ``armature``, ``scale`` prop metres per armature
    unit; the clearance search when the LDraw library is there). ``waldo assemble`` and ``waldo assist --lego``
    use this one design, so the assistant's ghost is the booklet's part."""
    from waldo.assist.assembly.lego import design_prop
    from waldo.assist.assembly.lego.clearance import block_checker
    from waldo.assist.assembly.lego.solid import Solids
    from waldo.assist.assembly.plan import pick_configuration
    from waldo.render.ldraw import Library, LDrawMissing
    config = pick_configuration(rigmap, configuration)
    parents = lengths = None
    if armature is not None:
        parents = {b.name: b.parent for b in armature.bones}
        lengths = {b.name: float(np.linalg.norm(np.subtract(b.tail, b.head))) for b in armature.bones}
    try:
        lib = Library()
    except LDrawMissing:
        lib = None                      # no clearance search, no pictures: the model files are still written
    checker = block_checker(Solids(lib)) if lib is not None else None
    return design_prop(config, parents=parents, scale=scale, lengths=lengths, checker=checker), lib


def _write_lego(args, out, rigmap, armature, bar):
    """The prop in real LEGO parts beside the booklet (assist/assembly/lego)."""
    from waldo.assist.assembly.lego.output import write_lego
    from waldo.assist.assembly.plan import pick_configuration
    from waldo.assist.assembly.ports import assign_ports
    config = pick_configuration(rigmap, args.configuration)
    prop, lib = lego_design(rigmap, args.configuration, armature, args.scale)
    try:
        res = write_lego(prop, out, name=config["name"], ports=assign_ports(rigmap), lib=lib)
    except OSError as e:
        raise UserError(f"cannot write into {out}: {e}") from None
    extra = f", {res['ms_per_image']:.0f} ms per picture" if res["ms_per_image"] is not None else ""
    bar.say(f"the prop in LEGO parts: {len(prop.pieces)} parts in {len(prop.blocks)} steps -> {out}/prop.mpd, "
            f"{out}/parts.xml (BrickLink), {out}/lego.html{extra}", sys.stdout)
    if res["note"]:
        bar.say(f"waldo: no LEGO pictures: {res['note']}", sys.stdout)
    for n in prop.notes:
        bar.say(f"  note: {n}", sys.stdout)


def _inventory(args):
    from waldo.capture.ev3 import wire
    from waldo.capture.ev3.transport import BrickLost
    from waldo.assist.commands.ev3 import _open
    client = _open(args)
    try:
        return client.inventory()
    except (BrickLost, OSError, TimeoutError, wire.ReplyError) as e:
        raise UserError(f"the brick did not answer ({e})") from None
    finally:
        client.close()


def _poses(args, plan):
    """{brick id: T_cam_brick} from the frame in which most bricks are tracked."""
    from waldo.capture.tags import PropTracker, load_layout
    from waldo.capture.tags.layout import LayoutError
    from waldo.assist.registration.inputs import FramesError, read_frames
    frames_path = Path(args.frames)
    lpath = Path(args.layout) if args.layout else (frames_path if frames_path.is_dir() else frames_path.parent) / "layout.json"
    try:
        layout = load_layout(lpath)
        frames, _ = read_frames(frames_path, args.max_frames)
    except (LayoutError, FramesError) as e:
        raise UserError(str(e)) from None
    missing = [s["brick"] for s in plan["steps"] if s.get("brick") and s["brick"] not in layout]
    if missing:
        print(f"note: the tag layout has no brick {', '.join(missing)}; those cannot be seen")
    # at arm's length a tag's depth pins its tilt better than its corners do: depth refines the rotation too
    # (docs/assembly.md, Checks; tests/test_assembly_render.py measures both ways)
    tracker, best = PropTracker(layout, fuse_depth="rotate"), {}
    for fr in frames:
        got = {b: r.T_cam_brick for b, r in tracker.track(fr).items() if r.status == "tracked"}
        if len(got) > len(best):
            best = got
    return best


def _check(args, plan) -> int:
    from waldo.assist.assembly.verify import check_pose, check_ports
    n = len(plan["steps"]) if args.step is None else args.step
    if not 1 <= n <= len(plan["steps"]):
        raise UserError(f"--step must be from 1 to {len(plan['steps'])}")
    if args.no_ports and not args.frames:
        raise UserError("--no-ports leaves nothing to check: give --frames as well")
    report = None if args.no_ports else check_ports(plan, _inventory(args), n)
    poses = _poses(args, plan) if args.frames else None
    bad = 0
    for i in range(1, n + 1):
        step = plan["steps"][i - 1]
        problems = list(report.steps[i - 1].problems) if report else []
        if poses is not None:
            problems += check_pose(plan, i, poses, args.max_deg, args.max_mm).problems
        what = (f"{step['element']} on port {step['port']}" if step.get("port") else str(step.get("brick")))
        print(f"step {i:2d}  {what:24s} " + ("OK" if not problems else "FIX " + problems[0]))
        for p in problems[1:]:
            print(f"{'':34s}FIX {p}")
        bad += len(problems)
    for p in (report.problems if report else []):
        print(f"{'':9s}{'other ports':24s} FIX {p}")
        bad += 1
    for note in (report.notes if report else []):
        print(f"{'':9s}{'other ports':24s} note: {note}")
    if bad:
        print(f"waldo: the prop is not as planned: {bad} thing{'s' if bad > 1 else ''} to fix", file=sys.stderr)
        return 2
    print(f"the prop is built as planned ({n} step{'s' if n > 1 else ''} checked)")
    return 0
