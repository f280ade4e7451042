"""Benchmark: tag detection + bundle pose, depth fusion, ICP refinement and scene rendering.

Prints per-640x480-frame figures (milliseconds) on single-brick scenes at
0.5-1.5 m, tilt 0-60 deg, Kinect v1 noise on, and pose errors against ground
truth.  Each scene also moves (up to 0.5 m/s, 60 deg/s) for ``F`` frames at
30 fps, so the tracker can be timed both **cold** (a fresh tracker, one frame)
and **streaming** (frames 1..F-1 of a sequence, steered by the previous poses).

Timings are taken ``R`` times; ``median``/``p90`` pool all runs, ``min-of-runs``
is the median over frames of each frame's fastest run (robust to other
processes on a shared machine).  The process pins itself to one CPU
(``WALDO_BENCH_CPU``, default the last allowed) and forces single-threaded BLAS.
Run: ``.venv/bin/python bench/tracking.py [N scenes] [R runs] [F frames]``.

``.venv/bin/python bench/tracking.py side-by-side [frames per condition]`` runs
Waldo's tracker and raw pupil-apriltags (quad_decimate 2, the library's own
corners normalised to OpenCV's convention, ``solvePnP`` IPPE_SQUARE, the pose
of lower reprojection error: the corners alone) **on the same frames**, with
the Kinect v1 model's spatially correlated depth noise, in seven conditions;
prints rotation and position errors of both, Waldo's earlier 6-parameter
fusion for comparison, raw pupil-apriltags at quad_decimate 1 as well (it
finds the steeply tilted tags the decimated one misses: the only corners-only
baseline at 70-80 deg), the errors against the tag's size in pixels, and the
per-frame cost of streaming tracking with 0, 1 and 2 of 4 bricks hidden
against the raw detector's whole-frame cost.
"""
from __future__ import annotations

import os

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
os.environ.setdefault("OMP_NUM_THREADS", "1")

import sys  # noqa: E402
import time  # noqa: E402
from pathlib import Path  # noqa: E402

# run as a script, sys.path[0] is bench/ (which holds bench/mapping.py): use the repo root instead
sys.path[0] = str(Path(__file__).resolve().parents[1])

import numpy as np  # noqa: E402

from bench.timing import ms_stats as _stats, pin_one_core as _pin  # noqa: E402

from waldo.capture.rgbd.frames import Intrinsics, RGBDFrame  # noqa: E402
from waldo.capture.tags import PropTracker, layout_from_dict, make_detector  # noqa: E402
from waldo.capture.tags import icp  # noqa: E402
from waldo.capture.tags.pose import bundle_points, candidates, reprojection_rms  # noqa: E402
from waldo.capture.tags.search import TagSearch  # noqa: E402
from waldo.render.layout import layout_dict  # noqa: E402
from waldo.render.random_scene import random_scene  # noqa: E402
from waldo.render.renderer import SceneRenderer  # noqa: E402
from waldo.render.scene import scene_from_dict  # noqa: E402

INTR = Intrinsics(525.0, 525.0, 319.5, 239.5, 640, 480)
K = INTR.matrix()




def _pct(xs):
    xs = np.asarray(xs, float)
    return f"{np.median(xs):5.2f}/{np.percentile(xs, 90):5.2f}" if len(xs) else "  -  "


def _err(T, gt):
    c = (np.trace(T[:3, :3].T @ gt[:3, :3]) - 1) / 2
    return 1000 * np.linalg.norm(T[:3, 3] - gt[:3, 3]), np.degrees(np.arccos(np.clip(c, -1, 1)))


