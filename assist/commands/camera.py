"""``waldo camera record`` / ``waldo camera play``: RGB-D takes as OpenNI2 .oni files."""
from __future__ import annotations

import functools
import itertools
import sys
from pathlib import Path

from waldo.assist.errors import UserError
from waldo.assist.outputs import add_output


def register(subparsers):
    p = subparsers.add_parser("camera", help="record and play RGB-D (.oni) takes")
    sub = p.add_subparsers(dest="camera_command", metavar="ACTION")
    r = sub.add_parser("record", help="record frames from a device or file to an .oni file")
    r.add_argument("--device", default="dummy",
                   help="dummy | openni[:URI] | oni:FILE (libOpenNI2 playback) | onipy:FILE (Waldo's reader)")
    add_output(r, "-o", "--output", required=True, help="output .oni file (an existing one is kept as .bak)")
    r.add_argument("--frames", type=int, default=None,
                   help="number of frames (default: all of a file; required for live devices)")
    r.add_argument("--fps", type=int, default=30, help="frame rate written into the file (default 30)")
    r.set_defaults(func=_guarded(_record))
    pl = sub.add_parser("play", help="play an .oni file: per-frame stats, or PNGs with --png")
    pl.add_argument("file", help=".oni file")
    add_output(pl, "--png", kind="folder", metavar="DIR", help="write depth_NNNNN.png (16-bit, mm) and color_NNNNN.png here")
    pl.add_argument("--openni", action="store_true", help="play through libOpenNI2 instead of Waldo's reader")
    pl.add_argument("--quiet", action="store_true", help="only print the summary line")
    pl.set_defaults(func=_guarded(_play))
    p.set_defaults(func=lambda args: (p.print_help(), 2)[1])


def _guarded(fn):
    """Turn RGB-D errors into UserError (one line, exit 2)."""
    @functools.wraps(fn)
    def run(args):
        from waldo.capture.rgbd.errors import RGBDError
        try:
            return fn(args)
        except RGBDError as e:
            raise UserError(str(e)) from None
    return run


def _record(args) -> int:
    from waldo.capture.rgbd import OniWriter, open_source
    from waldo.capture.rgbd.errors import OniFormatError
    from waldo.capture.rgbd.oni_format import PLAYER_MAX_FRAME_BYTES
    if args.frames is not None and args.frames < 1:
        raise UserError("--frames must be at least 1")
    live = args.device == "dummy" or args.device.startswith("openni")
    if live and args.frames is None:
        raise UserError("a live device needs --frames N")
    out = Path(args.output)
    if not 1 <= args.fps <= 1000:
        raise UserError(f"--fps must be 1 to 1000, not {args.fps}")
    from waldo.mapping.progress import Progress
    src = open_source(args.device)
    damage, interrupted = None, False
    try:
        k = src.intrinsics
        if k.width * k.height * 3 > PLAYER_MAX_FRAME_BYTES:
            raise UserError(f"the source's {k.width}x{k.height} frames are larger than an .oni recording "
                            "that libOpenNI2 plays can hold (1600x1200)")
        try:
            out.parent.mkdir(parents=True, exist_ok=True)
            w = OniWriter(out, k, fps=args.fps)
        except OSError as e:
            raise UserError(f"cannot write {out}: {e.strerror or e}") from None
        with w, Progress("camera record", args.frames, "frames") as bar:
            frames = iter(src) if args.frames is None else itertools.islice(src, args.frames)
            try:
                for fr in frames:
                    try:
                        w.write(fr)
                    except ValueError as e:      # a frame of another size, or a timestamp going back
                        raise OniFormatError(args.device, None, str(e)) from None
                    bar.update()
            except OniFormatError as e:
                damage = e.with_frames_before(w.frames)
                bar.discard()                    # the error line says what was written
            except KeyboardInterrupt:            # Ctrl-C ends a recording: the frames so far are a whole file
                interrupted = True
                bar.close(interrupted=True)
    finally:
        src.close()
    if w.backup:
        print(f"kept the previous {out.name} as {w.backup.name}")
    k = src.intrinsics
    print(f"wrote {w.frames} frames ({k.width}x{k.height}) to {out}")
    if interrupted:
        print(f"waldo: recording interrupted: kept the {w.frames} frames recorded in {out}", file=sys.stderr)
        return 130
    if damage is not None:
        raise UserError(f"{damage}; wrote those to {out}")
    if args.frames is not None and w.frames < args.frames:
        print(f"the source ended after {w.frames} of {args.frames} frames")
    return 0


def _stats_line(fr) -> str:
    import numpy as np
    d = fr.depth
    valid = d[d > 0]
    if valid.size:
        dv = f"min {int(valid.min())} median {int(np.median(valid))} max {int(valid.max())} mm"
    else:
        dv = "no valid depth"
    rgb = fr.color.reshape(-1, 3).mean(axis=0)
    return (f"frame {fr.index:5d}  t={fr.timestamp:.6f} s  depth valid {100.0 * valid.size / d.size:5.1f}%  {dv}  "
            f"colour mean {rgb[0]:.1f} {rgb[1]:.1f} {rgb[2]:.1f}")


def _write_pngs(folder: Path, fr) -> None:
    from waldo.render.output import write_png
    for name, img in ((f"depth_{fr.index:05d}.png", fr.depth), (f"color_{fr.index:05d}.png", fr.color)):
        try:
            write_png(folder / name, img)
        except OSError as e:
            raise UserError(f"cannot write {folder / name}: {e.strerror or e}") from None


def _play(args) -> int:
    from waldo.capture.rgbd import open_source
    from waldo.capture.rgbd.errors import OniFormatError
    path = Path(args.file)
    if not path.exists():
        raise UserError(f"no such recording: {path}")
    folder = None
    if args.png:
        folder = Path(args.png)
        folder.mkdir(parents=True, exist_ok=True)
    src = open_source(("oni:" if args.openni else "onipy:") + str(path))
    n, first_t, last_t = 0, None, None
    try:
        for fr in src:
            if not args.quiet:
                print(_stats_line(fr))
            if folder is not None:
                _write_pngs(folder, fr)
            n += 1
            first_t = fr.timestamp if first_t is None else first_t
            last_t = fr.timestamp
    except OniFormatError as e:
        sys.stdout.flush()
        raise UserError(str(e)) from None
    finally:
        src.close()
    k = src.intrinsics
    span = 0.0 if first_t is None else last_t - first_t
    print(f"{path}: {n} frames, {k.width}x{k.height}, {span:.3f} s" + (f", PNGs in {folder}" if folder else ""))
    return 0
