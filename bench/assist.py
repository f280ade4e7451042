"""Assistant view: camera frame -> composited JPEG sent, -> displayed in Chromium (p50/p99), frames per second.

The assistant runs in a child process on a rendered scene of the lamp's prop (640x480, Kinect noise) with the
simulated brick; Debian's chromium shows the page.  Capture time is when the camera thread got the frame
(wall clock), sent when the JPEG was queued, displayed when the page drew it (``performance.timeOrigin +
performance.now()``, sent back with the frame id).  The assistant's process is pinned to one core (``--cpu``,
default 0; software EGL, llvmpipe, runs there too) and Chromium to another (``--browser-cpu``, default 1), as the
user's browser has its own; ``--browser-cpu -1`` lets it run where the system puts it, sharing the
assistant's core (a 2-core machine with nothing spare).

Besides the wall-clock figures (which move with the machine's load: the load average is printed), the CPU
time the assistant spent is printed per composited frame (compositing: the session thread and the GL
thread; tracking: per tracking result), which the load does not change much: 1000 / (compositing ms) is
the frame rate one free core would composite at, and what is left of that core goes to tracking.  Chromium's
CPU time (all its processes) is printed per frame it showed: on a 2-core machine the page and the
assistant share the cores, so what the page costs is latency too.
Run: ``.venv/bin/python bench/assist.py [--seconds S] [--cpu N] [--browser-cpu N]``.
"""
import argparse
import os
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

CHROMIUM = "/usr/bin/chromium"
RUNS = (("assembly", 60.0), ("alignment", 60.0), ("assembly", 30.0), ("alignment", 30.0))


def browser_cpu_s():
    """CPU seconds (user + system) of every Chromium process now running."""
    total = 0
    for p in Path("/proc").glob("[0-9]*"):
        try:
            if "chrom" not in (p / "comm").read_text():
                continue
            f = (p / "stat").read_text().rsplit(")", 1)[1].split()
        except OSError:
            continue
        total += int(f[11]) + int(f[12])
    return total / os.sysconf("SC_CLK_TCK")


def pinned_browser(cpu, folder):
    """A launcher for Debian's chromium that first pins itself (and so every process it starts) to ``cpu``."""
    if cpu < 0:
        return CHROMIUM
    path = Path(folder) / "chromium-on-one-core"
    path.write_text(f"#!{sys.executable}\nimport os, sys\nos.sched_setaffinity(0, {{{cpu}}})\n"
                    f"os.execv({CHROMIUM!r}, [{CHROMIUM!r}] + sys.argv[1:])\n")
    path.chmod(0o755)
    return str(path)


def one(plan, stage, fps, seconds, cpus, browser):
    from playwright.sync_api import sync_playwright

    from waldo.assist.assistant.rig import AssistantRig
    with AssistantRig(plan, fps=fps, cpus=cpus, session={"advance_s": 1e9}) as rig, sync_playwright() as p:
        if stage == "alignment":
            rig.call("show", upto=None, angles={"large3": 20.0, "large1": 25.0})
        else:
            rig.call("show", upto=2)
        rig.call("action", name="stage", args={"name": stage})
        if stage == "assembly":
            rig.call("action", name="next")          # step 2: the medium motor's ghost on the tracked base
        b = p.chromium.launch(executable_path=browser, args=["--no-sandbox"])
        pg = b.new_context(bypass_csp=True).new_page()
        pg.goto(rig.url)
        pg.wait_for_function("window.waldo && window.waldo.shown > 5", timeout=30000)
        s0, t0, load0, c0 = rig.call("state"), time.perf_counter(), os.getloadavg()[0], browser_cpu_s()
        time.sleep(seconds)
        s1, t1, c1 = rig.call("state"), time.perf_counter(), browser_cpu_s()
        lat = rig.call("latency")
        b.close()
    f0, f1 = s0["state"]["frame"], s1["state"]["frame"]
    frames, wall = f1 - f0, t1 - t0
    sent = {int(k): v for k, v in lat["sent"].items() if f0 < int(k) <= f1}
    shown = {int(k): v for k, v in lat["shown"].items() if int(k) in sent}
    s = np.array([(v[1] - v[0]) * 1000 for v in sent.values()])
    d = np.array([(shown[k] - sent[k][0]) * 1000 for k in shown])
    comp = 1000 * (s1["stats"]["cpu_s"] - s0["stats"]["cpu_s"]) / max(frames, 1)
    tr0, tr1 = s0["tracking"], s1["tracking"]
    results = tr1["results"] - tr0["results"]
    track = 1000 * (tr1["cpu_s"] - tr0["cpu_s"]) / max(results, 1)
    busy = (s1["cpu_s"] - s0["cpu_s"]) / wall
    print(f"assist {stage:<9} 640x480, camera {fps:g} fps, load {load0:.1f}: {frames / wall:5.1f} frames/s composited, "
          f"tracking {results / wall:4.1f}/s; capture->sent p50 {np.percentile(s, 50):5.1f} p99 "
          f"{np.percentile(s, 99):5.1f} ms; ->displayed p50 {np.percentile(d, 50):5.1f} p99 {np.percentile(d, 99):5.1f} ms"
          f" (shown {len(d)}/{len(s)}); CPU: compositing {comp:4.1f} ms/frame (one free core: "
          f"{1000 / max(comp, 1e-3):4.0f} frames/s), tracking {track:4.1f} ms/result, process {100 * busy:3.0f} % of a core; "
          f"Chromium {1000 * (c1 - c0) / max(len(d), 1):4.1f} ms/frame shown ({100 * (c1 - c0) / wall:3.0f} % of a core)",
          flush=True)


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--seconds", type=float, default=6.0)
    ap.add_argument("--cpu", type=int, default=0, help="the core the assistant runs on (-1: no pinning)")
    ap.add_argument("--browser-cpu", type=int, default=1,
                    help="the core Chromium runs on (-1: where the system puts it, sharing the assistant's)")
    a = ap.parse_args()
    from timing import lamp_plan
    plan = lamp_plan()
    print(f"uptime: {os.popen('uptime').read().strip()}")
    print(f"assistant on {'any core' if a.cpu < 0 else f'core {a.cpu}'}, Chromium on "
          f"{'any core' if a.browser_cpu < 0 else f'core {a.browser_cpu}'}")
    with tempfile.TemporaryDirectory() as tmp:
        browser = pinned_browser(a.browser_cpu, tmp)
        for stage, fps in RUNS:
            one(plan, stage, fps, a.seconds, None if a.cpu < 0 else [a.cpu], browser)
    print(f"uptime: {os.popen('uptime').read().strip()}")


if __name__ == "__main__":
    main()