def _scenes(n, n_frames):
    """[(layout, [(RGBDFrame, T_gt), ...]), ...] and render times (ms)."""
    rng, mrng = np.random.default_rng(2026), np.random.default_rng(7)
    out, t_render = [], []
    for i in range(n):
        doc = random_scene(rng, 0.5 + (i % 5) * 0.25, float(rng.uniform(0, 60)), seed=i)
        v = mrng.normal(size=3)
        w = mrng.normal(size=3)
        doc["bricks"][0]["motion"] = {"velocity": list(v / np.linalg.norm(v) * mrng.uniform(0.1, 0.5)),
                                      "angular_velocity_deg": list(w / np.linalg.norm(w) * mrng.uniform(10, 60))}
        sc = scene_from_dict(doc)
        frames = []
        with SceneRenderer(sc) as r:
            r.frame(0)                                         # warm-up (shaders, textures)
            for k in range(n_frames):
                t0 = time.perf_counter()
                f = r.frame(k)
                t_render.append(1000 * (time.perf_counter() - t0))
                frames.append((RGBDFrame(f.color, f.depth, f.timestamp, k, INTR),
                               np.array(f.truth["bricks"]["large1"]["T_cam_brick"])))
        out.append((layout_from_dict(layout_dict(sc)), frames))
    return out, t_render


def bench_detect(scenes, runs):
    """Whole-frame detectors, then the tracker's search cold and streaming (detect + bundle pose)."""
    def pose(lay, dets):
        obj, img, tags = bundle_points(lay["large1"], dets)
        if not tags:
            return None
        cands = candidates(tags, obj, img, K)
        return min(cands, key=lambda T: reprojection_rms(T, obj, img, K)) if cands else None

    detectors = {"pupil quad_decimate=1 (whole frame)": (make_detector("pupil", quad_decimate=1.0), runs),
                 "pupil quad_decimate=2 (whole frame)": (make_detector("pupil", quad_decimate=2.0), runs),
                 "pupil quad_decimate=1 min_white_black_diff=60": (
                     make_detector("pupil", quad_decimate=1.0, min_white_black_diff=60), runs),
                 "aruco CORNER_REFINE_APRILTAG (whole frame)": (make_detector("aruco"), 1)}
    for name, (det, r) in detectors.items():
        ts = np.zeros((r, len(scenes)))
        found = 0
        for k in range(r):
            for i, (lay, frames) in enumerate(scenes):
                t0 = time.perf_counter()
                ok = pose(lay, det.detect(frames[0][0].color)) is not None
                ts[k, i] = 1000 * (time.perf_counter() - t0)
                found += ok if k == 0 else 0
        print(f"  {name:50s} {_stats(ts)}  found {found}/{len(scenes)}")
    # the tracker's search: cold (fresh, frame 0) and streaming (frames 1.., poses from the frames before)
    cold, stream = np.zeros((runs, len(scenes))), np.zeros((runs, len(scenes) * (len(scenes[0][1]) - 1)))
    found_c = found_s = 0
    passes, passes_c = {}, {}
    for k in range(runs):
        j = 0
        for i, (lay, frames) in enumerate(scenes):
            search = TagSearch()
            prev = {}
            for f, (fr, _) in enumerate(frames):
                t0 = time.perf_counter()
                T = pose(lay, search.find(fr.color, lay, prev, K))
                dt = 1000 * (time.perf_counter() - t0)
                ok = T is not None
                prev = {"large1": T} if ok else {}            # as the tracker does: this frame's own pose
                if f == 0:
                    cold[k, i] = dt
                    found_c += ok if k == 0 else 0
                    if k == 0:
                        key = "+".join(search.last["passes"])
                        passes_c[key] = passes_c.get(key, 0) + 1
                else:
                    stream[k, j] = dt
                    j += 1
                    found_s += ok if k == 0 else 0
                    if k == 0:
                        key = "+".join(search.last["passes"])
                        passes[key] = passes.get(key, 0) + 1
    print(f"  {'TagSearch cold (fresh, first frame)':50s} {_stats(cold)}  found {found_c}/{cold.shape[1]}  "
          f"passes {passes_c}")
    print(f"  {'TagSearch streaming (frames 1.., ROI from pose)':50s} {_stats(stream)}  found "
          f"{found_s}/{stream.shape[1]}  passes {passes}")


