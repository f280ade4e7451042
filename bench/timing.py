"""Shared helpers of the benchmarks: one pinned core, how runs are summarised, the lamp's assembly plan."""
from __future__ import annotations

import os

import numpy as np


def pin_one_core():
    """Pin this process to one CPU (``WALDO_BENCH_CPU`` or the last allowed); returns its number."""
    cpus = sorted(os.sched_getaffinity(0))
    cpu = int(os.environ.get("WALDO_BENCH_CPU", cpus[-1]))
    os.sched_setaffinity(0, {cpu})
    return cpu


def ms_stats(runs):
    """``runs``: R x n milliseconds (R timing runs of n items) -> "median p90 min-of-runs" text."""
    a = np.asarray(runs, float)
    return (f"median {np.median(a):6.2f}  p90 {np.percentile(a, 90):6.2f}  "
            f"min-of-runs {np.median(a.min(axis=0)):6.2f}")


def lamp_plan() -> dict:
    """The assembly plan of the lamp (3 large motors, 1 medium, the hip) as ``waldo map`` and the planner make it."""
    import json
    import tempfile
    from pathlib import Path

    from waldo.assist.assembly import make_plan
    from waldo.assist.cli import main as waldo
    tmp = Path(tempfile.mkdtemp())
    root = Path(__file__).resolve().parents[1]
    waldo(["map", str(root / "examples" / "lamp.json"), "--elements", "3xlarge,1xmedium,hip", "-o",
           str(tmp / "lamp.rigmap.json")])
    return make_plan(json.loads((tmp / "lamp.rigmap.json").read_text()))
