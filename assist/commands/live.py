"""``waldo live``: pose a running Blender from the EV3 prop, through the live link.

In Blender: install the extension (``waldo blender-addon``), load the same rig map in
the Waldo panel, set a token in the preferences and press *Start Live Link*.  Then::

    WALDO_TOKEN=secret waldo live rigmap.json [--registration registration.json | --register-now]

streams the bound elements' readings to Blender (which poses the bones through the
rig map), runs each touch press's command (a keyframe by default), and with
``--take`` also records the raw readings for ``waldo blender apply`` later.
"""
from __future__ import annotations

import os
import signal
import sys
import time

from waldo.assist.commands.ev3 import add_brick_arguments, add_stream_arguments, open_poller
from waldo.assist.errors import UserError
from waldo.assist.speech import DEFAULT_ENGINE, ENGINES
from waldo.assist.follow import add_follow_arguments, start_follow
from waldo.assist.outputs import add_output, port_number
from waldo.assist.live import LiveSession, SessionError
from waldo.assist.streams import BackgroundStream, paced
from waldo.blender.livelink.client import LiveLinkClient, LiveLinkError
from waldo.capture.ev3.stream import Sample, write_record
from waldo.capture.ev3.transport import BrickLost
from waldo.mapping.rigmap import load_rigmap

DEFAULT_BLENDER_PORT = 11000


def register(sub):
    p = sub.add_parser("live", help="pose a running Blender from the EV3 prop (live link)",
                       description="Stream the EV3 prop's readings to Blender's Waldo live link; touch presses "
                                   "run the rig map's commands (keyframe by default).")
    p.add_argument("rigmap", help="the rig map (the one loaded in Blender's Waldo panel)")
    p.add_argument("--token", default=None,
                   help="the live link's token (default: the WALDO_TOKEN environment variable)")
    p.add_argument("--blender-host", default="127.0.0.1", help="where Blender listens (default 127.0.0.1)")
    p.add_argument("--blender-port", type=port_number, default=DEFAULT_BLENDER_PORT,
                   help=f"the live link's port (default {DEFAULT_BLENDER_PORT})")
    p.add_argument("--configuration", default=None, help="configuration (name or voice phrase) to start in")
    reg = p.add_mutually_exclusive_group()
    reg.add_argument("--registration", default=None,
                     help="zero offsets from 'waldo register' (a waldo-registration file)")
    reg.add_argument("--register-now", action="store_true",
                     help="take the first reading as the rest pose (hold the prop in the rest pose)")
    p.add_argument("--camera", default=None, metavar="SOURCE",
                   help="also stream the hip (and, for a rig map that binds kinect.* joints, the whole "
                        "skeleton) from a depth camera: an OpenNI2 device (openni, openni:URI), "
                        "an .oni recording (played at its own pace) or a folder of depth frames")
    add_output(p, "--take", default=None, help="also record the readings to this take file (kept as .bak if there)")
    p.add_argument("--voice", action="store_true",
                   help="also obey voice commands from the microphone: configuration phrases, 'insert keyframe', "
                        "'next frame', ... (docs/speech.md)")
    p.add_argument("--voice-device", default=None, help="capture device for --voice (ALSA name, e.g. hw:1,0)")
    p.add_argument("--voice-engine", default=DEFAULT_ENGINE, choices=ENGINES,
                   help="speech recogniser for --voice (default moonshine, the more accurate; pocketsphinx a third "
                        "of the CPU, docs/speech.md)")
    add_follow_arguments(p)
    add_brick_arguments(p)
    add_stream_arguments(p, rate=60.0)
    p.set_defaults(func=run)


def _token(args):
    token = args.token if args.token is not None else os.environ.get("WALDO_TOKEN", "")
    if not token:
        raise UserError("no live-link token: pass --token or set WALDO_TOKEN to the token in Blender's "
                        "Waldo preferences")
    return token


def _connect(args, token):
    client = LiveLinkClient(token, host=args.blender_host, port=args.blender_port)
    try:
        client.connect()
    except OSError as e:
        raise UserError(f"no Blender live link at {args.blender_host}:{args.blender_port} ({e.strerror or e}): "
                        "in Blender open the Waldo panel, load the rig map and press Start Live Link") from None
    except LiveLinkError as e:
        raise UserError(f"Blender refused the live link: {e}") from None
    return client


def _offsets(args):
    if args.registration is None:
        return None
    from waldo.assist.registration.result import offsets_from_dict
    from waldo.mapping.jsonfile import load_json_file
    return load_json_file(args.registration, offsets_from_dict)


REGISTER_WAIT_S = 3.0       # --register-now waits this long for every stream's first reading


def _camera(args, poller, doc=None):
    """A started :class:`BackgroundStream` of hip samples (the skeleton's when the rig map binds a
    ``kinect.*`` element: NUI, TUI+NUI), or None without ``--camera``."""
    if args.camera is None:
        return None, []
    from waldo.assist.commands.body import open_camera
    from waldo.assist.live import bound_elements
    from waldo.capture.body import HipTracker
    from waldo.capture.body.stream import HipStream, SkeletonStream
    source = open_camera(args.camera)
    frames = paced(source) if not args.camera.startswith(("openni", "dummy")) else source
    nui = doc is not None and any(e.startswith("kinect.") for e in bound_elements(doc))
    hip = (SkeletonStream(frames, t0=poller.t0) if nui      # reads frames only; the source is closed below
           else HipStream(frames, HipTracker(), t0=poller.t0))
    return BackgroundStream(hip.records(args.duration), stop=hip.stop, close=source.close).start(), list(hip.elements)