def bench_track(scenes, runs):
    """Full PropTracker per frame: time and pose error against the renderer's ground truth."""
    configs = {
        "BEFORE: pupil d1 whole frame + scipy depth fusion": (dict(detector="d1", fuse_method="scipy"), "cold"),
        "default, cold (fresh tracker, one frame)": (dict(), "cold"),
        "default, streaming (frames 1..)": (dict(), "stream"),
        "default + ICP (open3d point-to-plane), streaming": (dict(use_icp=True), "stream"),
        "tags only (no depth), streaming": (dict(use_depth=False), "stream"),
    }
    for name, (kw, mode) in configs.items():
        kw = dict(kw)
        ts, et, er, lost, total = [], [], [], 0, 0
        for k in range(runs):
            tk = []
            for lay, frames in scenes:
                if kw.get("detector") == "d1":
                    kw2 = {**kw, "detector": make_detector("pupil", quad_decimate=1.0)}
                else:
                    kw2 = kw
                tr = PropTracker(lay, **kw2)
                if kw.get("use_icp"):
                    tr._model(lay["large1"])                   # mesh sampling is a once-per-brick cost
                todo = frames[:1] if mode == "cold" else frames
                for f, (fr, gt) in enumerate(todo):
                    t0 = time.perf_counter()
                    res = tr.track(fr)["large1"]
                    dt = 1000 * (time.perf_counter() - t0)
                    if mode == "stream" and f == 0:
                        continue
                    tk.append(dt)
                    if k == 0:
                        total += 1
                        if res.status != "tracked":
                            lost += 1
                        else:
                            a, b = _err(res.T_cam_brick, gt)
                            et.append(a), er.append(b)
            ts.append(tk)
        print(f"  {name}")
        print(f"      ms {_stats(ts)} | t err mm med/p90 {_pct(et)} | R err deg med/p90 {_pct(er)} "
              f"| lost {lost}/{total}")


def bench_icp(scenes, runs):
    ts = np.zeros((runs, len(scenes)))
    models = [icp.MeshModel(lay["large1"].vertices, lay["large1"].faces) for lay, _ in scenes]
    for k in range(runs):
        for i, ((lay, frames), model) in enumerate(zip(scenes, models)):
            fr, gt = frames[0]
            t0 = time.perf_counter()
            icp.refine(gt, model, fr.depth, K)
            ts[k, i] = 1000 * (time.perf_counter() - t0)
    print(f"  ICP refinement alone (from the true pose)          {_stats(ts)}")


# -- side by side with raw pupil-apriltags --------------------------------------------------------

def _raw_detector(quad_decimate=2.0):
    # pupil-apriltags' own Detector, with AprilTag's teardown order (its 1.0.4 __del__ reads freed memory:
    # capture/tags/_pupil_params.py); a second bench pass in one process aborted on the corrupted heap
    from waldo.capture.tags._pupil_params import new_detector
    return new_detector(families="tag36h11", nthreads=1, quad_decimate=quad_decimate)


def raw_pose(det, gray_img, tag):
    """Raw pupil-apriltags + OpenCV IPPE on one tag: T_cam_tag of lower reprojection error, or None.

    Corners: pupil reports them +0.5 px off and in the order [1, 0, 3, 2] of
    OpenCV's (platform-notes section 4); normalised here, independently of capture/tags.
    """
    import cv2
    s = tag.size / 2
    obj = np.array([[-s, s, 0.0], [s, s, 0.0], [s, -s, 0.0], [-s, -s, 0.0]])
    for d in det.detect(gray_img):
        if d.tag_id != tag.id or d.hamming > 1:
            continue
        c = np.asarray(d.corners, float)[[1, 0, 3, 2]] - 0.5
        n, rv, tv, errs = cv2.solvePnPGeneric(obj, c, K, None, flags=cv2.SOLVEPNP_IPPE_SQUARE)
        if n == 0:
            return None
        i = int(np.argmin(np.asarray(errs).ravel()[:n]))
        T = np.eye(4)
        T[:3, :3], T[:3, 3] = cv2.Rodrigues(rv[i])[0], tv[i].ravel()
        return T
    return None


def _condition_doc(rng, name, i):
    """(scene document, post-processing) of one frame of a bench condition."""
    if name == "2-3 m, 100 mm tag":
        brick = {"type": "box", "size": [0.02, 0.14, 0.14], "tags": [{"id": 0, "face": "front", "size": 0.1}]}
        return random_scene(rng, float(rng.uniform(2.0, 3.0)), float(rng.uniform(0, 50)), brick=brick,
                            face="front", seed=500 + i), None
    if name == "70-80 deg tilt":
        return random_scene(rng, float(rng.uniform(0.5, 0.9)), float(rng.uniform(70, 80)), seed=600 + i), None
    doc = random_scene(rng, float(rng.uniform(0.5, 1.5)), float(rng.uniform(0, 60)), seed=700 + i)
    return doc, name


