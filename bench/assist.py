"""Assistant view: camera frame -> composited JPEG sent, -> displayed in Chromium (p50/p99), frames per second.

The assistant runs in a child process on a rendered scene of the lamp's prop (640x480, Kinect noise) with the
simulated brick; Debian's chromium shows the page.  Capture time is when the camera thread got the frame
(wall clock), sent when the JPEG was queued, displayed when the page drew it (``performance.timeOrigin +
performance.now()``, sent back with the frame id).  Run: ``.venv/bin/python bench/assist.py``.
"""
import json
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))


def main(seconds=6.0):
    from playwright.sync_api import sync_playwright

    from waldo.assist.assembly import make_plan
    from waldo.assist.assistant.rig import AssistantRig
    from waldo.assist.cli import main as waldo
    tmp = Path(tempfile.mkdtemp())
    root = Path(__file__).resolve().parents[1]
    waldo(["map", str(root / "examples" / "lamp.json"), "--elements", "3xlarge,1xmedium,hip", "-o",
           str(tmp / "lamp.rigmap.json")])
    plan = make_plan(json.loads((tmp / "lamp.rigmap.json").read_text()))
    for stage, fps in (("assembly", 60.0), ("alignment", 60.0), ("assembly", 30.0)):
        with AssistantRig(plan, fps=fps) as rig, sync_playwright() as p:
            if stage == "alignment":
                rig.call("show", upto=None, angles={"large3": 20.0, "large1": 25.0})
            rig.call("action", name="stage", args={"name": stage})
            b = p.chromium.launch(executable_path="/usr/bin/chromium", args=["--no-sandbox"])
            pg = b.new_context(bypass_csp=True).new_page()
            pg.goto(rig.url)
            pg.wait_for_function("window.waldo && window.waldo.shown > 5", timeout=20000)
            f0, t0 = rig.call("state")["state"]["frame"], time.perf_counter()
            time.sleep(seconds)
            st = rig.call("state")["state"]
            rate = (st["frame"] - f0) / (time.perf_counter() - t0)
            lat = rig.call("latency")
            b.close()
        sent = {int(k): v for k, v in lat["sent"].items() if int(k) > f0}
        shown = {int(k): v for k, v in lat["shown"].items() if int(k) in sent}
        s = np.array([(v[1] - v[0]) * 1000 for v in sent.values()])
        d = np.array([(shown[k] - sent[k][0]) * 1000 for k in shown])
        cam = f"camera at {fps:g} fps"
        print(f"assist {stage:<9} 640x480 ({cam}): {rate:5.1f} frames/s composited; capture->sent p50 "
              f"{np.percentile(s, 50):5.1f} ms p99 {np.percentile(s, 99):5.1f} ms; ->displayed p50 "
              f"{np.percentile(d, 50):5.1f} ms p99 {np.percentile(d, 99):5.1f} ms; shown {len(d)}/{len(s)}")


if __name__ == "__main__":
    main()