def _voice(args, doc):
    """A started voice stream (:func:`assist.speech.voice.listen`) on the microphone, or None without ``--voice``."""
    if not args.voice:
        return None
    from waldo.assist.speech.grammar import build_grammar
    from waldo.assist.speech.voice import from_microphone
    return from_microphone(build_grammar(doc), args.voice_engine, args.voice_device)


def _obey(voice, session):
    """Send the voice commands recognised since the last call; False once the voice stream has ended."""
    from waldo.assist.speech.voice import describe
    ended = voice.done                       # read first: once done, this drain holds every utterance
    for u in voice.drain():
        try:
            session.on_voice(u.command)
            print(f"voice: {u.text!r} -> {describe(u.command)}", flush=True)
        except SessionError as e:
            print(f"waldo: voice command ignored: {e}", file=sys.stderr)
    if ended:
        if voice.error is not None:
            raise UserError(f"the voice input failed: {voice.error}")
        print("waldo: the microphone stopped; voice commands are off", file=sys.stderr)
    return not ended


def run(args) -> int:
    doc = load_rigmap(args.rigmap)
    token = _token(args)
    offsets = _offsets(args)
    voice = _voice(args, doc)
    try:
        poller = open_poller(args)
    except BaseException:
        if voice is not None:
            voice.stop()
        raise
    client = writer = camera = follow = None
    try:
        camera, cam_elements = _camera(args, poller, doc)
        ids = [e.id for e in list(poller.elements) + cam_elements]
        try:
            session = LiveSession(doc, None, ids, args.configuration)
        except SessionError as e:
            raise UserError(str(e)) from None
        for e in session.missing:
            print(f"waldo: {e} is bound in the rig map but not connected (its bones stay where they are)",
                  file=sys.stderr)
        client = session.client = _connect(args, token)
        try:
            session.start(offsets)
        except LiveLinkError as e:
            raise UserError(f"Blender refused the session's set-up: {e} (is the same rig map loaded in "
                            "Blender's Waldo panel?)") from None
        if args.take:
            from waldo.capture.take import TakeWriter
            try:
                writer = TakeWriter(args.take, [e.header() for e in list(poller.elements) + cam_elements],
                                    args.rate or None)
            except OSError as e:
                raise UserError(f"cannot write {args.take}: {e.strerror}") from None
            if writer.backup:
                print(f"waldo: kept the previous {args.take} as {writer.backup}", file=sys.stderr)
        print(f"live: {', '.join(session.send_ids)} -> Blender at {args.blender_host}:{args.blender_port}, "
              f"configuration {session.config['name']!r}" + (", registered" if offsets else ""), flush=True)
        follow = start_follow(args, poller, session, client)
        return _stream(args, poller, session, writer, camera, voice, follow)
    finally:
        if follow is not None:
            follow.close()
        if voice is not None:
            voice.stop()
        poller.close()
        if camera is not None:
            camera.stop()
        if writer is not None:
            writer.close()
        if client is not None:
            client.close()


def _stream(args, poller, session, writer, camera=None, voice=None, follow=None):
    stop = {"sig": None}

    def on_signal(signum, frame):
        stop["sig"] = signum
        poller.stop()
    old = signal.signal(signal.SIGTERM, on_signal) if _main_thread() else None
    need_register = args.register_now
    voice_on = voice is not None
    t0 = last_print = time.perf_counter()
    frames_at_print = 0

    def handle(rec):
        if writer is not None:
            write_record(writer, rec)
        if isinstance(rec, Sample):
            session.on_sample(rec)
        else:
            session.on_event(rec)
        if follow is not None:
            follow.step(rec)
    try:
        for rec in poller.records(args.duration):
            handle(rec)
            if camera is not None:
                for r in camera.drain():
                    handle(r)
                if camera.error is not None:
                    raise UserError(f"the depth camera failed: {camera.error}")
            if voice_on:
                voice_on = _obey(voice, session)
            if need_register and session.latest:
                waiting = session.unregistered()
                if not waiting or time.perf_counter() - t0 > REGISTER_WAIT_S:
                    session.register(session.latest)
                    need_register = False
                    print("live: registered the rest pose from the first readings"
                          + (f" (no reading yet of {', '.join(waiting)})" if waiting else ""), flush=True)
            for reason in session.collect_refusals():
                print(f"waldo: Blender refused a message: {reason}", file=sys.stderr)
            now = time.perf_counter()
            if now - last_print >= 1.0:
                rate = (session.stats.frames - frames_at_print) / (now - last_print)
                frames_at_print, last_print = session.stats.frames, now
                print(f"{now - t0:8.1f} s  {rate:6.1f} frames/s  {session.stats.presses} presses  "
                      f"configuration {session.config['name']!r}", flush=True)
    except KeyboardInterrupt:
        pass
    except BrickLost as e:
        raise UserError(f"{e}" + (f"; the take so far is saved in {writer.path}" if writer else "")) from None
    except (OSError, LiveLinkError) as e:
        raise UserError(f"the live link to Blender was lost ({e})"
                        + (f"; the take so far is saved in {writer.path}" if writer else "")) from None
    finally:
        if old is not None:
            signal.signal(signal.SIGTERM, old)
    st = session.stats
    print(f"sent {st.frames} frames, {st.commands} commands ({st.presses} presses), {st.stale} stale samples "
          f"skipped, {len(st.refused)} refused by Blender" + (f"; take written to {writer.path}" if writer else "")
          + (f"; {st.voice} voice commands" if voice is not None else ""))
    return 0


def _main_thread():
    import threading
    return threading.current_thread() is threading.main_thread()