def _post(kind, color, depth, truth, rng):
    """The condition's change to a rendered frame (colour RGB uint8, depth mm uint16)."""
    import cv2
    if kind == "blur":
        color = cv2.GaussianBlur(color, (0, 0), 1.5)
    elif kind == "noise":
        color = np.clip(color + rng.normal(0, 8.0, color.shape), 0, 255).astype(np.uint8)
    elif kind == "low light":
        color = np.clip(color * 0.25 + rng.normal(0, 3.0, color.shape), 0, 255).astype(np.uint8)
    elif kind == "occluder":
        # something in front of a strip along one edge of the tag, 6 % of its area, seen by the depth
        # camera only (the colour camera sees past it: the depth-colour parallax of a near object)
        c = np.asarray(truth["bricks"]["large1"]["tags"]["0"]["corners_px"])
        mask = np.zeros(depth.shape, np.uint8)
        a, b = c[0], c[1]
        inward = (c[3] - c[0]) * 0.06
        cv2.fillConvexPoly(mask, np.round(np.array([a, b, b + inward, a + inward]) * 16).astype(np.int32), 1,
                           shift=4)
        depth = depth.copy()
        on = (mask > 0) & (depth > 0)
        depth[on] = np.maximum(depth[on].astype(int) - 80, 1).astype(np.uint16)
    return color, depth


CONDITIONS = ("nominal", "blur", "noise", "low light", "occluder", "2-3 m, 100 mm tag", "70-80 deg tilt")


def bench_conditions(n_per):
    """Rotation and position error, Waldo vs raw pupil-apriltags on the same frames, per condition."""
    from waldo.capture.tags.detect import gray
    det = _raw_detector()
    det1 = _raw_detector(1.0)
    rng = np.random.default_rng(14)
    sizes = []           # (tag px, raw R err, waldo R err) for the size table
    print(f"  {'condition':20s} {'found raw/waldo':>15s} | R err deg med/p90: {'raw':>11s} {'waldo':>11s} "
          f"{'6-DOF fusion':>12s} | t err mm med/p90: {'raw':>11s} {'waldo':>11s} | raw at quad_decimate 1 "
          f"(found, R raw/waldo on its frames)")
    for name in CONDITIONS:
        er = {"raw": [], "waldo": [], "full": []}
        et = {"raw": [], "waldo": []}
        found = {"raw": 0, "waldo": 0}
        alone = []           # Waldo's rotation error on every frame it tracked
        d1 = {"raw": [], "waldo": [], "found": 0}   # raw pupil at full resolution (finds steep tags)
        for i in range(n_per):
            doc, kind = _condition_doc(rng, name, i)
            sc = scene_from_dict(doc)
            with SceneRenderer(sc) as r:
                f = r.frame(0)
            color, depth = _post(kind, f.color, f.depth, f.truth, rng)
            fr = RGBDFrame(color, depth, 0.0, 0, INTR)
            lay = layout_from_dict(layout_dict(sc))
            bid = next(iter(lay))
            tag = lay[bid].tags[0]
            gt = np.array(f.truth["bricks"][bid]["T_cam_brick"])
            T_tag = raw_pose(det, gray(color), tag)
            T_raw = None if T_tag is None else T_tag @ np.linalg.inv(tag.T_brick_tag)
            res = PropTracker(lay).track(fr)[bid]
            full = PropTracker(lay, fuse_depth="full").track(fr)[bid]
            found["raw"] += T_raw is not None
            found["waldo"] += res.status == "tracked"
            if res.status == "tracked":
                alone.append(_err(res.T_cam_brick, gt)[1])
            T1 = raw_pose(det1, gray(color), tag)
            d1["found"] += T1 is not None
            if T1 is not None and res.status == "tracked":
                d1["raw"].append(_err(T1 @ np.linalg.inv(tag.T_brick_tag), gt)[1])
                d1["waldo"].append(_err(res.T_cam_brick, gt)[1])
            if T_raw is None or res.status != "tracked":
                continue
            (a, b), (c, e) = _err(T_raw, gt), _err(res.T_cam_brick, gt)
            et["raw"].append(a), er["raw"].append(b), et["waldo"].append(c), er["waldo"].append(e)
            if full.status == "tracked":
                er["full"].append(_err(full.T_cam_brick, gt)[1])
            cpx = np.asarray(f.truth["bricks"][bid]["tags"]["0"]["corners_px"])
            sizes.append((float(np.max(np.linalg.norm(cpx - np.roll(cpx, 1, axis=0), axis=1))), b, e))
        print(f"  {name:20s} {found['raw']:>7d}/{found['waldo']:<3d}/{n_per:<3d} | {'':18s} {_pct(er['raw']):>11s} "
              f"{_pct(er['waldo']):>11s} {_pct(er['full']):>12s} | {'':18s} {_pct(et['raw']):>11s} "
              f"{_pct(et['waldo']):>11s} | d1 {d1['found']:2d} R {_pct(d1['raw'])} {_pct(d1['waldo'])} "
              f"| waldo, all its frames: R {_pct(alone)}")
    return sizes


