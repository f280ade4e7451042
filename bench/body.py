"""Benchmark: the depth-only hip tracker (capture/body), milliseconds per 640x480 frame.

Renders a 1.75 m person (render/person.py, Kinect v1 noise) at 1.5, 2.5 and
3.5 m for ``F`` frames each (a slow sidestep and a squat), then times
``HipTracker.update`` per frame at stride 1 (every pixel) and stride 2 (every
other pixel, the default): the first frame of a fresh tracker (which also fits
the floor by RANSAC) apart from the streaming frames.  Pose errors against the
renderer's truth are printed next to the times.

Timings are taken ``R`` times; ``median``/``p90`` pool all runs,
``min-of-runs`` is the median over frames of each frame's fastest run.  The
process pins itself to one CPU (``WALDO_BENCH_CPU``, default the last allowed)
and forces single-threaded BLAS.
Run: ``.venv/bin/python bench/body.py [F frames] [R runs]``.

``bench/body.py skeleton [SEEDS] [DISTANCES] [STEP]`` benchmarks the skeleton tracker
(capture/body/tracker.py) instead: per seed a body shape drawn at random (stature
1.5-1.95 m, girth 0.9-1.15, arm and leg lengths ±4 %, clothing 0-2 cm; seeds the
tests never use), at each distance (default 1.5, 2.5, 3.5 m) the whole pose
library (render/poses.py) acted from rest and back, Kinect v1 noise; every
``STEP``-th frame scored (``paired``: seed i only at distance i; ``short``: quicker motions).  It prints MPJPE and bone-angle error (median, p90) by
joint and bone, overall, and the time per frame (streaming) and of the first frame: wall clock and
the thread's CPU time (``time.thread_time``, which other jobs on a busy machine inflate far less),
with the load average.
"""
from __future__ import annotations

import os

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
os.environ.setdefault("OMP_NUM_THREADS", "1")

import sys  # noqa: E402
import time  # noqa: E402
from pathlib import Path  # noqa: E402

sys.path[0] = str(Path(__file__).resolve().parents[1])

import numpy as np  # noqa: E402

from bench.timing import ms_stats as _stats, pin_one_core as _pin  # noqa: E402

from waldo.capture.body import HipTracker  # noqa: E402
from waldo.capture.rgbd.frames import Intrinsics, RGBDFrame  # noqa: E402
from waldo.render.person import PersonPose, PersonRenderer, PersonScene  # noqa: E402

INTR = Intrinsics(525.0, 525.0, 319.5, 239.5, 640, 480)
CAMERAS = {1.5: (1.6, 15.0, 2.5), 2.5: (1.0, 0.0, 3.5), 3.5: (1.0, 3.0, 3.9)}




def _sequences(n_frames):
    out, t_render = {}, []
    for d, (h, p, w) in CAMERAS.items():
        poses = [PersonPose(-0.2 * k / n_frames, d, 0.15 * (k % 10) / 10) for k in range(n_frames)]
        sc = PersonScene(poses, camera_height=h, pitch_deg=p, wall_y=w, seed=int(10 * d))
        frames = []
        with PersonRenderer(sc) as r:
            r.frame(0)
            for k in range(n_frames):
                t0 = time.perf_counter()
                f = r.frame(k)
                t_render.append(1000 * (time.perf_counter() - t0))
                frames.append((RGBDFrame(f.color, f.depth, f.timestamp, k, INTR), np.array(f.truth["hip_user"])))
        out[d] = frames
    return out, t_render


