"""The prop follows Blender: frame change -> all motors at their targets, and the live stream's rate meanwhile.

The real Blender-side live-link server and follower in bpy (its ``tick`` run here, as Blender's timer would),
``waldo live`` in a thread, and the simulated brick (4 motors: 3 large, 1 medium, moving at the real motors'
rated speeds, docs/ev3.md) with a 6 +- 1 ms round trip (the Wi-Fi path).  Each repeat jumps between a rest
frame and a frame keyed 90° away on every motor's bone, at the default speed (300°/s), and prints:

* frame change -> every motor within 1° of its target (the simulated motors' true positions), against the
  physical least (90° at the speed each motor was given);
* the values frames Blender applied per second in the 0.5 s before the frame change and while the motors move
  (the live stream keeps its rate: the target is no drop beyond 10 %);
* Blender's link dropped mid-move -> every motor stopped (the brick's own clock; target 200 ms);
* a motor stalled (an obstacle in the simulated motor's way) -> stopped, 10 times through the same poller and
  motion controller ``waldo live`` uses at 60 Hz (target 200 ms).

Usage: ``.venv/bin/python bench/follow.py [--repeats 5]``
"""
from __future__ import annotations

import argparse
import contextlib
import io
import json
import math
import os
import statistics
import sys
import tempfile
import threading
import time

sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), ".."))

import bpy  # noqa: E402

from waldo.assist.cli import main  # noqa: E402
from waldo.blender import keyframes as kf  # noqa: E402
from waldo.blender.armature_io import build_armature  # noqa: E402
from waldo.blender.livelink import follow  # noqa: E402
from waldo.blender.livelink.apply import BlenderApplier  # noqa: E402
from waldo.blender.livelink.server import LiveLinkServer  # noqa: E402
from waldo.blender.posing import Poser  # noqa: E402
from waldo.blender.rigmap import rigmap_from_dict  # noqa: E402
from waldo.capture.ev3.motion import RATED_DEG_S  # noqa: E402
from waldo.capture.ev3.sim import FaultPlan, SimBrick, SimServer, StaticScript  # noqa: E402

ROOT = os.path.join(os.path.dirname(os.path.abspath(__file__)), "..")
BONES = {"large1": ("LowerArm", "A"), "large2": ("UpperArm", "B"), "large3": ("Head", "C"), "medium1": ("Base", "D")}
AXIS = {"LowerArm": "x", "UpperArm": "x", "Head": "x", "Base": "z"}
RIGMAP = {"format": "waldo-rigmap", "version": 1, "armature": "Lamp",
          "elements": [{"id": e, "type": e.rstrip("0123456789")} for e in BONES],
          "configurations": [{"name": "All", "phrase": "all", "bones": list(AXIS),
                              "rotation_orders": dict(AXIS),
                              "bindings": [{"element": e, "bone": b, "channel": "rot", "axis": AXIS[b], "slot": 0,
                                            "sign": 1, "scale": 1.0} for e, (b, _) in BONES.items()]}]}
TOKEN = "bench-follow-token-0123"


def setup():
    bpy.ops.wm.read_factory_settings(use_empty=True)
    with open(os.path.join(ROOT, "examples/lamp.json")) as f:
        obj = build_armature(json.load(f), "Lamp")
    sc = bpy.context.scene
    for frame, ang in ((1, 0.0), (10, 90.0)):
        sc.frame_set(frame)
        for bone, axis in AXIS.items():
            pb = obj.pose.bones[bone]
            pb.rotation_mode = "XYZ"
            pb.rotation_euler = [math.radians(ang) if a == axis else 0.0 for a in "xyz"]
        kf.insert_keyframe(obj, what="rotation", bones=list(AXIS), scene=sc)
    sc.frame_set(1)
    return obj


