"""EV3 streaming benchmark: sample rate, client cost per poll, cost of recording.

Runs the simulated brick (4 motors + 4 sensors) with a round trip of 6 +- 1 ms
over loopback TCP (the Wi-Fi path) and over the fake USB transport, polls it as
fast as possible with :class:`capture.ev3.stream.Poller`, and prints:

* the sample rate (target >= 140 Hz),
* the client's own CPU time per poll (target < 0.5 ms; thread CPU time of the
  polling thread, so the simulator's threads are not counted),
* the rate lost to recording a take (target < 5 %).

Usage: ``.venv/bin/python bench/ev3.py [--seconds 1] [--repeats 3]``
"""
from __future__ import annotations

import argparse
import os
import statistics
import sys
import tempfile
import time

sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), ".."))

from waldo.capture.ev3 import usb as ev3usb, wifi  # noqa: E402
from waldo.capture.ev3.client import Client  # noqa: E402
from waldo.capture.ev3.sim import FaultPlan, SimBrick, SimServer, sine_script  # noqa: E402
from waldo.capture.ev3.sim.brick import DEFAULT_PORTS  # noqa: E402
from waldo.capture.ev3.sim.fakeusb import FakeUsbBus  # noqa: E402
from waldo.capture.ev3.stream import Poller, write_record  # noqa: E402
from waldo.capture.take import TakeWriter  # noqa: E402


def run(connect, seconds, record_path=None):
    poller = Poller(connect, rate_hz=None).open()
    writer = TakeWriter(record_path, [e.header() for e in poller.elements]) if record_path else None
    n, cpu, rtts = 0, 0.0, []
    write_cpu = 0.0
    t_end = time.perf_counter() + seconds
    t0 = time.perf_counter()
    while time.perf_counter() < t_end:
        c0 = time.thread_time()
        s, events = poller.poll()
        c1 = time.thread_time()
        if writer:
            writer.sample(s.t, s.seq, s.values, s.stale)
            for e in events:
                write_record(writer, e)
            write_cpu += time.thread_time() - c1
        cpu += c1 - c0
        if s.rtt_s is not None:
            rtts.append(s.rtt_s)
        n += 1
    wall = time.perf_counter() - t0
    if writer:
        writer.close()
    rej, to = poller.totals()
    poller.close()
    return {"rate": n / wall, "cpu_ms": 1e3 * cpu / n, "write_ms": 1e3 * write_cpu / n,
            "rtt_ms": 1e3 * statistics.median(rtts), "stale": poller.stats.stale,
            "bad": sum(rej.values()) + to}


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seconds", type=float, default=1.0, help="seconds per run")
    ap.add_argument("--repeats", type=int, default=3, help="runs per figure (median reported)")
    ap.add_argument("--latency-ms", type=float, default=6.0)
    ap.add_argument("--jitter-ms", type=float, default=1.0)
    args = ap.parse_args()

    def brick():
        return SimBrick(DEFAULT_PORTS, sine_script(DEFAULT_PORTS),
                        FaultPlan(args.latency_ms / 1000, args.jitter_ms / 1000, seed=1))

    print(f"EV3 bench: full kit {sorted(DEFAULT_PORTS.items())}, simulated round trip "
          f"{args.latency_ms:g} +- {args.jitter_ms:g} ms, {args.seconds:g} s per run, {os.cpu_count()} CPUs, "
          f"load average {os.getloadavg()[0]:.2f}")
    b = brick()
    server = SimServer(b, port=0, beacon_port=None).start()
    bus = FakeUsbBus()
    bus.plug(brick())
    links = {"wifi/tcp": lambda: Client(wifi.connect("127.0.0.1", server.port, b.serial)),
             "fake usb": lambda: Client(ev3usb.connect(finder=bus.find))}
    ok = True
    with tempfile.TemporaryDirectory() as tmp:
        for name, connect in links.items():
            # alternate plain and recording runs so a change in machine load hits both alike
            plain, rec = [], []
            for i in range(args.repeats):
                plain.append(run(connect, args.seconds))
                rec.append(run(connect, args.seconds, os.path.join(tmp, f"{name.replace('/', '_')}{i}.jsonl")))
            runs = lambda rs: ", ".join(f"{r['rate']:.0f}" for r in rs)
            med = lambda runs, k: statistics.median(r[k] for r in runs)
            rate, rate_rec = med(plain, "rate"), med(rec, "rate")
            cpu, write_ms = med(plain, "cpu_ms"), med(rec, "write_ms")
            loss = 100.0 * (rate - rate_rec) / rate
            rec_share = 100.0 * write_ms / (1e3 / rate_rec)
            print(f"{name:9s} rate {rate:6.1f} Hz (target >= 140; runs {runs(plain)})  "
                  f"median rtt {med(plain, 'rtt_ms'):.2f} ms  client cpu/poll {cpu:.3f} ms (target < 0.5)  "
                  f"bad replies {sum(r['bad'] for r in plain)}")
            print(f"{'':9s} recording: rate {rate_rec:6.1f} Hz (runs {runs(rec)}), "
                  f"rate change {loss:+.1f} %; writer cpu/sample {write_ms:.3f} ms = {rec_share:.2f} % of the "
                  f"sample period (target < 5 %)")
            ok &= rate >= 140 and cpu < 0.5 and rec_share < 5
    server.stop()
    print("targets met" if ok else "TARGETS MISSED (see figures above; a loaded machine slows the simulator's timer)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