def main(n_frames=20, runs=3):
    cpu = _pin()
    print(f"hip tracker benchmark: 640x480 Kinect v1 depth, {n_frames} frames per distance, {runs} runs, CPU {cpu}")
    seqs, t_render = _sequences(n_frames)
    print(f"  rendering (reference): {np.median(t_render):.1f} ms per frame (median)")
    for stride in (1, 2):
        for d, frames in seqs.items():
            first = np.zeros((runs, 1))
            stream = np.zeros((runs, len(frames) - 1))
            errs = []
            for k in range(runs):
                tr = HipTracker(stride=stride, smooth=False)
                for i, (fr, truth) in enumerate(frames):
                    t0 = time.perf_counter()
                    e = tr.update(fr)
                    dt = 1000 * (time.perf_counter() - t0)
                    if i == 0:
                        first[k, 0] = dt
                    else:
                        stream[k, i - 1] = dt
                    if k == 0:
                        errs.append(np.linalg.norm(e.raw_user - truth) if e.status == "tracked" else np.nan)
            errs = 100 * np.array(errs)
            lost = int(np.isnan(errs).sum())
            print(f"  stride {stride}  {d:.1f} m  first frame (+floor RANSAC) {first.min():6.2f} ms | "
                  f"streaming {_stats(stream)} ms | error cm median {np.nanmedian(errs):.2f} "
                  f"p90 {np.nanpercentile(errs, 90):.2f} | lost {lost}/{len(frames)}")


SKELETON_SEEDS = (7301, 7302, 7303)
SKELETON_CAMERAS = {1.5: (1.6, 18.0, 2.6), 2.5: (1.1, 4.0, 3.6), 3.5: (1.1, 3.0, 4.3)}


def _camera_for(d):
    """(height m, pitch down deg, wall distance m) for a person at ``d`` metres."""
    return (1.1, 4.0 if d < 3.0 else 3.0, d + 1.0)


def _shape(seed):
    from waldo.render.body import BodyShape
    rng = np.random.default_rng(seed)
    return BodyShape(stature=float(rng.uniform(1.5, 1.95)), girth=float(rng.uniform(0.9, 1.15)),
                     arm=float(rng.uniform(0.96, 1.04)), leg=float(rng.uniform(0.96, 1.04)),
                     clothing_m=float(rng.uniform(0.0, 0.02))), float(rng.uniform(-0.3, 0.3))


def _angle_deg(a, b):
    a = a / np.linalg.norm(a, axis=-1, keepdims=True)
    b = b / np.linalg.norm(b, axis=-1, keepdims=True)
    return np.degrees(np.arccos(np.clip(np.sum(a * b, axis=-1), -1.0, 1.0)))


