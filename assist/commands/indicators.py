"""``waldo indicators FILE.blend --object NAME --target NAME``: pose distance, amount of work (paper §5.3).

Prints D (eq. 8) and its position and rotation terms at each frame; with
``--log`` also the amount of work W (eq. 10) and the first time D reached the
notice threshold, from a pose-distance log (``t_s,D_percent`` CSV, written by
:class:`blender.indicators.PoseDistanceLogger`) — or, when that file does not
exist yet, from the frames themselves (t = (frame − first frame)/fps), written to it.
``--png`` draws the curve (Fig. 10).  Definitions: docs/indicators.md.
"""
from __future__ import annotations

import json
import re
from pathlib import Path

from waldo.assist.errors import UserError
from waldo.assist.outputs import add_output
from waldo.blender import files
from waldo.mapping import indicators as ind
from waldo.mapping.outfile import write_text_atomic

_FRAMES = re.compile(r"^(-?\d+)(?:-(-?\d+))?$")


def parse_frames(text):
    """``"1,24,30-40"`` → ``[1, 24, 30, ..., 40]`` (whole frames, order kept, duplicates dropped)."""
    out = []
    for part in (p.strip() for p in text.split(",")):
        m = _FRAMES.match(part)
        if not m or (m[2] is not None and int(m[2]) < int(m[1])):
            raise UserError(f"--frames: {part!r} is not a frame or a range like 30-40")
        out.extend(range(int(m[1]), int(m[2] if m[2] is not None else m[1]) + 1))
    return list(dict.fromkeys(out))


def _read_log(path):
    try:
        text = Path(path).read_text(encoding="utf-8", errors="replace")
    except OSError as e:
        raise UserError(f"{path}: cannot read it ({e.strerror or e})") from None
    return ind.parse_log(text, str(path))


def _fmt(v):
    return "dropped" if v is None else f"{v:7.2f}"


def _print_table(character, target, results):
    print(f"pose distance of {character} against {target} (percent; dropped = normaliser 0)")
    print(f"{'frame':>6}  {'D':>7}  {'position':>8}  {'rotation':>8}  {'Σδ (m)':>9}  {'Σθ (°)':>9}")
    for f, pd in results:
        print(f"{f:>6}  {pd.D:7.2f}  {_fmt(pd.position):>8}  {_fmt(pd.rotation):>8}  "
              f"{pd.delta.sum():9.4f}  {pd.theta.sum():9.2f}")


def cmd_indicators(args):
    if args.threshold < 0:
        raise UserError("--threshold must be a percentage of 0 or more")
    if args.png and Path(args.png).suffix.lower() != ".png":
        raise UserError(f"--png {args.png}: the picture's name must end in .png")
    if args.object == args.target:
        raise UserError("--object and --target name the same object; compare two armatures")
    frames = parse_frames(args.frames) if args.frames else None
    log = _read_log(args.log) if args.log and Path(args.log).exists() else None
    files.open_blend(args.blend)
    from waldo.blender import indicators as bind
    char, target = files.armature_object(args.object), files.armature_object(args.target)
    results = bind.evaluate(char, target, frames, args.rest_frame, args.bones, args.angle, args.space)
    fps = bind.scene_fps()
    doc = {"blend": str(args.blend), "object": char.name, "target": target.name, "angle": args.angle,
           "space": args.space, "rest_frame": args.rest_frame, "fps": fps,
           "frames": [dict(frame=f, **pd.as_dict()) for f, pd in results]}
    if log is not None:
        times, dists, source = log[0], log[1], "log"
    else:
        f0 = results[0][0]
        times = [(f - f0) / fps for f, _ in results]
        dists = [pd.D for _, pd in results]
        source = "frames"
    notes = []
    if args.log and log is None:
        try:
            write_text_atomic(args.log, ind.format_log(zip(times, dists)))
        except OSError as e:
            raise UserError(f"--log {args.log}: cannot write it ({e.strerror or e})") from None
        notes.append(f"{args.log}: written from the {len(times)} frames (t = (frame − {results[0][0]})/{fps:g} s)")
    if args.log:
        T = ind.time_of_minimum(times, dists)
        doc["work"] = {"source": source, "log": str(args.log), "samples": len(times),
                       "T_s": T, "W_percent": ind.amount_of_work(times, dists, T),
                       "D_min_percent": float(min(dists)), "threshold_percent": args.threshold,
                       "notice_s": ind.notice_time(times, dists, args.threshold)}
    if args.png:
        from waldo.render.curves import draw_pose_distance
        T = doc.get("work", {}).get("T_s")
        try:
            draw_pose_distance(times, dists, args.png, args.threshold, T, f"{char.name} vs {target.name}")
        except OSError as e:
            raise UserError(f"--png {args.png}: cannot write it ({e.strerror or e})") from None
        notes.append(f"{args.png}: pose-distance curve ({source})")
        doc["png"] = str(args.png)
    if args.json:
        print(json.dumps(doc, indent=1, allow_nan=False))
        return 0
    _print_table(char.name, target.name, results)
    if "work" in doc:
        w = doc["work"]
        when = "never" if w["notice_s"] is None else f"at {w['notice_s']:.2f} s"
        print(f"amount of work W = {w['W_percent']:.2f} % over T = {w['T_s']:.2f} s (minimum D "
              f"{w['D_min_percent']:.2f} %, {w['samples']} samples from the {source}); "
              f"D ≤ {args.threshold:g} % {when}")
    for n in notes:
        print(n)
    return 0


def register(sub):
    p = sub.add_parser("indicators", help="pose distance D and amount of work W of a character against a "
                                          "target (paper §5.3)")
    p.add_argument("blend", metavar="FILE.blend")
    p.add_argument("--object", required=True, help="the posed character (armature object)")
    p.add_argument("--target", required=True, help="the reference pose (armature object, same bone names)")
    p.add_argument("--rest-frame", type=int, metavar="F",
                   help="frame of the initial pose (D = 100 %% there); default: the armature's rest pose")
    p.add_argument("--frames", metavar="1,24", help="frames to compare, e.g. 1,24 or 1-48 "
                                                    "(default: the character's keyed frames)")
    p.add_argument("--bones", metavar="PATTERNS", help="compare only these bones: comma-separated globs, "
                                                       "e.g. 'Leg*,Head'")
    p.add_argument("--angle", choices=ind.ANGLES, default="geodesic",
                   help="angular distance: geodesic (default) or euler (the original code's XYZ Euler norm)")
    p.add_argument("--space", choices=("world", "armature", "basis"), default="world",
                   help="where positions and rotations are compared (default: world)")
    add_output(p, "--log", kind="new-file", metavar="pose_log.csv",
               help="compute W and the notice time from this t,D log; if it does not exist, write it from the frames")
    p.add_argument("--threshold", type=float, default=ind.PAPER_NOTICE_PERCENT, metavar="PERCENT",
                   help="notice threshold (default 10, the paper's; the original code used 20)")
    add_output(p, "--png", metavar="curve.png", help="draw the pose-distance curve (D %% against time)")
    p.add_argument("--json", action="store_true", help="print the results as JSON")
    p.set_defaults(func=cmd_indicators)
