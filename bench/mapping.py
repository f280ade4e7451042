"""Mapping speed and memory.

Cases, each in a fresh process pinned to one core:

* the Drone and every Rigify metarig with the dyno kit (3xlarge,1xmedium,hip)
  and the crocodile kit (2xlarge,1xultrasonic,hip);
* every metarig in NUI, NUI + P|O and NUI without symmetries (the Kinect
  skeleton's capacity of 27 DOFs per partition);
* the shark with a many-channel kit (8xlarge,8xmedium,4xgyro,hip);
* generated chains of 1000 and 10 000 bones (3 rotations each, dyno kit):
  load time, then solve time (or the clean refusal);
* the whole ``waldo map`` process on the Drone, start-up and imports included
  (median of 5 runs).

Columns: cold time (first solve in the process) as wall and CPU time, median
of 3 further solves (small cases only), peak resident memory of the process
(ru_maxrss) next to its resident memory after imports.  The targets are judged
on CPU time, which a busy shared machine inflates far less than wall time (on
an idle core the two agree).  Targets (issues 2 and 11): Drone < 50 ms;
metarigs, NUI variants and the many-channel shark < 2 s and < 1 GB; 1000-bone
chain < 2 s; 10 000-bone chain loads < 1 s and solves or refuses < 10 s; the
Drone's whole ``waldo map`` process < 250 ms.

    .venv/bin/python bench/mapping.py [--json] [--only SUBSTRING]
"""
import json
import os
import statistics
import subprocess
import sys
import tempfile
import time

ROOT = os.path.join(os.path.dirname(os.path.abspath(__file__)), "..")
RIGS = ("basic_human", "basic_quadruped", "shark", "horse", "bird", "human", "cat", "wolf")
DYNO, CROC = "3xlarge,1xmedium,hip", "2xlarge,1xultrasonic,hip"
# (label, armature, kit, options, target seconds, warm repeats)
CASES = [("drone", "drone", "3xlarge,1xmedium,1xultrasonic,hip", {}, 0.05, 3)]
CASES += [(f"{r} {k}", f"rigify/{r}", k, {}, 2.0, 3) for r in RIGS for k in (DYNO, CROC)]
CASES += [(f"{r} NUI{name}", f"rigify/{r}", "", dict(mode="nui", **o), 2.0, 0)
          for r in RIGS for name, o in (("", {}), (" P|O", {"po": True}), (" no-sym", {"symmetry": False}))]
CASES += [("shark 8xlarge,8xmedium,4xgyro,hip", "rigify/shark", "8xlarge,8xmedium,4xgyro,hip", {}, 2.0, 0)]
CASES += [(f"chain {n}", f"chain:{n}", DYNO, {}, 2.0 if n <= 1000 else 10.0, 0) for n in (1000, 10000)]

CHILD = r"""
import os, sys, time, resource, json, statistics
os.sched_setaffinity(0, {min(os.sched_getaffinity(0))})
sys.path.insert(0, sys.argv[1])
from waldo.mapping.armature import load_armature
from waldo.mapping.elements import parse_elements
from waldo.mapping.errors import MappingError
from waldo.mapping.options import MappingOptions
from waldo.mapping.solver import solve
path, kit, opts, reps = sys.argv[2], sys.argv[3], json.loads(sys.argv[4]), int(sys.argv[5])
base = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
t, c = time.perf_counter(), time.process_time()
arm = load_armature(path)
load, load_cpu = time.perf_counter() - t, time.process_time() - c
o = MappingOptions(**opts)
el = parse_elements(kit, o.mode)
refused = None
t, c = time.perf_counter(), time.process_time()
try:
    r = solve(arm, el, o)
except MappingError as e:
    refused, r = str(e), None
cold, cold_cpu = time.perf_counter() - t, time.process_time() - c
warm = []
for _ in range(reps if r else 0):
    t = time.perf_counter(); solve(arm, el, o); warm.append(time.perf_counter() - t)
peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
print(json.dumps({"bones": len(arm.bones), "dofs": arm.dof_count, "configs": len(r.configurations) if r else 0,
                  "cost": r.total_cost if r else None, "refused": refused, "load_s": load, "cold_s": cold,
                  "load_cpu_s": load_cpu, "cold_cpu_s": cold_cpu,
                  "median_s": statistics.median(warm) if warm else None, "bounded": bool(r and r.notes and any(
                      "bounded" in n for n in r.notes)), "base_mb": base / 1024, "peak_mb": peak / 1024}))
"""


