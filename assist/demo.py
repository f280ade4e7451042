"""``make demo``: map the bundled example characters and print their configurations.

The Drone of the paper's Fig. 3 with its Fig. 6 elements, the desk lamp of
Fig. 2 with the dyno kit, and a one-line summary for each Rigify metarig.  The
rig maps are written to ``out/`` (kept as ``.bak`` if already there).
"""
import os
import sys
import time

from waldo.assist.cli import main as waldo
from waldo.mapping.armature import load_armature
from waldo.mapping.elements import parse_elements
from waldo.mapping.options import MappingOptions
from waldo.mapping.solver import solve

ROOT = os.path.abspath(os.path.join(os.path.dirname(os.path.abspath(__file__)), ".."))


def _ex(*p):
    return os.path.join(ROOT, "examples", *p)


def main():
    out = os.path.relpath(os.path.join(ROOT, "out"))
    os.makedirs(out, exist_ok=True)
    print("=== Drone (paper Fig. 3/6): 3 large + 1 medium motor, 1 ultrasonic, the hip ===\n")
    rc = waldo(["map", _ex("drone.json"), "--elements", "3xlarge,1xmedium,1xultrasonic,hip",
                "-o", os.path.join(out, "drone.rigmap.json"), "--png", os.path.join(out, "drone.png")])
    print("\n--- its candidate decompositions ---")
    rc |= waldo(["map", _ex("drone.json"), "--elements", "3xlarge,1xmedium,1xultrasonic,hip", "--decompositions"])
    print("\n=== Desk lamp (paper Fig. 2): 3 large + 1 medium motor and the hip ===\n")
    rc |= waldo(["map", _ex("lamp.json"), "--elements", "3xlarge,1xmedium,hip",
                 "-o", os.path.join(out, "lamp.rigmap.json"), "--png", os.path.join(out, "lamp.png")])
    print("\n=== Building the lamp's prop: step-by-step booklet ===\n")
    rc |= waldo(["assemble", os.path.join(out, "lamp.rigmap.json"), "--armature", _ex("lamp.json"),
                 "-o", os.path.join(out, "lamp-booklet")])
    print("\n=== Rigify metarigs shipped with Blender, dyno kit (3xlarge,1xmedium,hip) ===")
    el = parse_elements("3xlarge,1xmedium,hip")
    for rig in ("basic_human", "basic_quadruped", "shark", "horse", "bird", "human", "cat", "wolf"):
        path = _ex("rigify", f"{rig}.json")
        if not os.path.exists(path):
            continue
        arm = load_armature(path)
        t = time.perf_counter()
        r = solve(arm, el, MappingOptions())
        dt = time.perf_counter() - t
        print(f"  {rig:<16}{len(arm.bones):>4} bones {arm.dof_count:>4} DOFs -> {len(r.configurations):>4} "
              f"configurations, cost {r.total_cost:8.2f}  ({dt * 1000:.0f} ms)")
    print("\n=== The assistant view (waldo assist), headless: the lamp's prop built, aligned, posed ===\n")
    import json
    from waldo.assist.assembly import make_plan
    from waldo.assist.assistant.shots import write_screenshots
    with open(os.path.join(out, "lamp.rigmap.json"), encoding="utf-8") as f:
        for path in write_screenshots(make_plan(json.load(f)), out):
            print(f"  {path}")
    print(f"\nrig maps, pictures (drone.png, lamp.png) and the lamp's assembly booklet (lamp-booklet/index.html) "
          f"written to {out}/")
    return rc


if __name__ == "__main__":
    sys.exit(main())
