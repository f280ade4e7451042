"""``waldo body watch``: the animator's skeleton (or hip) from a depth camera, frame by frame (docs/body.md).

    waldo body watch (--oni FILE | --frames DIR | --device SPEC) [--hip] [--json] [--max-frames N]
                     [--stature M] [--tilt DEG --height M] [--background-frames N] [--no-smooth]

Each frame prints the hip centre in the user frame (x the person's right, y up
from the floor, z away from the camera; metres), the head, hands and feet, the
body's confidence and the processing rate (``--hip``: the hip tracker alone,
with the camera-frame hip); ``--json`` prints one JSON object per frame (the 20
joints with their confidence and every ``kinect.*`` reading) and a final
``{"summary": ...}``.
"""
from __future__ import annotations

import json
import statistics
import time
from pathlib import Path

from waldo.assist.errors import UserError

_SPECS = ("dummy", "openni", "openni:", "oni:", "onipy:", "pattern")


def register(subparsers):
    p = subparsers.add_parser("body", help="track the animator's skeleton (or hip) with the depth camera")
    sub = p.add_subparsers(dest="body_command", metavar="ACTION")
    w = sub.add_parser("watch", help="print the skeleton (or the hip) of every frame and the rate")
    src = w.add_mutually_exclusive_group(required=True)
    src.add_argument("--oni", metavar="FILE", help=".oni recording (Waldo's reader; --openni: libOpenNI2)")
    src.add_argument("--frames", metavar="DIR", help="folder of depth_<k>.png (+ color_<k>.png, truth.json)")
    src.add_argument("--device", metavar="SPEC", help="OpenNI2 device: openni, openni:URI, dummy, or a URI")
    w.add_argument("--openni", action="store_true", help="play --oni through libOpenNI2")
    w.add_argument("--json", action="store_true", help="print JSON lines")
    w.add_argument("--hip", action="store_true", help="track the hip only (the NUI hip element; faster)")
    w.add_argument("--max-frames", type=int, default=None, help="stop after N frames (default: the whole "
                   "recording; a live device runs until Ctrl-C)")
    w.add_argument("--stature", type=float, default=None, help="the person's height in metres (default: measured)")
    w.add_argument("--tilt", type=float, default=None, help="camera pitch down in degrees (with --height: no floor fit)")
    w.add_argument("--height", type=float, default=None, help="camera height above the floor in metres (with --tilt)")
    w.add_argument("--background-frames", type=int, default=0,
                   help="the first N frames show the empty scene (background model)")
    w.add_argument("--stride", type=int, default=2, help="use every N-th pixel (default 2)")
    w.add_argument("--no-smooth", action="store_true", help="raw estimates (no One-Euro filter)")
    w.set_defaults(func=_watch)
    p.set_defaults(func=lambda args: (p.print_help(), 2)[1])


def open_camera(spec):
    """An RGB-D source from one word: an .oni file, a folder of depth frames, or an OpenNI2 device spec."""
    from waldo.capture.body.folder import FolderSource
    from waldo.capture.rgbd import open_source
    path = Path(spec)
    if path.suffix.lower() == ".oni" or path.is_file():
        if not path.is_file():
            raise UserError(f"no such recording: {path}")
        return open_source("onipy:" + str(path))
    if path.is_dir():
        return FolderSource(spec)
    return open_source(spec if spec.startswith(_SPECS) else "openni:" + spec)


def _open(args):
    from waldo.capture.body.folder import FolderSource
    from waldo.capture.rgbd import open_source
    if args.oni:
        path = Path(args.oni)
        if not path.is_file():
            raise UserError(f"no such recording: {path}")
        return open_source(("oni:" if args.openni else "onipy:") + str(path))
    if args.frames:
        return FolderSource(args.frames)
    spec = args.device
    return open_source(spec if spec.startswith(_SPECS) else "openni:" + spec)


def _tracker(args):
    from waldo.capture.body import Floor, HipTracker
    if (args.tilt is None) != (args.height is None):
        raise UserError("--tilt and --height go together (the camera's pitch in degrees and height in metres)")
    if args.stature is not None and not 0.5 <= args.stature <= 2.5:
        raise UserError(f"--stature must be a height in metres from 0.5 to 2.5, not {args.stature:g}")
    if args.height is not None and not 0.1 <= args.height <= 5.0:
        raise UserError(f"--height must be the camera's height in metres from 0.1 to 5, not {args.height:g}")
    if args.tilt is not None and not -60.0 <= args.tilt <= 60.0:
        raise UserError(f"--tilt must be a pitch in degrees from -60 to 60, not {args.tilt:g}")
    if not 1 <= args.stride <= 8:
        raise UserError("--stride must be from 1 to 8")
    if args.background_frames < 0 or (args.max_frames is not None and args.max_frames < 1):
        raise UserError("--background-frames must be 0 or more and --max-frames at least 1")
    floor = Floor.from_tilt(args.tilt, args.height) if args.tilt is not None else None
    if not getattr(args, "hip", True):
        from waldo.capture.body.tracker import SkeletonTracker
        return SkeletonTracker(stride=args.stride, stature_m=args.stature, floor=floor,
                               background_frames=args.background_frames, smooth=not args.no_smooth)
    return HipTracker(stride=args.stride, stature_m=args.stature, floor=floor,
                      background_frames=args.background_frames, smooth=not args.no_smooth)


