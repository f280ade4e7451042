"""``waldo assist``: the assistant view, one live page for assembly, rest-pose alignment and posing.

    waldo assist RIGMAP.json [--configuration NAME] [--camera openni|FILE.oni|FRAMES_DIR|scene:SCENE.json]
                 [--layout layout.json] [--brick usb|wifi|bt|ADDRESS|sim] [--blender HOST:PORT] [--no-browser]

serves the page on 127.0.0.1 (a free port) and prints its one-time link (docs/assistant.md).
"""
from __future__ import annotations

import json
import os
import sys
import time
from pathlib import Path

from waldo.assist.errors import UserError
from waldo.assist.speech import DEFAULT_ENGINE, ENGINES
from waldo.assist.outputs import add_output, port_number


def register(sub):
    p = sub.add_parser("assist", help="the assistant view: live page for assembly, rest-pose alignment and posing",
                       description="Serve the assistant page on 127.0.0.1 with a one-time link (docs/assistant.md).")
    p.add_argument("rigmap", help="the rig map")
    p.add_argument("--configuration", default=None, help="configuration (name or voice phrase); default the first")
    p.add_argument("--camera", default=None, help="openni[:URI], FILE.oni, FRAMES_DIR or scene:SCENE.json "
                                                   "(none: the side-by-side view)")
    p.add_argument("--layout", default=None, help="tag layout (waldo-tag-layout) of the prop; default the scene's "
                                                   "or FRAMES_DIR/layout.json")
    p.add_argument("--lego", action="store_true", help="the prop is the LEGO one 'waldo assemble' designs: the "
                                                        "ghost shows each step's real parts (needs the LDraw library)")
    p.add_argument("--armature", default=None, help="with --lego: the character, as given to 'waldo assemble'")
    p.add_argument("--scale", type=float, default=0.15, help="with --lego --armature: prop metres per armature "
                                                             "unit, as given to 'waldo assemble' (0.15)")
    p.add_argument("--brick", default=None, help="usb, wifi[:HOST], wifi:HOST:PORT:SERIAL, bt:MAC or sim "
                                                 "(a simulated brick with the plan's devices plugged in)")
    p.add_argument("--blender", default=None, metavar="HOST:PORT",
                   help="link to Blender's live link (token: --blender-token or WALDO_TOKEN)")
    p.add_argument("--blender-token", default=None, help=argparse_suppress())
    add_output(p, "--take", default=None, help="record the brick's readings to this take file while the page runs "
                                                "(kept as .bak if there; flushed per record)")
    p.add_argument("--voice", action="store_true", help="obey voice commands from the microphone ('next frame' / "
                                                         "'previous frame' step the assembly, 'register', "
                                                         "configuration phrases)")
    p.add_argument("--voice-engine", default=DEFAULT_ENGINE, choices=ENGINES,
                   help="speech recogniser for --voice (default moonshine; pocketsphinx a third of the CPU)")
    p.add_argument("--host", default="127.0.0.1", help="address to serve on (default 127.0.0.1)")
    p.add_argument("--port", type=port_number, default=0, help="port (default: a free one)")
    p.add_argument("--no-browser", action="store_true", help="do not open the page in a browser")
    p.add_argument("--duration", type=float, default=None, help="stop after this many seconds")
    p.set_defaults(func=run)


def argparse_suppress():
    import argparse
    return argparse.SUPPRESS


def _camera(spec, layout_path):
    """(CameraFeed factory, tag layout dict) for ``--camera``."""
    from waldo.capture.tags import layout_from_dict
    from waldo.capture.tags.layout import load_layout
    if spec.startswith("scene:"):
        from waldo.render.layout import layout_dict
        from waldo.render.scene import load_scene

        from waldo.assist.assistant.scenes import SceneCamera
        path = spec[len("scene:"):]
        sc = load_scene(path)                       # a missing or bad scene: its one-line error
        doc = json.loads(Path(path).read_text(encoding="utf-8"))
        layout = load_layout(layout_path) if layout_path else layout_from_dict(layout_dict(sc))
        cam = SceneCamera(doc)
        return (lambda: cam), layout
    from waldo.assist.commands.body import open_camera
    if layout_path is None and Path(spec).is_dir() and (Path(spec) / "layout.json").is_file():
        layout_path = str(Path(spec) / "layout.json")
    layout = load_layout(layout_path) if layout_path else None
    open_camera(spec).close()                       # a bad device or file: one clear error now
    return (lambda: open_camera(spec)), layout


