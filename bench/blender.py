"""Blender-side speed figures: posing + keying, live-link throughput and latency.

Run ``.venv/bin/python bench/blender.py [--frames N]``.  Prints a table with
the targets: apply + key a 38-bone pose < 2 ms/frame; live link >= 1000
frames/s of 38 bones; send → applied latency p99 < 5 ms (loopback, the
server's tick driven as Blender's timer would: sleeping the interval it returns),
also with 50 hostile connections open (``bench/livelink_hostile.py``: half frames,
never-reading clients), when the server's memory must stay within 20 MB of idle.

The good client runs in its own process (``bench/livelink_good.py``, the real
:class:`LiveLinkClient`), as ``waldo live`` does: send → applied is its send time
to the end of Blender's apply on one monotonic clock; the ack's round trip
(which adds the reply's way back and the client's reader thread) is printed too.
Throughput frames are encoded before the clock starts (the client's JSON is its
own process's cost).
"""
from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import threading
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import bpy  # noqa: E402
import numpy as np  # noqa: E402

from waldo.blender.armature_io import build_armature  # noqa: E402
from waldo.blender.keyframes import insert_keyframe  # noqa: E402
from waldo.blender.recording import FastKeyer  # noqa: E402
from waldo.blender.livelink.apply import BlenderApplier  # noqa: E402
from waldo.blender.livelink.server import LiveLinkServer  # noqa: E402
from waldo.blender.posing import Poser  # noqa: E402
from waldo.blender.rigmap import rigmap_from_dict  # noqa: E402

N_BONES = 38
TOKEN = "bench-token-of-20-chars"
MODES = ("QUATERNION", "XYZ", "ZXY", "AXIS_ANGLE", "YZX")


def make_rig():
    bpy.ops.wm.read_factory_settings(use_empty=True)
    bones = []
    for i in range(N_BONES):
        bones.append({"name": f"b{i:02d}", "parent": f"b{i - 1:02d}" if i else None,
                      "head": [0, 0, 0.1 * i], "tail": [0, 0, 0.1 * (i + 1)], "use_connect": i > 0,
                      "rotation_mode": MODES[i % len(MODES)]})
    obj = build_armature({"name": "Bench", "bones": bones}, "Bench")
    binds = [{"element": f"e{i}_{a}", "bone": f"b{i:02d}", "channel": "rot", "axis": a, "slot": k,
              "sign": 1, "scale": 1.0} for i in range(N_BONES) for k, a in enumerate("xyz")]
    rm = rigmap_from_dict({"format": "waldo-rigmap", "version": 1, "armature": "Bench", "configurations": [
        {"name": "All", "bones": [f"b{i:02d}" for i in range(N_BONES)],
         "rotation_orders": {f"b{i:02d}": "xyz" for i in range(N_BONES)}, "bindings": binds}]})
    return obj, rm


def bench_pose_and_key(obj, rm, frames, fast=True):
    poser = Poser(obj, rm)
    rng = np.random.default_rng(1)
    values = [{b.element: float(v) for b, v in zip(rm.configurations[0].bindings, rng.uniform(-90, 90, 3 * N_BONES))}
              for _ in range(frames)]
    bones = list(poser.bones)
    t_apply, t_key = [], []
    obj.animation_data_clear()
    keyer = FastKeyer(obj, bones, "rotation")
    for f, v in enumerate(values, start=1):
        t0 = time.perf_counter()
        poser.apply(v)
        t1 = time.perf_counter()
        if fast:
            keyer.key(f)
        else:
            insert_keyframe(obj, frame=f, what="rotation", bones=bones)
        t2 = time.perf_counter()
        t_apply.append(t1 - t0)
        t_key.append(t2 - t1)
    t0 = time.perf_counter()
    keyer.finish()
    return t_apply, t_key, time.perf_counter() - t0


def _serve(server, stop, every=None):
    """Main-thread loop standing in for bpy.app.timers: tick, sleep the returned interval
    (``every()`` is called every 20 ticks)."""
    n = 0
    while not stop.is_set():
        interval = server.tick()
        n += 1
        if every is not None and n % 20 == 0:
            every()
        time.sleep(interval or 0.001)


class _Stamped(BlenderApplier):
    """The applier, noting when (``time.monotonic()``) each pose frame was applied."""

    def __init__(self, obj):
        super().__init__(obj)
        self.applied = {}

    def __call__(self, msg):
        out = super().__call__(msg)
        if msg["type"] == "pose":
            self.applied[msg["seq"]] = time.monotonic()
        return out


def _good_client(port, frames, *opts):
    """Start bench/livelink_good.py (its own process, as `waldo live` is) and wait until it is connected."""
    proc = subprocess.Popen([sys.executable, str(Path(__file__).with_name("livelink_good.py")), str(port), TOKEN,
                             "--frames", str(frames), *opts], stdin=subprocess.PIPE, stdout=subprocess.PIPE, text=True)
    return proc