def skeleton(n_seeds=3, distances=(1.5, 2.5, 3.5), step=1, paired=False, n_move=8, n_hold=2):
    """The skeleton tracker's accuracy and speed table (module docstring); ``paired``: seed i only at
    distance i (a third of the frames)."""
    from waldo.capture.body.tracker import SkeletonTracker
    from waldo.render.body import BONES as RBONES, JOINTS
    from waldo.render.poses import library_take
    cpu = _pin()
    bones = [(b[0], JOINTS.index(b[1]), JOINTS.index(b[2])) for b in RBONES
             if not b[0].startswith(("clavicle", "hip."))]
    errs, angs, ms, first, lost, n = [], [], [], [], 0, 0
    cpu_ms, cpu_first = [], []
    load0, speed0 = os.getloadavg(), _python_loop_s()
    by_d = {}
    for si, seed in enumerate(SKELETON_SEEDS[:n_seeds]):
        shape, x = _shape(seed)
        for d in ([distances[si % len(distances)]] if paired else distances):
            h, p, w = SKELETON_CAMERAS.get(d) or _camera_for(d)
            poses, _labels = library_take(x, d, n_move=n_move, n_hold=n_hold)
            sc = PersonScene(poses, model=shape, camera_height=h, pitch_deg=p, wall_y=w, seed=seed + int(10 * d))
            tr = SkeletonTracker(smooth=False)
            with PersonRenderer(sc) as r:
                for k in range(sc.frames):
                    f = r.frame(k)
                    c0 = time.thread_time()
                    e = tr.update(RGBDFrame(f.color, f.depth, f.timestamp, k, INTR))
                    (first if k == 0 else ms).append(e.ms)
                    (cpu_first if k == 0 else cpu_ms).append(1000 * (time.thread_time() - c0))
                    if k % step:
                        continue
                    n += 1
                    tj = np.array(f.truth["body"]["joints_user"])
                    if e.status != "tracked":
                        lost += 1
                        continue
                    est = e.raw_user
                    errs.append(np.linalg.norm(est - tj, axis=1))
                    by_d.setdefault(d, []).append(errs[-1])
                    angs.append([_angle_deg(est[c] - est[a], tj[c] - tj[a]) for _b, a, c in bones])
            print(f"  seed {seed} H {shape.stature:.2f} m girth {shape.girth:.2f} at {d:.1f} m: "
                  f"{sc.frames} frames, MPJPE median so far {100 * np.median(errs):.2f} cm", flush=True)
    E, A = 100 * np.array(errs), np.array(angs)
    print(f"\nskeleton tracker, {n} scored frames ({lost} lost), CPU {cpu}, shapes of seeds "
          f"{SKELETON_SEEDS[:n_seeds]}, distances {distances}")
    print("| joint | MPJPE median cm | p90 cm |\n|---|---|---|")
    for i, j in enumerate(JOINTS):
        print(f"| {j} | {np.median(E[:, i]):.2f} | {np.percentile(E[:, i], 90):.2f} |")
    print(f"| **all** | **{np.median(E):.2f}** | **{np.percentile(E, 90):.2f}** |")
    print("\n| bone | angle median ° | p90 ° |\n|---|---|---|")
    for i, (b, _a, _c) in enumerate(bones):
        print(f"| {b} | {np.median(A[:, i]):.1f} | {np.percentile(A[:, i], 90):.1f} |")
    print(f"| **all** | **{np.median(A):.1f}** | **{np.percentile(A, 90):.1f}** |")
    for d, ee in sorted(by_d.items()):
        ee = 100 * np.array(ee)
        print(f"at {d:.2f} m: MPJPE median {np.median(ee):.2f} cm, p90 {np.percentile(ee, 90):.2f} cm ({len(ee)} frames)")
    ms, cpu_ms = np.array(ms), np.array(cpu_ms)
    print(f"\nper frame (640x480, stride 2), wall clock: median {np.median(ms):.1f} ms, p90 "
          f"{np.percentile(ms, 90):.1f} ms ({1000 / np.median(ms):.0f} frames/s); first frame median "
          f"{np.median(first):.0f} ms, max {np.max(first):.0f} ms")
    print(f"CPU time of this thread (less sensitive to other jobs on the machine): median {np.median(cpu_ms):.1f} ms, "
          f"p90 {np.percentile(cpu_ms, 90):.1f} ms ({1000 / np.median(cpu_ms):.0f} frames/s), mean {np.mean(cpu_ms):.1f} ms "
          f"({1000 / np.mean(cpu_ms):.0f} frames/s sustained); first frame median "
          f"{np.median(cpu_first):.0f} ms, max {np.max(cpu_first):.0f} ms")
    print(f"load average (1 min) at start {load0[0]:.2f}, at end {os.getloadavg()[0]:.2f} "
          f"on {os.cpu_count()} CPUs; the machine's speed: a pure-Python loop of 10^7 additions took "
          f"{speed0:.2f} s of CPU at the start, {_python_loop_s():.2f} s at the end")


def _python_loop_s():
    """CPU seconds of a fixed pure-Python loop (10^7 additions): how fast the machine runs this process now
    (it moved by 1.5-2x within minutes on the 2-core machine the figures in docs/body.md come from)."""
    c0, s = time.thread_time(), 0
    for i in range(10 ** 7):
        s += i
    return time.thread_time() - c0


if __name__ == "__main__":
    if sys.argv[1:2] == ["skeleton"]:
        a = sys.argv[2:]
        skeleton(int(a[0]) if a else 3, tuple(float(v) for v in a[1].split(",")) if len(a) > 1 else
                 (1.5, 2.5, 3.5), int(a[2]) if len(a) > 2 else 1, paired="paired" in a[3:],
                 n_move=6 if "short" in a[3:] else 8, n_hold=1 if "short" in a[3:] else 2)
    else:
        args = [int(a) for a in sys.argv[1:3]]
        main(*args)