def _brick(spec, plan, take=None):
    from waldo.capture.ev3.connect import open_brick
    from waldo.assist.assistant.devices import BrickFeed
    if spec == "sim":
        from waldo.capture.ev3.sim.brick import SimBrick
        from waldo.capture.ev3.sim.server import SimServer
        ports = {p: v["type"] for p, v in plan["ports"].items() if v}
        brick = SimBrick(ports=ports)
        server = SimServer(brick, beacon_port=None).start()
        addr = f"wifi:127.0.0.1:{server.port}:{brick.serial}"
        return BrickFeed(lambda: open_brick(addr), take=take), server
    return BrickFeed(lambda: open_brick(spec), take=take), None


def _lego(args, doc):
    """``(LegoProp, Library)`` for ``--lego``: the booklet's own design (:func:`assemble.lego_design`)."""
    from waldo.assist.commands.assemble import lego_design
    armature = None
    if args.armature:
        from waldo.mapping.armature import load_armature
        armature = load_armature(args.armature)
    if not args.scale > 0:
        raise UserError("--scale must be a positive number")
    prop, lib = lego_design(doc, args.configuration, armature, args.scale)
    if lib is None:
        raise UserError("--lego needs the LDraw part library to draw the parts (make ldraw; docs/ldraw.md)")
    return prop, lib


def run(args) -> int:
    from waldo.assist.assembly import make_plan
    from waldo.assist.assistant.devices import CameraFeed
    from waldo.assist.assistant.engine import Assistant
    from waldo.assist.assistant.link import BlenderLink
    from waldo.assist.assistant.runner import Running
    from waldo.capture.tags import PropTracker
    from waldo.mapping.rigmap import load_rigmap

    doc = load_rigmap(args.rigmap)
    plan = make_plan(doc, args.configuration)
    feed, tracker, hip = None, None, None
    if args.camera:
        from waldo.capture.tags.layout import LayoutError
        from waldo.render.scene import SceneError
        try:
            opener, layout = _camera(args.camera, args.layout)
        except (SceneError, LayoutError) as e:
            raise UserError(str(e)) from None
        if layout is None:
            raise UserError("the camera needs the prop's tag layout: pass --layout layout.json")
        tracker = PropTracker(layout)
        feed = CameraFeed(opener).start()
        from waldo.capture.body import HipTracker
        hip = HipTracker()
    brick, sim = _brick(args.brick, plan, args.take) if args.brick else (None, None)
    if brick is not None:
        brick.start()
    link = None
    if args.blender:
        host, _, port = args.blender.rpartition(":")
        token = args.blender_token or os.environ.get("WALDO_TOKEN", "")
        if not port.isdigit() or not 0 < int(port) <= 65535:
            raise UserError(f"--blender {args.blender}: write HOST:PORT with a port from 1 to 65535")
        if not token:
            raise UserError("--blender HOST:PORT needs the live link's token (WALDO_TOKEN or --blender-token)")
        link = BlenderLink(doc, token, host or "127.0.0.1", int(port), args.configuration).start()
    lego, lib = _lego(args, doc) if args.lego else (None, None)
    if lib is None:
        try:
            from waldo.render.ldraw import Library
            lib = Library()
        except Exception:                            # noqa: BLE001 - no LDraw library: box outlines
            lib = None

    voice = None
    if args.voice:
        from waldo.assist.speech.grammar import build_grammar
        from waldo.assist.speech.voice import from_microphone
        voice = from_microphone(build_grammar(doc), args.voice_engine)

    def make(publish):
        return Assistant(plan, publish, camera=feed, brick=brick, tracker=tracker, lib=lib, link=link, voice=voice,
                         hip=hip, lego=lego)
    try:
        run_ = Running(make, host=args.host, port=args.port).start()
    except OSError as e:
        raise UserError(f"cannot serve on {args.host}:{args.port} ({e.strerror or e})") from None
    print(f"waldo assist: open {run_.url}", flush=True)
    if not args.no_browser:
        import webbrowser
        webbrowser.open(run_.url)
    try:
        t0 = time.monotonic()
        while args.duration is None or time.monotonic() - t0 < args.duration:
            time.sleep(0.2)
    except KeyboardInterrupt:
        print("waldo: stopped", file=sys.stderr)
    finally:
        run_.stop()
        for x in (feed, brick, link, voice):
            if x is not None:
                x.stop()
        if sim is not None:
            sim.stop()
    return 0
