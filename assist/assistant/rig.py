"""An assistant on a rendered scene and a simulated brick, in a child process: test and demo equipment.

:class:`AssistantRig` starts the whole assistant (server, session, a :class:`.scenes.SceneCamera` on the
plan's prop, a :class:`capture.ev3.sim.SimBrick` served over its real Wi-Fi protocol) in a spawned
process (so that its one GL thread owns the process's EGL context, :mod:`.glthread`), and drives it:
``show`` (what the camera sees: the bricks of steps 1..k, joint angles), ``plug`` (a device into a port
of the simulated brick), ``camera``/``brick``/``blender`` faults, ``state``.  Each call returns the child's
answer.  With ``blender=True`` (and a ``rigmap``) Blender is stood in for by the live link's own server
(:class:`blender.livelink.server.LiveLinkServer`, the real protocol, without bpy), ticked in a thread.
"""
from __future__ import annotations

import multiprocessing as mp


def _child(conn, plan, rigmap, options):
    import os
    import time
    if options.get("cpus"):                  # before any thread starts: every thread inherits it
        os.sched_setaffinity(0, set(options["cpus"]))
    from waldo.capture.ev3 import wifi
    from waldo.capture.ev3.client import Client
    from waldo.capture.ev3.sim.brick import SimBrick
    from waldo.capture.ev3.sim.devices import SimMotor, SimSensor, type_id_of
    from waldo.capture.ev3.sim.script import StaticScript
    from waldo.capture.ev3.sim.server import SimServer
    from waldo.capture.tags import PropTracker

    from .devices import BrickFeed, CameraFeed
    from .engine import Assistant
    from .runner import Running
    from .scenes import BuildScenes, SceneCamera

    try:
        from waldo.render.ldraw import Library
        lib = Library()
    except Exception:                    # noqa: BLE001 - no LDraw library: the box outline instead
        lib = None
    lego = None
    if options.get("lego"):              # the LEGO prop, its links tracked by its own layout
        from waldo.assist.assembly.lego import design_prop
        from .scenes import LegoScenes
        lego = design_prop(options["lego"]["config"], parents=options["lego"]["parents"])
        bs = LegoScenes(lego, plan, lib, noise=options.get("noise", True))
    else:
        bs = BuildScenes(plan, noise=options.get("noise", True))
    cam = SceneCamera(bs.doc(built=bs.built_upto(options.get("built", 1))), fps=options.get("fps", 30.0))
    script = StaticScript()
    brick = SimBrick(ports={}, script=script)
    sim = SimServer(brick, beacon_port=None).start()
    port = sim.port
    feed = CameraFeed(lambda: cam).start() if options.get("camera", True) else None
    blender = _Blender(options["blender_token"]) if options.get("blender") else None
    link = None
    if blender is not None:
        from .link import BlenderLink
        link = BlenderLink(rigmap, blender.token, port=blender.port).start()
    bfeed = BrickFeed(lambda: Client(wifi.connect("127.0.0.1", port, brick.serial)), take=options.get("take")).start()

    def make(publish):
        return Assistant(plan, publish, camera=feed, brick=bfeed,
                         tracker=PropTracker(bs.layout()) if feed is not None else None, lib=lib, link=link, lego=lego,
                         **options.get("session", {}))
    run = Running(make).start()
    conn.send({"url": run.url, "origin": run.server.origin, "token": run.server.token})
    while True:
        cmd, args = conn.recv()
        try:
            if cmd == "stop":
                break
            if cmd == "show":
                built = None if args.get("upto") is None else bs.built_upto(args["upto"])
                cam.show(bs.doc(built=built, angles=args.get("angles")))
                out = {"truth": cam.truth, "K": cam.K.tolist(), "color": cam._frame[0]}
            elif cmd == "plug":
                for p, kind in args.items():
                    tid = type_id_of(kind)
                    brick.ports[p] = SimMotor(tid) if kind in ("large", "medium") else SimSensor(tid)
                out = sorted(brick.ports)
            elif cmd == "set":
                for p, v in args.items():
                    script.set(p, v)
                out = True
            elif cmd == "camera":
                if args.get("end"):
                    cam.end()
                else:
                    cam.unplug() if args["plugged"] is False else cam.replug()
                out = True
            elif cmd == "blender":
                blender.stop() if args["on"] is False else blender.start()
                out = {"applied": [m.get("name") or m.get("type") for m in blender.applied]}
            elif cmd == "brick":
                sim.stop() if args["on"] is False else sim.start()
                out = True
            elif cmd == "state":
                s = run.session
                out = {"state": s.last_state, "step": s.step, "stage": s.stage, "refused": dict(run.server.refused),
                       "clients": len(run.server.clients),
                       "queued": [q.pending_bytes() for q in run.server.clients],
                       "dropped": [q.dropped for q in run.server.clients], "stats": dict(s.stats),
                       "cpu_s": time.process_time(),
                       "tracking": None if s.tracking is None else
                       {"cpu_s": s.tracking.cpu_s, "results": getattr(s.tracking.latest(), "seq", 0)}}
            elif cmd == "latency":
                s = run.session
                out = {"sent": dict(s.sent), "shown": dict(s.shown)}
            elif cmd == "say":                   # a phrase as the recogniser would report it
                from waldo.assist.speech.grammar import build_grammar
                run.session.obey(build_grammar(rigmap).commands[args["phrase"]])
                out = True
            elif cmd == "action":
                run.session.action(args["name"], args.get("args"))
                out = True
            else:
                out = {"error": f"unknown command {cmd}"}
        except Exception as e:           # noqa: BLE001 - reported to the driving test
            out = {"error": repr(e)}
        conn.send(out)
    run.stop()
    if link is not None:
        link.stop()
    if blender is not None:
        blender.stop()
    bfeed.stop()
    if feed is not None:
        feed.stop()
    sim.stop()
    conn.send("stopped")


