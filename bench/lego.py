"""Benchmark: the prop in real LEGO parts (assist/assembly/lego).

1. Prop generation for every configuration of the wolf (Rigify metarig, 190 bones) with the kit
   ``3xlarge,1xmedium,hip``: the block layout and tag panels of all 140 configurations, without the
   clearance search (target < 5 s in all).
2. The same with the clearance search (each block placed where its parts clear every other part at
   rest and over a quarter turn of each joint) for the lamp and the Drone: per configuration.
3. Booklet pictures: the lamp's step pictures in real part geometry at 640x480 (target < 100 ms each).
Pinned to one core (bench/timing.py); process CPU time printed beside the wall clock.
Run: ``.venv/bin/python bench/lego.py``.
"""
from __future__ import annotations

import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path[0] = str(ROOT)

from bench.timing import pin_one_core  # noqa: E402


def _rigmap(arm, kit, out):
    subprocess.run([sys.executable, "-m", "waldo.assist.cli", "map", str(ROOT / "examples" / arm), "--elements", kit,
                    "-o", str(out)], check=True, capture_output=True, cwd=ROOT)
    rm = json.loads(Path(out).read_text())
    a = json.loads((ROOT / "examples" / arm).read_text())
    return rm, {b["name"]: b["parent"] for b in a["bones"]}


def main():
    cpu = pin_one_core()
    from waldo.assist.assembly.lego import design_prop
    from waldo.assist.assembly.lego.clearance import block_checker
    from waldo.assist.assembly.lego.output import render_steps
    from waldo.assist.assembly.lego.solid import Solids
    from waldo.render.ldraw import Library, LDrawMissing
    print(f"LEGO prop benchmark (one core: cpu {cpu})")
    with tempfile.TemporaryDirectory() as tmp:
        rm, parents = _rigmap("rigify/wolf.json", "3xlarge,1xmedium,hip", Path(tmp) / "wolf.json")
        t0, c0 = time.perf_counter(), time.process_time()
        n = sum(len(design_prop(c, parents=parents).pieces) for c in rm["configurations"])
        dt, dc = time.perf_counter() - t0, time.process_time() - c0
        print(f"  wolf: {len(rm['configurations'])} configurations, {n} parts, no clearance search: "
              f"{dt:.2f} s wall, {dc:.2f} s CPU (target < 5 s)")
        try:
            lib = Library()
        except LDrawMissing as e:
            print(f"  (no LDraw library: {e}; skipping the rest)")
            return
        solids = Solids(lib)
        for arm, kit in (("lamp.json", "3xlarge,1xmedium,hip"), ("drone.json", "3xlarge,1xmedium,1xultrasonic,hip")):
            rm, parents = _rigmap(arm, kit, Path(tmp) / "r.json")
            for c in rm["configurations"]:
                design_prop(c, parents=parents, checker=block_checker(solids))        # warm the solids
                t0, c0 = time.perf_counter(), time.process_time()
                p = design_prop(c, parents=parents, checker=block_checker(solids))
                print(f"  {arm}:{c['name']}: {len(p.pieces)} parts with the clearance search: "
                      f"{time.perf_counter() - t0:.2f} s wall, {time.process_time() - c0:.2f} s CPU")
        rm, parents = _rigmap("lamp.json", "3xlarge,1xmedium,hip", Path(tmp) / "r.json")
        p = design_prop(rm["configurations"][0], parents=parents)
        render_steps(p, lib=lib)                                                     # upload once
        t0, c0 = time.perf_counter(), time.process_time()
        steps = render_steps(p, lib=lib)
        k = len(steps)
        print(f"  lamp booklet: {k} step pictures 640x480: {1000 * (time.perf_counter() - t0) / k:.0f} ms wall, "
              f"{1000 * (time.process_time() - c0) / k:.0f} ms CPU per picture (target < 100 ms)")


if __name__ == "__main__":
    main()
