"""``waldo ev3 scan|ports|watch|record`` and ``waldo ev3-sim`` (the simulated brick)."""
from __future__ import annotations

import json
import signal
import sys
import time
from pathlib import Path

from waldo.assist.errors import UserError
from waldo.assist.outputs import add_output, port_number
from waldo.capture.ev3 import wifi
from waldo.capture.ev3.connect import open_brick
from waldo.capture.ev3.stream import Poller, Sample, write_record
from waldo.capture.ev3.transport import BrickLost, NoBrick
from waldo.capture.ev3 import wire

BRICK_HELP = ("auto (USB, then Wi-Fi; default), usb[:SERIAL], wifi[:HOST], wifi:HOST:PORT:SERIAL "
              "or bt:MAC")


def add_brick_arguments(q, brick=True):
    """--brick and the Wi-Fi discovery options (shared with ``waldo live``)."""
    if brick:
        q.add_argument("--brick", default="auto", help=BRICK_HELP)
    q.add_argument("--beacon-port", type=port_number, default=wifi.BEACON_PORT, help="UDP port of Wi-Fi beacons (3015)")
    q.add_argument("--listen", default="", help="address to hear beacons on (default: all; 127.0.0.1 for the simulator)")
    q.add_argument("--timeout", type=float, default=3.0, help="seconds to listen for Wi-Fi beacons (default 3)")


def add_stream_arguments(q, rate=100.0):
    """Sampling options of a stream (shared with ``waldo live``)."""
    q.add_argument("--rate", type=float, default=rate,
                   help=f"samples per second (0 = as fast as possible; default {rate:g})")
    q.add_argument("--duration", type=float, default=None, help="stop after this many seconds")
    q.add_argument("--mode", action="append", default=[], metavar="PORT=MODE",
                   help="sensor mode, e.g. 1=rate for a gyro in deg/s (repeatable)")
    q.add_argument("--give-up", type=float, default=5.0,
                   help="stop with an error after this many seconds without a reply (default 5)")


def register(sub):
    p = sub.add_parser("ev3", help="LEGO EV3 brick: find it, list its ports, watch or record its elements",
                       description="Talk to a LEGO EV3 brick with direct commands over USB, Wi-Fi or Bluetooth.")
    s = p.add_subparsers(dest="ev3_command", metavar="ACTION", parser_class=type(p))
    p.set_defaults(func=lambda a: (p.print_help(), 2)[1])

    common = add_brick_arguments

    q = s.add_parser("scan", help="find bricks on USB and Wi-Fi")
    common(q, brick=False)
    q.set_defaults(func=cmd_scan)

    q = s.add_parser("ports", help="what is plugged into every port")
    common(q)
    q.add_argument("--json", action="store_true", help="print JSON")
    q.set_defaults(func=cmd_ports)

    for name, fn, hlp in (("watch", cmd_watch, "print live element values and the sample rate"),
                          ("record", cmd_record, "record a take (waldo-take JSON Lines)")):
        q = s.add_parser(name, help=hlp)
        common(q)
        add_stream_arguments(q)
        if name == "record":
            add_output(q, "-o", "--output", required=True, help="take file to write (an existing one is kept as .bak)")
        q.set_defaults(func=fn)

    q = sub.add_parser("ev3-sim", help="run a simulated EV3 brick (test equipment) on this machine",
                       description="A loopback server that speaks the EV3 Wi-Fi protocol: beacon, unlock, "
                                   "direct commands. Connect with 'waldo ev3 watch --listen 127.0.0.1'.")
    q.add_argument("--host", default="127.0.0.1", help="address to listen on (default 127.0.0.1)")
    q.add_argument("--port", type=port_number, default=5555, help="TCP port (default 5555, as a real brick)")
    q.add_argument("--beacon-port", type=port_number, default=wifi.BEACON_PORT, help="UDP port beacons go to (3015)")
    q.add_argument("--devices", default=None,
                   help="PORT=TYPE list, e.g. A=large,B=medium,1=gyro,2=ultrasonic,3=infrared,4=touch (the default)")
    q.add_argument("--script", help="JSON frames [{\"t\": s, \"A\": deg, \"2\": m, ...}, ...] to play in a loop")
    q.add_argument("--replay", help="a waldo take to play back (element ids mapped to ports by its header)")
    q.add_argument("--latency-ms", type=float, default=6.0, help="reply round-trip time (default 6 ms)")
    q.add_argument("--jitter-ms", type=float, default=1.0, help="uniform jitter (default 1 ms)")
    q.add_argument("--drop", type=float, default=0.0, help="probability of a dropped reply")
    q.add_argument("--garble", type=float, default=0.0, help="probability of a malformed reply")
    q.add_argument("--disconnect", type=float, default=0.0, help="probability of dropping the connection")
    q.add_argument("--serial", default="0016535f1234", help="12 hex digits")
    q.add_argument("--name", default="WALDO", help="brick name (letters, digits, _)")
    q.add_argument("--duration", type=float, default=None, help="stop after this many seconds")
    q.set_defaults(func=cmd_sim)