class _Blender:
    """Blender's end of the live link: its server on a fixed port, messages recorded; :meth:`stop` is
    Blender closed (every connection dropped, nothing listening), :meth:`start` Blender back."""

    def __init__(self, token):
        import collections
        self.token, self.port, self.server, self._tick = token, 0, None, None
        self.applied = collections.deque(maxlen=64)
        self.start()

    def start(self):
        import threading
        from waldo.blender.livelink.server import LiveLinkServer
        if self.server is not None:
            return
        self.server = LiveLinkServer(self.token, self.applied.append, port=self.port)
        self.port = self.server.start()[1]
        self._tick = threading.Thread(target=self._ticking, args=(self.server,), daemon=True)
        self._tick.start()

    def _ticking(self, server):
        import time
        while server.running:
            time.sleep(server.tick() or 0.01)

    def stop(self):
        s, self.server = self.server, None
        if s is not None:
            s.stop()
            self._tick.join(2)


class AssistantRig:
    """Drive an assistant in a child process (see the module docstring)."""

    def __init__(self, plan, rigmap=None, **options):
        ctx = mp.get_context("spawn")
        self.conn, child = ctx.Pipe()
        self.proc = ctx.Process(target=_child, args=(child, plan, rigmap, options), daemon=True)
        self.proc.start()
        if not self.conn.poll(120):
            self.proc.kill()
            raise RuntimeError("the assistant did not start")
        info = self.conn.recv()
        self.url, self.origin, self.token = info["url"], info["origin"], info["token"]

    def call(self, cmd, timeout=60, **args):
        self.conn.send((cmd, args))
        if not self.conn.poll(timeout):
            raise TimeoutError(f"the assistant did not answer {cmd!r}")
        out = self.conn.recv()
        if isinstance(out, dict) and "error" in out:
            raise RuntimeError(out["error"])
        return out

    def close(self):
        if self.proc.is_alive():
            try:
                self.call("stop", timeout=15)
                self.conn.recv() if self.conn.poll(10) else None
            except (OSError, EOFError, TimeoutError, RuntimeError):
                pass
            self.proc.join(10)
            if self.proc.is_alive():
                self.proc.kill()

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()
