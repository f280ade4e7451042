"""``waldo render scene SCENE.json -o frames/``: render a synthetic RGB-D test scene.

With ``--overlay`` the tag tracker runs on each frame and an annotated PNG
(``overlay_<k>.png``: detected tag outlines and brick axes) is written too.
"""
from __future__ import annotations

import sys
from pathlib import Path

from waldo.assist.errors import UserError
from waldo.assist.outputs import add_output


def register(subparsers):
    p = subparsers.add_parser("render", help="render synthetic test scenes (offscreen, no display)")
    sub = p.add_subparsers(dest="render_command", metavar="WHAT")
    s = sub.add_parser("scene", help="render a waldo-scene JSON into colour/depth PNGs + ground truth")
    s.add_argument("scene", help="scene file (waldo-scene v1, see docs/scenes.md)")
    add_output(s, "-o", "--out", kind="folder", required=True, help="output folder (created if missing)")
    s.add_argument("--frames", type=int, default=None, help="render only the first N frames")
    s.add_argument("--overlay", action="store_true", help="also track tags and write overlay_<k>.png")
    s.set_defaults(func=run_scene)
    p.set_defaults(func=lambda args: (p.print_help(), 2)[1])


def _frame_for_tracker(f, intr):
    from waldo.capture.rgbd.frames import Intrinsics, RGBDFrame
    return RGBDFrame(f.color, f.depth, f.timestamp, f.index,
                     Intrinsics(intr["fx"], intr["fy"], intr["cx"], intr["cy"], intr["width"], intr["height"]))


def run_scene(args) -> int:
    from waldo.render.scene import SceneError, load_scene
    try:
        scene = load_scene(args.scene)
    except SceneError as e:
        raise UserError(str(e)) from None
    if args.frames is not None and args.frames < 1:
        raise UserError("--frames must be at least 1")
    out = Path(args.out)
    from waldo.mapping.progress import Progress
    from waldo.render.output import RenderInterrupted, render_to_folder
    from waldo.render.renderer import SceneRenderer
    try:
        renderer = SceneRenderer(scene)
    except Exception as e:  # noqa: BLE001 - GL/EGL set-up or armature file problems
        from waldo.mapping.errors import MappingError
        if isinstance(e, MappingError):
            raise UserError(f"armature of {args.scene}: {e}") from None
        raise UserError(f"cannot start offscreen rendering (EGL): {e}") from None
    on_frame = _overlay_writer(scene) if args.overlay else None
    n = scene.frames if args.frames is None else min(args.frames, scene.frames)
    files = "color_*.png, depth_*.png, truth.json, layout.json" + (", overlay_*.png" if args.overlay else "")
    try:
        with Progress("render scene", total=n, unit="frames") as bar:
            render_to_folder(scene, renderer, out, frames=range(n), on_frame=on_frame, progress=bar)
    except RenderInterrupted as e:
        kept = (f"kept frames {e.kept[0]}-{e.kept[-1]} ({len(e.kept)} of {n}) with their {files} in {out}"
                if e.kept else f"kept nothing: {out} is as it was")
        print(f"waldo: render interrupted: {kept}", file=sys.stderr)
        return 130
    except OSError as e:
        raise UserError(f"cannot write into {out}: {e}") from None
    finally:
        renderer.close()
    print(f"rendered {n} frame(s) of {scene.name!r} into {out} ({1000 * bar.elapsed_s / n:.0f} ms/frame): {files}")
    return 0


def _overlay_writer(scene):
    from waldo.capture.tags import PropTracker, layout_from_dict
    from waldo.render.layout import layout_dict
    from waldo.render.output import write_png
    from waldo.render.overlay import draw_axes, draw_tags
    tracker = PropTracker(layout_from_dict(layout_dict(scene)))
    K = scene.K()

    def write(f, folder):
        fr = _frame_for_tracker(f, scene.intrinsics)
        dets = tracker.detector.detect(fr.color)
        res = tracker.track(fr, detections=dets)
        img = draw_tags(fr.color, {d.id: d.corners for d in dets})
        for bid, r in res.items():
            if r.status == "tracked":
                img = draw_axes(img, r.T_cam_brick, K, 0.03, bid)
        write_png(Path(folder) / f"overlay_{f.index:06d}.png", img)
    return write