def run(repeats):
    obj = setup()
    server = LiveLinkServer(TOKEN, BlenderApplier(obj, Poser(obj, rigmap_from_dict(RIGMAP))), port=0)
    port = server.start()[1]
    follower = follow.attach(server)
    script = StaticScript({p: 0 for _, p in BONES.values()})
    brick = SimBrick({p: e.rstrip("0123456789") for e, (_, p) in BONES.items()}, script,
                     FaultPlan(latency_s=0.006, jitter_s=0.001))
    sim = SimServer(brick, port=0, beacon_port=None).start()
    with tempfile.TemporaryDirectory() as tmp:
        path = os.path.join(tmp, "rigmap.json")
        with open(path, "w") as f:
            json.dump(RIGMAP, f)
        seconds = 3.0 + 1.6 * repeats                 # from its first sample: the repeats, the drop, time to spare
        argv = ["live", path, "--token", TOKEN, "--blender-port", str(port), "--brick",
                f"wifi:127.0.0.1:{sim.port}:{brick.serial}", "--register-now", "--rate", "60",
                "--duration", str(seconds)]
        worker = threading.Thread(target=main, args=(argv,), daemon=True)
        worker.start()
        applied = []                      # (time, values frames applied so far)
        dropped = []
        results = []
        t0 = None                          # when the first values frame was applied (waldo live is streaming)
        try:
            frame, k = 1, 0
            while worker.is_alive():
                server.tick()
                now = time.monotonic()
                applied.append((now, server.stats["applied"]))
                if t0 is None and server.stats["applied"] > 1:
                    t0 = now
                if t0 is not None and k == repeats and now - t0 > 1.0 + 1.6 * k and not dropped:
                    bpy.context.scene.frame_set(10 if frame == 1 else 1)       # one more move, and Blender goes
                    time.sleep(0.1)
                    server.tick()
                    dropped.append(brick.clock())
                    server.stop()
                if t0 is not None and k < repeats and now - t0 > 1.0 + 1.6 * k:
                    frame = 10 if frame == 1 else 1
                    target = 90.0 if frame == 10 else 0.0
                    t_change = time.monotonic()
                    bpy.context.scene.frame_set(frame)
                    results.append({"t": t_change, "target": target, "done": None})
                    k += 1
                if results and results[-1]["done"] is None:
                    pos = [brick.ports[p].position(brick.clock(), 0) for _, p in BONES.values()]
                    if all(abs(v - results[-1]["target"]) <= 1.0 for v in pos):
                        results[-1]["done"] = time.monotonic()
                time.sleep(0.001)
        finally:
            worker.join(5)
            follow.detach(server)
            server.stop()
            sim.stop()

    def rate(a, b):
        pts = [(t, n) for t, n in applied if a <= t <= b]
        return (pts[-1][1] - pts[0][1]) / (pts[-1][0] - pts[0][0]) if len(pts) > 1 else float("nan")
    speed = follow.DEFAULT_SPEED_DEG_S
    least = max(90.0 / (RATED_DEG_S[k] * math.floor(100 * speed / RATED_DEG_S[k]) / 100) for k in RATED_DEG_S)
    took = [r["done"] - r["t"] for r in results if r["done"]]
    before = [rate(r["t"] - 0.5, r["t"]) for r in results]
    during = [rate(r["t"], r["done"]) for r in results if r["done"]]
    stops = [min((t for t in brick.ports[p].stop_times if t >= dropped[0]), default=float("inf")) - dropped[0]
             for _, p in BONES.values()] if dropped else [float("nan")]
    return [f"follow: 4 motors moving 90° at {speed:g}°/s ({len(took)}/{len(results)} arrived), "
            f"frame change -> all within 1°: median {1e3 * statistics.median(took):.0f} ms "
            f"(max {1e3 * max(took):.0f} ms; physical least {1e3 * least:.0f} ms)",
            f"live stream while the motors move: median {statistics.median(during):.1f} values frames/s "
            f"(before: {statistics.median(before):.1f} /s; --rate 60)",
            f"Blender's link dropped mid-move -> all 4 motors stopped in {1e3 * max(stops):.0f} ms (target 200)"]


def stalls(n=10):
    """Stall -> stop, ``n`` times, through the poller and motion controller of ``waldo live`` (60 Hz)."""
    from waldo.capture.ev3 import wifi
    from waldo.capture.ev3.client import Client
    from waldo.capture.ev3.motion import Motion
    from waldo.capture.ev3.stream import Poller, Sample
    script = StaticScript({"A": 0})
    brick = SimBrick({"A": "large"}, script, FaultPlan(latency_s=0.006, jitter_s=0.001))
    sim = SimServer(brick, port=0, beacon_port=None).start()
    poller = Poller(lambda: Client(wifi.connect("127.0.0.1", sim.port, brick.serial)), rate_hz=60).open()
    motion = Motion(lambda: poller.client, {"large1": ("A", "large")})
    out = []
    try:
        records = poller.records()
        for k in range(n):
            m = brick.ports["A"]
            start = poller.client.tacho("A")
            m.stops = (start - 1000, start + 20 + 3 * k)
            motion.go({"large1": start + 90}, {"large1": start}, follow.DEFAULT_SPEED_DEG_S)
            end = time.monotonic() + 2
            for rec in records:
                if isinstance(rec, Sample) and not rec.stale:
                    motion.update(rec.values)
                if not motion.moves or time.monotonic() > end:
                    break
            out.append(min(t for t in m.stop_times if t >= m.stalled_at) - m.stalled_at)
            m.stops = None
    finally:
        poller.close()
        sim.stop()
    return [f"stall -> stopped: median {1e3 * statistics.median(out):.0f} ms, max {1e3 * max(out):.0f} ms "
            f"over {n} stalls (target 200)"]


if __name__ == "__main__":
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--repeats", type=int, default=5)
    repeats = ap.parse_args().repeats
    log = io.StringIO()
    with contextlib.redirect_stdout(log), contextlib.redirect_stderr(log):      # waldo live's own lines
        lines = run(repeats) + stalls()
    problems = [x for x in log.getvalue().splitlines()          # the dropped link is the bench's own doing
                if x.startswith("waldo:") and "live link to Blender was lost" not in x]
    print("\n".join(lines + problems))