# ---------------------------------------------------------------- helpers
def _connect_fn(args):
    def connect():
        return open_brick(args.brick, args.timeout, args.beacon_port, args.listen)
    return connect


def _open(args):
    try:
        return _connect_fn(args)()
    except NoBrick as e:
        raise UserError(str(e)) from None
    except (BrickLost, OSError, TimeoutError, wire.ReplyError) as e:
        raise UserError(f"the brick did not answer ({e})") from None


def _modes(args):
    out = {}
    for text in args.mode:
        port, sep, mode = text.partition("=")
        if not sep or port not in ("1", "2", "3", "4"):
            raise UserError(f"--mode {text!r}: write PORT=MODE with PORT 1-4, e.g. 1=rate")
        out[port] = mode
    return out


def open_poller(args):
    """Connect to the brick named by the parsed brick/stream options; a Poller ready to stream."""
    modes = _modes(args)
    connect = _connect_fn(args)
    first = _open(args)
    pending = [first]

    def reconnect():
        return pending.pop() if pending else connect()
    poller = Poller(reconnect, rate_hz=args.rate or None, modes=modes, give_up_after_s=args.give_up)
    try:
        poller.open()
    except ValueError as e:
        raise UserError(str(e)) from None
    except (BrickLost, OSError, TimeoutError, wire.ReplyError) as e:
        raise UserError(f"the brick did not answer ({e})") from None
    return poller


# ---------------------------------------------------------------- commands
def cmd_scan(args):
    from waldo.capture.ev3 import usb
    found = 0
    try:
        for serial, _ in usb.find():
            print(f"usb   {serial or '?'}")
            found += 1
    except usb.UsbPermission as e:
        raise UserError(str(e)) from None
    except (NoBrick, OSError, ImportError):
        pass
    try:
        beacons = wifi.discover(args.timeout, args.beacon_port, args.listen)
    except NoBrick as e:
        raise UserError(str(e)) from None
    for b in beacons:
        print(f"wifi  {b.serial}  {b.name}  {b.address}:{b.port}   --brick wifi:{b.address}:{b.port}:{b.serial}")
        found += 1
    if not found:
        raise UserError(f"no EV3 brick found on USB or Wi-Fi (listened {args.timeout:g} s on UDP {args.beacon_port})")
    return 0


def cmd_ports(args):
    from waldo.capture.ev3.stream import elements_for
    client = _open(args)
    try:
        inv = client.inventory()
    except (BrickLost, OSError, TimeoutError, wire.ReplyError) as e:
        raise UserError(f"the brick did not answer ({e})") from None
    finally:
        client.close()
    ids = {e.port: e.id for e in elements_for(inv)}
    if args.json:
        print(json.dumps([{"port": i.port, "type_id": i.type_id, "mode": i.mode, "device": i.label,
                           "element": ids.get(i.port)} for i in inv], indent=1))
        return 0
    print(f"{client.name}")
    for i in inv:
        print(f"  {i.port}  {i.label:<24} type {i.type_id:>3} mode {i.mode}  {ids.get(i.port) or ''}")
    return 0


def _run_stream(args, poller, writer=None):
    """Stream the poller's records: printed (watch) or written to ``writer`` with a progress bar (record).
    Returns 0; sets ``args.stopped_by`` to ``"Ctrl-C"`` when that ended it."""
    from waldo.mapping.progress import Progress
    stop = {"sig": None}

    def on_signal(signum, frame):
        stop["sig"] = signum
        poller.stop()
    old = signal.signal(signal.SIGTERM, on_signal)
    last_print, n_window, t_window = 0.0, 0, time.perf_counter()
    rate = 0.0
    bar = Progress("ev3 record", None, "samples") if writer is not None else None
    say = bar.say if bar is not None else (lambda m: print(m, file=sys.stderr, flush=True))
    args.stopped_by = None
    try:
        for rec in poller.records(args.duration):
            if writer is not None:
                write_record(writer, rec)
            if not isinstance(rec, Sample):
                if rec.kind == "device":          # a replugged port: say it, whatever we are doing
                    what = "left out (null)" if rec.state == "changed" else "recorded again"
                    say(f"waldo: {rec.device}: its readings are {what}")
                elif writer is None:
                    print(f"{rec.t:9.3f}  {rec.element} {rec.state}")
                continue
            if bar is not None:
                bar.update()
                continue
            n_window += 1
            now = time.perf_counter()
            if now - t_window >= 1.0:
                rate, n_window, t_window = n_window / (now - t_window), 0, now
            if now - last_print >= 0.1:
                last_print = now
                vals = "  ".join(f"{k}={_fmt(v)}" for k, v in rec.values.items())
                print(f"{rec.t:9.3f}  {rate:6.1f} Hz  {'STALE ' if rec.stale else ''}{vals}", flush=True)
    except KeyboardInterrupt:          # Ctrl-C is how a recording or a watch normally ends
        args.stopped_by = "Ctrl-C"
    except BrickLost as e:
        if bar is not None:
            bar.discard()
        raise UserError(f"{e}" + (f"; the take so far is saved in {writer.path}" if writer else "")) from None
    finally:
        signal.signal(signal.SIGTERM, old)
        poller.close()
        if writer is not None:
            writer.close()
        if bar is not None:
            bar.close()
    return 0