def _finish(proc, stop):
    """Wait (on a thread) for the client's result line; then set ``stop``.  Returns a dict filled later."""
    res = {}

    def wait():
        for line in proc.stdout:
            if line.startswith("{"):
                res.update(json.loads(line))
        stop.set()
    threading.Thread(target=wait, daemon=True).start()
    return res


def _connected(server, proc):
    """Tick until the client's hello is answered (it prints ``connected``)."""
    stop = threading.Event()
    line = []
    th = threading.Thread(target=lambda: (line.append(proc.stdout.readline()), stop.set()), daemon=True)
    th.start()
    _serve(server, stop)
    if not line or not line[0].startswith("connected"):
        raise RuntimeError("the bench client could not connect")


def bench_throughput(obj, frames):
    """Frames/s from a client in another process sending pre-encoded 38-bone frames back to back,
    Blender ticking as fast as it can (no sleep while frames wait)."""
    server = LiveLinkServer(TOKEN, BlenderApplier(obj), port=0, max_pose_frames=frames + 10)
    _, port = server.start()
    proc = _good_client(port, frames, "--throughput")
    _connected(server, proc)
    stop = threading.Event()
    res = _finish(proc, stop)
    threads = (server._thread, threading.main_thread())
    cpu0 = [_thread_cpu_s(t) for t in threads]
    proc.stdin.write("go\n")
    proc.stdin.flush()
    while not stop.is_set():
        interval = server.tick(budget_s=0.02)
        if server.pending() == 0:
            time.sleep(min(interval or 0.001, 0.0005))
    cpu = [(_thread_cpu_s(t) - c) / frames for t, c in zip(threads, cpu0)]     # CPU s per frame: I/O, main
    proc.wait(30)
    server.stop()
    return frames / res["elapsed"], server.stats["dropped"], cpu


def _rss_mb():
    with open("/proc/self/statm") as f:
        return int(f.read().split()[1]) * os.sysconf("SC_PAGE_SIZE") / 2**20