def bench_tag_size(sizes, n_per):
    """Rotation error against the tag's size in pixels (the frames above plus a sweep of 44.8 mm tags)."""
    from waldo.capture.tags.detect import gray
    from waldo.capture.tags.size import MIN_TAG_PX
    det = _raw_detector()
    rng = np.random.default_rng(15)
    for i in range(6 * n_per):
        d = float(rng.uniform(0.4, 2.4))
        sc = scene_from_dict(random_scene(rng, d, float(rng.uniform(0, 60)), seed=900 + i))
        with SceneRenderer(sc) as r:
            f = r.frame(0)
        fr = RGBDFrame(f.color, f.depth, 0.0, 0, INTR)
        lay = layout_from_dict(layout_dict(sc))
        tag = lay["large1"].tags[0]
        gt = np.array(f.truth["bricks"]["large1"]["T_cam_brick"])
        cpx = f.truth["bricks"]["large1"]["tags"]["0"]["corners_px"]
        if cpx is None:
            continue
        cpx = np.asarray(cpx)
        px = float(np.max(np.linalg.norm(cpx - np.roll(cpx, 1, axis=0), axis=1)))
        T_tag = raw_pose(det, gray(f.color), tag)
        res = PropTracker(lay).track(fr)["large1"]
        b = np.nan if T_tag is None else _err(T_tag @ np.linalg.inv(tag.T_brick_tag), gt)[1]
        e = np.nan if res.status != "tracked" else _err(res.T_cam_brick, gt)[1]
        sizes.append((px, b, e))
    print(f"  {'tag edge px':12s} {'frames':>6s} {'found raw':>9s} {'found waldo':>11s} | R err deg med/p90 "
          f"{'raw':>11s} {'waldo':>11s}   (MIN_TAG_PX = {MIN_TAG_PX:.0f})")
    a = np.array(sizes, float)
    for lo, hi in ((0, 15), (15, 20), (20, 25), (25, 30), (30, 40), (40, 60), (60, 999)):
        m = (a[:, 0] >= lo) & (a[:, 0] < hi)
        if not m.any():
            continue
        raw, wal = a[m, 1], a[m, 2]
        both = np.isfinite(raw) & np.isfinite(wal)
        print(f"  {lo:3.0f}-{hi:<8.0f} {int(m.sum()):6d} {int(np.isfinite(raw).sum()):9d} "
              f"{int(np.isfinite(wal).sum()):11d} | {'':17s} {_pct(raw[both]):>11s} {_pct(wal[both]):>11s}")


def _four_brick_doc(hidden, n_frames, seed):
    """Four tagged large motors side by side at 0.7-0.9 m, drifting; ``hidden`` of them behind the camera."""
    rng = np.random.default_rng(seed)
    base = random_scene(rng, 0.8, 10.0, seed=seed)
    bricks = []
    for j, (x, y) in enumerate(((-0.15, -0.08), (0.15, -0.08), (-0.15, 0.1), (0.15, 0.1))):
        b = random_scene(rng, float(rng.uniform(0.7, 0.9)), float(rng.uniform(0, 40)), seed=seed,
                         brick={"type": "large", "mounts": [{"face": "left", "studs": [7, 7]}],
                                "tags": [{"id": j, "face": "left", "size": 0.0448}]})["bricks"][0]
        b["position"] = [x, y, b["position"][2]] if j >= hidden else [x, y, -3.0]
        b["motion"] = {"velocity": list(rng.normal(0, 0.05, 3)), "angular_velocity_deg": list(rng.normal(0, 10, 3))}
        bricks.append(b)
    base["bricks"] = bricks
    base["frames"] = n_frames
    return base