def _fmt(v):
    return "-" if v is None else f"{v:.3f}" if abs(v) < 10 else f"{v:.1f}"


def cmd_watch(args):
    return _run_stream(args, open_poller(args))


def cmd_record(args):
    from waldo.capture.take import TakeWriter
    poller = open_poller(args)
    try:
        Path(args.output).parent.mkdir(parents=True, exist_ok=True)
        writer = TakeWriter(args.output, [e.header() for e in poller.elements], args.rate or None)
    except OSError as e:
        poller.close()
        raise UserError(f"cannot write {args.output}: {e.strerror}") from None
    if writer.backup:
        print(f"waldo: kept the previous {args.output} as {writer.backup}", file=sys.stderr)
    rc = _run_stream(args, poller, writer)
    st = poller.stats
    rej, to = poller.totals()
    how = " (stopped by Ctrl-C; the take is complete up to there)" if args.stopped_by else ""
    print(f"recorded {writer.records} records to {args.output}: {st.good} good, {st.stale} stale, "
          f"{st.reconnects} reconnects, {sum(rej.values())} bad replies, {to} timeouts{how}")
    return rc


def _parse_devices(text):
    if text is None:
        return None
    out = {}
    for item in text.split(","):
        port, sep, kind = item.partition("=")
        if not sep:
            raise UserError(f"--devices {item!r}: write PORT=TYPE, e.g. A=large")
        out[port.strip().upper()] = kind.strip()
    return out


def _load_script(args, ports):
    from waldo.capture.ev3.sim import FrameScript, sine_script
    from waldo.capture.ev3.sim.brick import DEFAULT_PORTS
    from waldo.capture.ev3.sim.script import touch_ports
    step = touch_ports(ports or DEFAULT_PORTS)        # a press registers at its own time
    if args.script and args.replay:
        raise UserError("give --script or --replay, not both")
    if args.script:
        try:
            with open(args.script, encoding="utf-8") as f:
                frames = json.load(f)
            return FrameScript(frames, clock="time", loop=True, step=step)
        except (OSError, ValueError, TypeError) as e:
            raise UserError(f"cannot use script {args.script}: {e}") from None
    if args.replay:
        from waldo.capture.take import TakeError, read_take
        try:
            take = read_take(args.replay)
        except (OSError, TakeError) as e:
            raise UserError(f"cannot replay {args.replay}: {e}") from None
        port_of = {e["id"]: e.get("port") for e in take.elements}
        frames = [{"t": s["t"], **{port_of[k]: v for k, v in s["values"].items()
                                   if port_of.get(k) and v is not None}} for s in take.samples]
        if not frames:
            raise UserError(f"{args.replay} holds no samples")
        step |= {port_of[e["id"]] for e in take.elements if e.get("type") == "touch" and port_of.get(e["id"])}
        return FrameScript(frames, clock="time", loop=True, step=step)
    return sine_script(ports or DEFAULT_PORTS)


def cmd_sim(args):
    from waldo.capture.ev3.sim import FaultPlan, SimBrick, SimServer
    ports = _parse_devices(args.devices)
    try:
        faults = FaultPlan(args.latency_ms / 1000, args.jitter_ms / 1000, drop_rate=args.drop,
                           garble_rate=args.garble, disconnect_rate=args.disconnect)
        brick = SimBrick(ports, _load_script(args, ports), faults, serial=args.serial, name=args.name)
        server = SimServer(brick, host=args.host, port=args.port, beacon_port=args.beacon_port)
        server.start()
    except ValueError as e:
        raise UserError(str(e)) from None
    except OSError as e:
        raise UserError(f"cannot listen on {args.host}:{args.port}: {e.strerror}") from None
    print(f"simulated EV3 {args.serial} on {args.host}:{server.port}, beacons to UDP {args.beacon_port}; "
          f"connect with --brick wifi:{args.host}:{server.port}:{args.serial}", flush=True)
    done = {"stop": False}
    old = signal.signal(signal.SIGTERM, lambda *a: done.update(stop=True))
    try:
        end = None if args.duration is None else time.monotonic() + args.duration
        while not done["stop"] and (end is None or time.monotonic() < end):
            time.sleep(0.1)
    finally:
        signal.signal(signal.SIGTERM, old)
        server.stop()
    print(f"served {brick.commands} commands on {server.connections} connections")
    return 0