def _skeleton_line(s, rate):
    e = s.estimate
    head = f"frame {e.index:5d}  t={s.frame_t:8.3f} s  "
    if e.status != "tracked":
        return head + f"lost ({e.reason})" + f"  {e.ms:5.1f} ms  {rate:5.1f} fps"
    parts = []
    for name in ("Head", "Hand.L", "Hand.R", "Foot.L", "Foot.R"):
        p = e.joint(name)
        parts.append(f"{name} ({p[0]:+.2f} {p[1]:+.2f} {p[2]:+.2f})")
    u = e.joint("Hip")
    return (head + f"hip x={u[0]:+.3f} y={u[1]:+.3f} z={u[2]:+.3f} m  " + "  ".join(parts)
            + f"  conf {e.body_confidence:.2f}  {e.ms:5.1f} ms  {rate:5.1f} fps")


def _line(s, rate):
    e = s.estimate
    head = f"frame {e.index:5d}  t={s.frame_t:8.3f} s  "
    if e.status != "tracked":
        return head + f"lost ({e.reason})" + f"  {e.ms:5.1f} ms  {rate:5.1f} fps"
    u, c = e.user, e.cam
    return (head + f"hip x={u[0]:+.3f} y={u[1]:+.3f} z={u[2]:+.3f} m  cam ({c[0]:+.3f}, {c[1]:+.3f}, {c[2]:+.3f})  "
            f"conf {e.confidence:.2f} {e.anchor:5s}  {e.ms:5.1f} ms  {rate:5.1f} fps")


def _watch(args) -> int:
    from waldo.capture.body.stream import HipStream, SkeletonStream
    from waldo.capture.rgbd.errors import OniFormatError, RGBDError
    tracker = _tracker(args)
    try:
        source = _open(args)
    except RGBDError as e:
        raise UserError(str(e)) from None
    stream = HipStream(source, tracker) if args.hip else SkeletonStream(source, tracker)
    line = _line if args.hip else _skeleton_line
    times, ms, damage = [], [], None
    try:
        for s in stream.records(max_frames=args.max_frames):
            now = time.perf_counter()
            times.append(now)
            ms.append(s.estimate.ms)
            recent = [t for t in times[-31:] if now - t <= 1.0]
            rate = (len(recent) - 1) / (recent[-1] - recent[0]) if len(recent) > 1 and recent[-1] > recent[0] else 0.0
            if args.json:
                d = s.estimate.as_dict()
                d.update(values=s.values, stale=s.stale, rate_fps=round(rate, 2))
                if not args.hip:
                    d["hip_user"] = ([s.values["hip.x"], s.values["hip.y"], s.values["hip.z"]]
                                     if s.estimate.status == "tracked" else None)
                print(json.dumps(d), flush=True)
            else:
                print(line(s, rate), flush=True)
    except KeyboardInterrupt:               # Ctrl-C ends a live watch: print the summary
        pass
    except OniFormatError as e:
        damage = e
    except RGBDError as e:
        raise UserError(str(e)) from None
    finally:
        stream.close()
    st = stream.stats
    span = times[-1] - times[0] if len(times) > 1 else 0.0
    summary = {"frames": st.frames, "tracked": st.tracked, "lost": st.lost,
               "median_ms": round(statistics.median(ms), 2) if ms else None,
               "rate_fps": round((len(times) - 1) / span, 2) if span > 0 else None,
               "stature_m": round(tracker.stature_m, 3), "floor": tracker.floor is not None}
    if args.json:
        print(json.dumps({"summary": summary}))
    else:
        print(f"{st.frames} frames: {st.tracked} tracked, {st.lost} lost; {summary['median_ms']} ms per frame "
              f"(median), {summary['rate_fps']} frames/s; stature {summary['stature_m']} m; "
              f"floor {'found' if summary['floor'] else 'not found'}")
    if damage is not None:
        raise UserError(str(damage))
    if st.frames == 0:
        raise UserError("the source gave no frames")
    return 0
