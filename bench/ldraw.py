"""Benchmark: the LDraw reader and renderer (render/ldraw).

Flattening: each EV3 part and a few Technic parts from a fresh library (no disk cache),
the same again in the same process (memory cache), and in a new library with the disk
cache warm.  Drawing: a 59-part prop-like model (EV3 brick, two large motors, a medium
motor, 20 beams, 25 pins, 10 axles; 137 k triangles) at 640x480 with 2x supersampling:
the first picture (uploads every part) apart from the next ones, each with one part
highlighted and the rest faded as a booklet step does, and the id pass (masks).
Timings are taken ``R`` times (see bench/timing.py for the columns); the process pins
itself to one CPU (``WALDO_BENCH_CPU``, default the last allowed), so llvmpipe's threads share
it.  Pictures also print the process's CPU time (every thread), which other load on the
machine inflates far less than the wall clock.
Run: ``.venv/bin/python bench/ldraw.py [R runs]``.
"""
from __future__ import annotations

import os
import sys
import tempfile
import time
from pathlib import Path

sys.path[0] = str(Path(__file__).resolve().parents[1])

import numpy as np  # noqa: E402

from bench.timing import ms_stats as _stats, pin_one_core as _pin  # noqa: E402

from waldo.render.ldraw import Library, LDrawMissing  # noqa: E402
from waldo.render.ldraw.draw import fit_camera, render_ids, render_placements  # noqa: E402

PARTS = ["95646", "95658", "99455", "95652", "99380", "95648", "32524", "2780", "3706"]


def _at(x, y, z, R=np.eye(3)):
    M = np.eye(4)
    M[:3, :3], M[:3, 3] = R, (x, y, z)
    return M


def model():
    """A 59-part model shaped like a prop: brick, motors, beams, pins, axles."""
    Ry = np.array([[0, 0, 1], [0, 1, 0], [-1, 0, 0.0]])
    pl = [("95646", 71, _at(0, -200, 0)), ("95658", 71, _at(0, 0, 0)), ("95658", 71, _at(200, 0, 0, Ry)),
          ("99455", 71, _at(-200, 0, 0))]
    pl += [("32524", 15 if i % 2 else 0, _at(40 * (i % 10) - 200, 100 + 20 * (i // 10), 0, Ry)) for i in range(20)]
    pl += [("2780", 0, _at(20 * i - 240, 150, 40)) for i in range(25)]
    pl += [("3706", 72, _at(-200 + 40 * i, 200, -60, Ry)) for i in range(10)]
    return pl


def main(runs=5):
    cpu = _pin()
    try:
        root = Library(disk_cache=False).root
    except LDrawMissing as e:
        print(f"ldraw benchmark skipped: {e}")
        return
    print(f"LDraw benchmark: library {root}, CPU {cpu}")
    with tempfile.TemporaryDirectory() as tmp:
        os.environ["WALDO_LDRAW_CACHE"] = tmp
        lib = Library(root)
        cold = {}
        for n in PARTS:
            t0 = time.perf_counter()
            p = lib.part(n)
            cold[n] = (1000 * (time.perf_counter() - t0), len(p.triangles), len(p.connections))
        t0 = time.perf_counter()
        lib.part("95658")
        again = 1000 * (time.perf_counter() - t0)
        warm = Library(root)
        t0 = time.perf_counter()
        for n in PARTS:
            warm.part(n)
        disk = 1000 * (time.perf_counter() - t0)
    for n, (ms, tris, conns) in cold.items():
        print(f"  flatten {n:>6}.dat  {ms:7.1f} ms  ({tris} triangles, {conns} connection points)")
    print(f"  all {len(PARTS)} parts: flatten {sum(v[0] for v in cold.values()):.0f} ms | from the disk cache "
          f"{disk:.0f} ms | 95658 again in the same process {again:.3f} ms")
    pl = model()
    ntri = sum(len(lib.part(p[0]).triangles) for p in pl)
    K, T = fit_camera(lib, pl, 640, 480)
    t0 = time.perf_counter()
    render_placements(lib, pl, K, T, 640, 480)
    first = 1000 * (time.perf_counter() - t0)
    render_placements(lib, pl, K, T, 640, 480, edges=False)
    pics, bare, cpu_pics, cpu_bare = (np.zeros((runs, 10)) for _ in range(4))
    ids = np.zeros((runs, 3))
    for k in range(runs):
        for i in range(10):
            for out, cpu, edges in ((pics, cpu_pics, True), (bare, cpu_bare, False)):
                t0, c0 = time.perf_counter(), time.process_time()
                render_placements(lib, pl, K, T, 640, 480, highlight=[i + 4], fade=range(i + 4), edges=edges)
                out[k, i] = 1000 * (time.perf_counter() - t0)
                cpu[k, i] = 1000 * (time.process_time() - c0)
        for i in range(3):
            t0 = time.perf_counter()
            render_ids(lib, pl, K, T, 640, 480)
            ids[k, i] = 1000 * (time.perf_counter() - t0)
    nedge = sum(len(lib.part(p[0]).edges) for p in pl)
    print(f"  draw {len(pl)} parts ({ntri} triangles, {nedge} edge lines) 640x480 ss2: first picture {first:.0f} ms "
          f"(uploads); then ms per picture {_stats(pics)}; CPU ms (all threads) median {np.median(cpu_pics):.1f}")
    print(f"  the same without edge lines: ms per picture {_stats(bare)}; CPU ms median {np.median(cpu_bare):.1f}")
    print(f"  id pass (masks) 640x480: ms {_stats(ids)}")


if __name__ == "__main__":
    main(*[int(a) for a in sys.argv[1:2]])