def chain(n, folder):
    """A chain of n bones, each rotating freely on three axes (quaternion, connected)."""
    path = os.path.join(folder, f"chain{n}.json")
    bones = [{"name": f"b{i}", "parent": f"b{i - 1}" if i else None, "head": [0, 0.1 * i, 0],
              "tail": [0, 0.1 * (i + 1), 0], "use_connect": bool(i)} for i in range(n)]
    with open(path, "w", encoding="utf-8") as f:
        json.dump({"format": "waldo-armature", "version": 1, "name": f"chain{n}", "bones": bones}, f)
    return path


def whole_process(runs=5, cmd=None):
    """Median wall and CPU (user + system) time of `waldo map examples/drone.json` as a fresh process."""
    cmd = cmd or [sys.executable, "-m", "waldo.assist.cli", "map", os.path.join(ROOT, "examples", "drone.json")]
    walls, cpus = [], []
    for _ in range(runs):
        before = os.times()
        t = time.perf_counter()
        subprocess.run(cmd, cwd=ROOT, capture_output=True, check=True)
        walls.append(time.perf_counter() - t)
        after = os.times()
        cpus.append(after.children_user - before.children_user + after.children_system - before.children_system)
    return statistics.median(walls), statistics.median(cpus)


def main():
    only = sys.argv[sys.argv.index("--only") + 1] if "--only" in sys.argv else ""
    env = dict(os.environ, OMP_NUM_THREADS="1", OPENBLAS_NUM_THREADS="1", MKL_NUM_THREADS="1")
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        for label, rig, kit, opts, target_s, reps in CASES:
            if only not in label:
                continue
            path = chain(int(rig[6:]), tmp) if rig.startswith("chain:") else os.path.join(ROOT, "examples", rig + ".json")
            out = subprocess.run([sys.executable, "-c", CHILD, ROOT, path, kit, json.dumps(opts), str(reps)],
                                 capture_output=True, text=True, env=env)
            if out.returncode:
                print(out.stderr, file=sys.stderr)
                sys.exit(1)
            row = json.loads(out.stdout)
            row.update(case=label, kit=kit, target_s=target_s)
            load_ok = row["load_cpu_s"] < 1.0 if rig == "chain:10000" else True
            row["ok"] = row["cold_cpu_s"] < target_s and row["peak_mb"] < 1024 and load_ok
            rows.append(row)
            what = f"{row['configs']:>4} configs" if not row["refused"] else "refused: " + row["refused"][:60]
            med = f"median {row['median_s'] * 1000:7.1f} ms  " if row["median_s"] is not None else ""
            print(f"{label:<36}{row['bones']:>6} bones  load {row['load_s'] * 1000:6.0f} ms (cpu "
                  f"{row['load_cpu_s'] * 1000:5.0f})  solve {row['cold_s'] * 1000:6.0f} ms (cpu "
                  f"{row['cold_cpu_s'] * 1000:6.0f})  {med}peak {row['peak_mb']:5.0f} MB "
                  f"(after imports {row['base_mb']:3.0f})  {what}{'  [bounded walk]' if row['bounded'] else ''}  "
                  f"{'ok' if row['ok'] else 'OVER TARGET'}", flush=True)
    if not only or "process" in only:
        t, cpu = whole_process()
        ok = cpu < 0.25
        base = {what: whole_process(cmd=[sys.executable, "-c", code]) for what, code in
                (("python", "pass"), ("python + numpy", "import numpy"),
                 ("python + mapping", "import mapping.solver, mapping.rigmap, mapping.armature"))}
        rows.append({"case": "waldo map drone (whole process)", "wall_s": t, "cpu_s": cpu, "ok": ok,
                     "baselines": {k: {"wall_s": w, "cpu_s": c} for k, (w, c) in base.items()}})
        print(f"{'waldo map drone, whole process':<36}median of 5: {t * 1000:.0f} ms (cpu {cpu * 1000:.0f} ms)  "
              f"{'ok' if ok else 'OVER TARGET'}")
        print("    for scale, fresh processes doing only: " + ", ".join(
            f"{k} {w * 1000:.0f} ms (cpu {c * 1000:.0f})" for k, (w, c) in base.items()))
    if "--json" in sys.argv:
        print(json.dumps(rows, indent=1))
    print(f"{sum(r['ok'] for r in rows)}/{len(rows)} cases within target (one core, CPU time; load average "
          f"{os.getloadavg()[0]:.1f} on {os.cpu_count()} cores)")


if __name__ == "__main__":
    main()