def bench_hidden(n_frames, runs=2):
    """Per-frame cost of streaming tracking with 0, 1, 2 of 4 bricks hidden, and raw pupil on the same frames."""
    from waldo.capture.tags.detect import gray
    det = _raw_detector()
    full_lay = layout_from_dict(layout_dict(scene_from_dict(_four_brick_doc(0, 1, 31))))
    print(f"  {'bricks hidden':14s} {'Waldo tracker (streaming) ms':>40s} | {'raw pupil d2 whole frame ms':>40s} "
          f"| tracked")
    for hidden in (0, 1, 2):
        sc = scene_from_dict(_four_brick_doc(hidden, n_frames, 31))
        with SceneRenderer(sc) as r:
            frames = [RGBDFrame(f.color, f.depth, f.timestamp, k, INTR) for k, f in
                      ((k, r.frame(k)) for k in range(n_frames))]
        tw, tr_, ok = np.zeros((runs, n_frames - 1)), np.zeros((runs, n_frames - 1)), 0
        for k in range(runs):
            tracker = PropTracker(full_lay)
            tracker.track(frames[0])
            for j, fr in enumerate(frames[1:]):
                t0 = time.perf_counter()
                res = tracker.track(fr)
                tw[k, j] = 1000 * (time.perf_counter() - t0)
                g = gray(fr.color)
                t0 = time.perf_counter()
                det.detect(g)
                tr_[k, j] = 1000 * (time.perf_counter() - t0)
                if k == 0:
                    ok += sum(p.status == "tracked" for p in res.values())
        print(f"  {hidden:<14d} {_stats(tw):>40s} | {_stats(tr_):>40s} | {ok}/{(n_frames - 1) * (4 - hidden)}")


def side_by_side(n_per=12):
    cpu = _pin()
    print(f"pinned to CPU {cpu}; load average at start {os.getloadavg()[0]:.2f} {os.getloadavg()[1]:.2f}")
    print(f"Waldo vs raw pupil-apriltags (quad_decimate 2 + IPPE), same frames, correlated Kinect v1 depth "
          f"noise (9x9 px window); {n_per} frames per condition, single-brick scenes, a fresh tracker per frame")
    sizes = bench_conditions(n_per)
    print("rotation error against the tag's black-square edge in pixels (the frames above + 44.8 mm tags "
          "at 0.4-2.4 m):")
    bench_tag_size(sizes, n_per)
    print("per-frame cost, 4 bricks, 30 frames streaming (frames 1..), ms:")
    bench_hidden(30)
    print(f"load average at end {os.getloadavg()[0]:.2f} {os.getloadavg()[1]:.2f}")


def main(n=30, runs=3, n_frames=4):
    cpu = _pin()
    print(f"pinned to CPU {cpu}; load average at start {os.getloadavg()[0]:.2f} {os.getloadavg()[1]:.2f}")
    scenes, t_render = _scenes(n, n_frames)
    print(f"scenes: {n} single-brick scenes x {n_frames} frames 640x480 at 30 fps, 0.5-1.5 m, tilt 0-60 deg, "
          f"Kinect v1 noise on; {runs} timing runs")
    print(f"render (colour 2x supersampled + depth + noise + truth)  {_stats([t_render])}")
    print("detect + bundle pose, ms per frame:")
    bench_detect(scenes, runs)
    print("full track, ms per frame:")
    bench_track(scenes, runs)
    bench_icp(scenes, runs)
    print(f"load average at end {os.getloadavg()[0]:.2f} {os.getloadavg()[1]:.2f}")


if __name__ == "__main__":
    if sys.argv[1:2] == ["side-by-side"]:
        side_by_side(*[int(x) for x in sys.argv[2:3]])
    else:
        main(*[int(x) for x in sys.argv[1:4]])
