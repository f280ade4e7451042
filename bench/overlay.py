"""Where the assistant draws the character's bones, against where the renderer's truth puts them (pixels).

The alignment and posing stages draw each bone from the brick's tracked pose (``T_cam_brick`` times the
bone's head and tail points in the brick's frame, assist/assistant/engine.py ``_bones``); a rotation error
of the brick moves the far end of a 0.2 m bone most.  This bench renders the lamp's prop (640x480, Kinect
noise) with its motors turned off rest, from several camera poses at arm's length, and tracks a run of
frames of each with the streaming tracker under each depth-fusion mode of
:class:`capture.tags.PropTracker` (``fuse_depth``: False = depth only picks the IPPE candidate; True =
position from depth, rotation from the corners; "rotate" = the 6-parameter fit with the reliability
weights).  It prints, per mode, the bone points' projection error (median, p90, max over points and
frames; the first result after a scene change left out, as the page's tests wait for settled results)
and the share beyond the 3 px that the browser tests allow.

Run: ``.venv/bin/python bench/overlay.py [--frames N]``.
"""
import argparse
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

ANGLES = {"medium1": 12.0, "large2": -15.0, "large3": 30.0, "large1": 35.0}
VIEWS = [(0.45, 30.0, 7), (0.6, 35.0, 7), (0.6, 25.0, 11), (0.75, 40.0, 13), (0.9, 35.0, 17)]
MODES = (False, True, "rotate")


def errors(plan, mode, frames):
    from waldo.assist.assistant.scenes import BuildScenes, SceneCamera
    from waldo.assist.assistant.tracking import track
    from waldo.capture.tags import PropTracker
    out = []
    for distance, tilt, seed in VIEWS:
        bs = BuildScenes(plan, distance=distance, tilt=tilt, seed=seed)
        cam = SceneCamera(bs.doc(built=bs.built_upto(2)), fps=0)
        tr = PropTracker(bs.layout(), fuse_depth=mode)
        for _ in range(3):                          # a stream already running, then the scene changes
            track(tr, cam.read())
        cam.show(bs.doc(built=None, angles=ANGLES))
        K, truth = cam.K, cam.truth
        for i in range(frames + 1):
            _d, poses = track(tr, cam.read())
            if i == 0:
                continue
            for b in plan["prop"]["bricks"]:
                T, tb = poses.get(b["id"]), truth["bricks"].get(b["id"])
                if T is None or tb is None or not tb["visible_px"]:
                    continue
                Tt = np.asarray(tb["T_cam_brick"])
                for p in b.get("points", []):
                    if p["at"] not in ("head", "tail"):
                        continue
                    P = np.asarray(p["position"])
                    a, t = K @ (T[:3, :3] @ P + T[:3, 3]), K @ (Tt[:3, :3] @ P + Tt[:3, 3])
                    out.append(float(np.linalg.norm(a[:2] / a[2] - t[:2] / t[2])))
    return np.array(out)


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--frames", type=int, default=12, help="tracking results per view")
    a = ap.parse_args()
    from timing import lamp_plan
    plan = lamp_plan()
    print(f"bone points drawn vs truth, {len(VIEWS)} views at {min(v[0] for v in VIEWS)}-"
          f"{max(v[0] for v in VIEWS)} m, {a.frames} results each, motors turned {ANGLES}")
    for mode in MODES:
        e = errors(plan, mode, a.frames)
        print(f"  fuse_depth={mode!s:<7} points {len(e):4d}: median {np.median(e):4.1f} px, p90 "
              f"{np.percentile(e, 90):4.1f} px, max {e.max():5.1f} px, beyond 3 px {100 * np.mean(e > 3):4.1f} %",
              flush=True)


if __name__ == "__main__":
    main()
