"""Headless screenshots of the assistant's three stages (``make demo``): Debian's chromium via Playwright.

The lamp's prop is rendered being built (step 2: its medium motor's ghost on the tracked base), then off
its rest pose (the rest-pose arrows), then posing; the simulated brick reports the ports.
"""
from __future__ import annotations

import shutil
import time
from pathlib import Path

CHROMIUM = "/usr/bin/chromium"


def write_screenshots(plan, out_dir) -> list:
    """Write ``assist-assembly.png``, ``assist-alignment.png``, ``assist-posing.png`` to ``out_dir``;
    returns the paths (empty, with a message, when chromium or playwright is missing)."""
    try:
        from playwright.sync_api import sync_playwright
    except ImportError:
        print("waldo: playwright is not installed; no assistant screenshots")
        return []
    if not shutil.which(CHROMIUM):
        print(f"waldo: {CHROMIUM} is missing (tools/install-apt.sh installs it); no assistant screenshots")
        return []
    from .rig import AssistantRig
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    paths = []
    with AssistantRig(plan, session={"advance_s": 0.3}) as rig, sync_playwright() as p:
        b = p.chromium.launch(executable_path=CHROMIUM, args=["--no-sandbox"])
        page = b.new_context(bypass_csp=True, viewport={"width": 1280, "height": 600}).new_page()
        page.goto(rig.url)
        page.wait_for_function("window.waldo && window.waldo.state && window.waldo.state.step === 2",
                               timeout=30000)

        def shot(name):
            f = page.evaluate("window.waldo.frame")
            page.wait_for_function(f"window.waldo.frame > {f + 2}", timeout=10000)
            path = out / f"assist-{name}.png"
            page.screenshot(path=str(path))
            paths.append(path)
        shot("assembly")
        angles = {"medium1": 12.0, "large2": -15.0, "large3": 30.0, "large1": 35.0}
        rig.call("show", upto=None, angles=angles)
        for port, v in plan["ports"].items():
            if v:
                rig.call("plug", **{port: v["type"]})
        rig.call("set", **{s["port"]: angles.get(s["brick"], 0.0) for s in plan["steps"] if s.get("port")})
        rig.call("action", name="stage", args={"name": "alignment"})
        time.sleep(0.5)
        shot("alignment")
        rig.call("action", name="stage", args={"name": "posing"})
        time.sleep(0.3)
        shot("posing")
        b.close()
    return paths
