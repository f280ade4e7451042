"""Benchmark: the skeleton tracker behind a chair (issue 13's occlusion target), over sensor-noise seeds.

A 1.75 m person at rest 2.6 m from the camera, a chair (seat 0.45 m, back to 0.9 m) 0.5 m in front of
them hiding the legs and a hand (the scene of ``tests/test_body_skeleton.py``'s furniture test), four
frames per noise seed, a fresh tracker per seed.  Prints, against the renderer's truth:

* the frames with a joint more than 15 cm off reported with a confidence above 0.5 (the target: none), and
  those joints;
* the share of all joints more than 15 cm off that are reported above 0.5;
* the joint errors: the upper body (hips to elbows, the head), the hip joints, all joints (median, p90).

Run: ``.venv/bin/python bench/body_occlusion.py [FIRST_SEED] [N_SEEDS] [panel]`` (default 32 36: seeds
32-67; the tests use 32-35; docs/body.md also reports 68-103, which nothing was tuned on).  ``panel``: a
scene nothing was tuned on, a board in front of a person holding an arm out (:func:`_scene`).
"""
from __future__ import annotations

import os

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import sys  # noqa: E402
from pathlib import Path  # noqa: E402

sys.path[0] = str(Path(__file__).resolve().parents[1])

import numpy as np  # noqa: E402

from waldo.capture.body.tracker import JOINTS, SkeletonTracker  # noqa: E402
from waldo.capture.rgbd.frames import Intrinsics, RGBDFrame  # noqa: E402
from waldo.render.body import BodyShape  # noqa: E402
from waldo.render.person import PersonRenderer, PersonScene, chair  # noqa: E402
from waldo.render.poses import LIBRARY, place  # noqa: E402

INTR = Intrinsics(525.0, 525.0, 320.0, 240.0, 640, 480)
SCENE_INTR = {"fx": 525.0, "fy": 525.0, "cx": 320.0, "cy": 240.0, "width": 640, "height": 480}
UPPER = [JOINTS.index(n) for n in ("Hip", "Spine", "Shoulder", "Head", "Shoulder.L", "Shoulder.R", "Elbow.L",
                                   "Elbow.R")]
HIPS = [JOINTS.index("Hip.L"), JOINTS.index("Hip.R")]


def _scene(kind, seed, frames):
    """The test's chair, or (``panel``) a 1 m wide, 0.8 m high board 0.6 m in front of a person 2.9 m away
    who holds the right arm out to the side (a desk's modesty panel hiding the legs and the left hand)."""
    if kind == "chair":
        poses, furniture, wall = [place(LIBRARY["rest"], 0.1, 2.6)] * frames, chair(-0.05, 2.1), 3.6
    else:
        poses, wall = [place(LIBRARY["raise_side_R"], 0.0, 2.9)] * frames, 3.9
        furniture = [((1.0, 0.05, 0.8), (0.1, 2.3, 0.4), 0.0)]
    return PersonScene(poses, model=BodyShape(), camera_height=1.0, pitch_deg=0.0, wall_y=wall, seed=seed,
                       intrinsics=dict(SCENE_INTR), furniture=furniture)


def main(first=32, n_seeds=36, frames=4, kind="chair"):
    bad_frames, wrong, errs, listed = 0, [], [], []
    for seed in range(first, first + n_seeds):
        sc = _scene(kind, seed, frames)
        tr = SkeletonTracker(smooth=False)
        with PersonRenderer(sc) as r:
            for k in range(frames):
                f = r.frame(k)
                e = tr.update(RGBDFrame(f.color, f.depth, f.timestamp, k, INTR))
                if e.status != "tracked":
                    print(f"  seed {seed} frame {k}: {e.status} ({e.reason})")
                    continue
                err = np.linalg.norm(e.raw_user - np.array(f.truth["body"]["joints_user"]), axis=1)
                errs.append(err)
                off = err > 0.15
                wrong += list(e.confidence[off])
                hi = off & (e.confidence > 0.5)
                if hi.any():
                    bad_frames += 1
                    listed.append((seed, k, [(JOINTS[j], round(100 * float(err[j])), round(float(e.confidence[j]), 2))
                                             for j in np.flatnonzero(hi)]))
        print(f"  seed {seed}: {len(errs)} frames so far, {bad_frames} with a joint >15 cm off above 0.5", flush=True)
    E, wrong = 100 * np.array(errs), np.array(wrong)
    print(f"\nbehind a {kind}, noise seeds {first}-{first + n_seeds - 1}, {len(E)} frames:")
    print(f"frames with a joint more than 15 cm off at a confidence above 0.5: {bad_frames} of {len(E)}")
    for seed, k, js in listed:
        print(f"  seed {seed} frame {k}: " + ", ".join(f"{n} {c} cm at {q}" for n, c, q in js))
    print(f"joints more than 15 cm off: {len(wrong)}, of which above 0.5: {int(np.sum(wrong > 0.5))} "
          f"({100 * np.mean(wrong > 0.5) if len(wrong) else 0.0:.1f} %)")
    for name, cols in (("upper body", UPPER), ("hip joints", HIPS), ("all joints", slice(None))):
        print(f"{name}: error median {np.median(E[:, cols]):.1f} cm, p90 {np.percentile(E[:, cols], 90):.1f} cm")


if __name__ == "__main__":
    a = [int(v) for v in sys.argv[1:3] if v.isdigit()]
    main(*a, kind="panel" if "panel" in sys.argv[1:] else "chair")