def _thread_cpu_s(thread, pid="self"):
    """CPU seconds (user + system) a thread of this process (``thread``), or a whole process
    (``thread`` None, ``pid``), has used (Linux /proc)."""
    path = f"/proc/{pid}/stat" if thread is None else f"/proc/self/task/{thread.native_id}/stat"
    with open(path) as f:
        fields = f.read().rsplit(")", 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")


def bench_latency(obj, frames, rate_hz=200.0, hostile=0):
    """Latencies (s) of a good client in its own process sending 38-bone frames at ``rate_hz``:
    send → applied (its send time to the end of Blender's apply, one monotonic clock) and the ack's
    round trip.  With ``hostile`` > 0, while a separate process keeps ``hostile`` / 2 half-frame and
    ``hostile`` / 2 never-reading clients at the server.  Returns (applied, round trips, figures)."""
    applier = _Stamped(obj)
    server = LiveLinkServer(TOKEN, applier, port=0)
    _, port = server.start()
    proc = _good_client(port, frames, "--rate", str(rate_hz))
    _connected(server, proc)
    rss, open_conns = [], []
    figures = {}
    attack = None
    if hostile:
        for _ in range(50):                 # idle: the server with its good client, ticking
            server.tick()
            time.sleep(0.002)
        figures["rss_idle_mb"] = _rss_mb()
        attack = subprocess.Popen([sys.executable, str(Path(__file__).with_name("livelink_hostile.py")), str(port),
                                   TOKEN, "--half", str(hostile // 2), "--deaf", str(hostile - hostile // 2)],
                                  stdin=subprocess.PIPE, stdout=subprocess.PIPE, text=True)
        attack.stdout.readline()
        ramp = threading.Event()
        threading.Timer(1.0, ramp.set).start()
        _serve(server, ramp)                # let the attack ramp up
    stop = threading.Event()
    res = _finish(proc, stop)
    proc.stdin.write("go\n")
    proc.stdin.flush()

    def sample():
        rss.append(_rss_mb())
        open_conns.append(server.connections)
    who = {"io": (server._thread, "self"), "main": (threading.main_thread(), "self"), "client": (None, proc.pid)}
    if attack is not None:
        who["attack"] = (None, attack.pid)
    cpu0, t0 = {k: _thread_cpu_s(*v) for k, v in who.items()}, time.perf_counter()
    _serve(server, stop, sample)
    dt = time.perf_counter() - t0
    figures.update({f"{k}_cpu_pct": 100 * (_thread_cpu_s(*v) - cpu0[k]) / dt for k, v in who.items()})
    proc.wait(30)
    if attack is not None:
        out, _ = attack.communicate("", timeout=30)
        figures.update(rss_max_mb=max(rss), conns_max=max(open_conns), attack=json.loads(out.splitlines()[-1]),
                       stats={k: server.stats[k] for k in ("evicted", "accept_paused", "hello_timeouts",
                                                           "too_many_clients", "slow_clients", "paused")})
    server.stop()
    rows = [f for f in res["frames"] if f[3] == "ack"]
    figures["not_acked"] = len(res["frames"]) - len(rows)
    applied = [applier.applied[seq] - sent for seq, sent, _rt, _k in rows]
    return applied, [rt for _s, _t, rt, _k in rows], figures


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--frames", type=int, default=500)
    ap.add_argument("--hostile", type=int, default=50,
                    help="hostile connections during a second latency run (0: skip it)")
    args = ap.parse_args(argv)
    obj, rm = make_rig()
    t_apply, t_key, t_finish = bench_pose_and_key(obj, rm, args.frames)
    per = [a + k for a, k in zip(t_apply, t_key)]
    _, t_slow, _ = bench_pose_and_key(obj, rm, args.frames, fast=False)
    fps, dropped, cpu = bench_throughput(obj, max(args.frames, 2000))
    lat, rt, fig0 = bench_latency(obj, args.frames)
    lat_h, rt_h, fig = bench_latency(obj, args.frames, hostile=args.hostile) if args.hostile else (None,) * 3
    ms = lambda xs, q: 1e3 * float(np.percentile(xs, q))  # noqa: E731
    rows = [
        ("apply 38-bone pose (Poser, 114 bindings)", f"{ms(t_apply, 50):.3f} ms p50", ""),
        ("key 38 bones, FastKeyer (recording, baking)",
         f"{ms(t_key, 50):.3f} ms p50 (first 50: {ms(t_key[:50], 50):.3f}, last 50: {ms(t_key[-50:], 50):.3f})", ""),
        ("apply + key per frame (FastKeyer)", f"{1e3 * statistics.mean(per):.3f} ms mean, {ms(per, 99):.3f} ms p99",
         "< 2 ms"),
        (f"  + handle update once after {args.frames} frames", f"{1e3 * t_finish:.2f} ms total", ""),
        ("key 38 bones, keyframe_insert (single keys)",
         f"{ms(t_slow[:20], 50):.2f} ms p50 first 20, {ms(t_slow[-20:], 50):.2f} ms last 20", ""),
        ("live link throughput, 38-bone pose frames", f"{fps:.0f} frames/s ({dropped} dropped)", ">= 1000/s"),
        ("  server CPU per frame (the rate one free core gives)",
         f"{1e3 * sum(cpu):.3f} ms: I/O thread {1e3 * cpu[0]:.3f}, main {1e3 * cpu[1]:.3f} "
         f"(-> {1 / sum(cpu):.0f} frames/s)", ""),
        ("send -> applied latency (200 Hz, client process)", f"p50 {ms(lat, 50):.2f} ms, p99 {ms(lat, 99):.2f} ms; "
         f"I/O thread {fig0['io_cpu_pct']:.1f} % of a core, main {fig0['main_cpu_pct']:.1f} %", "p99 < 5 ms"),
        ("  ack round trip (send -> ack read by the client)", f"p50 {ms(rt, 50):.2f} ms, p99 {ms(rt, 99):.2f} ms", ""),
    ]
    if lat_h is not None:
        st, at = fig["stats"], fig["attack"]
        rows += [
            (f"  with {args.hostile} hostile connections (half frames, never-reading)",
             f"p50 {ms(lat_h, 50):.2f} ms, p99 {ms(lat_h, 99):.2f} ms; I/O thread {fig['io_cpu_pct']:.1f} % of a core, "
             f"main {fig['main_cpu_pct']:.1f} %, attackers' process {fig['attack_cpu_pct']:.0f} %", "p99 < 5 ms"),
            ("  ack round trip under attack", f"p50 {ms(rt_h, 50):.2f} ms, p99 {ms(rt_h, 99):.2f} ms; "
             f"{fig['not_acked']} frames not acked", ""),
            ("  server memory under attack", f"+{fig['rss_max_mb'] - fig['rss_idle_mb']:.1f} MB over idle "
             f"({fig['rss_idle_mb']:.0f} MB), at most {fig['conns_max']} connections open", "< 20 MB"),
            ("  the attack", f"{at['half']} half-frame + {at['deaf']} never-reading connects; closed: "
             f"{st['evicted']} waiting (accepting paused {st['accept_paused']} times), {st['hello_timeouts']} hello timeouts, "
             f"{st['too_many_clients']} over the cap, {st['slow_clients']} not reading", ""),
        ]
    w = max(len(r[0]) for r in rows)
    v = max(len(r[1]) for r in rows)
    load = ", ".join(f"{x:.1f}" for x in os.getloadavg())
    print(f"Blender {bpy.app.version_string}, {args.frames} frames, {os.cpu_count()} CPUs, load average {load}")
    print(f"{'measure':<{w}} | {'result':<{v}} | target")
    print(f"{'-' * w}-+-{'-' * v}-+-------")
    for r in rows:
        print(f"{r[0]:<{w}} | {r[1]:<{v}} | {r[2]}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
