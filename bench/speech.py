"""Voice-command benchmark: accuracy, false acceptance, latency and cost of ``assist.speech``.

The data set is :mod:`assist.speech.testset`: espeak-ng voices with random variants, rates and
pitches speak every kind of phrase of a rig map's grammar (configuration phrases from the rig map
plus the animation commands) under white, pink, background-speech, fan and reverberant noise at
several SNRs, through the whole streaming path (noise floor, Silero VAD, foreground endpointer,
decoding, rejection).  By default it reports the **held-out** part (voices en-gb-scotland, en-029,
en-us-nyc with the held-out variants, rates and pitches, on Rigify's horse); ``--part tuning``
measures the part the thresholds were set on, and ``--calibrate`` also prints the score
distributions per estimated-SNR band that set them.

False acceptance: out-of-grammar sentences (the part's own list) under each noise, and minutes of
background speech alone (no one speaking to Waldo).  Latency: true end of the phrase -> the command
ready (the endpointer's decision in audio time, plus the decode's CPU time).  Cost: CPU seconds of
this process's thread per second of audio (one core).

Besides the accuracy per voice x noise x SNR it prints what became of each phrase (accepted right, a
wrong command, decoded right but refused, decoded wrong and refused, not a whole phrase, nothing
detected), which tells decoder errors from rejection and endpointing errors.

Printed figures only (no asserts).  Usage (6-16 minutes on this loaded 2-core machine; ``--quick``
about a quarter of that):
``.venv/bin/python bench/speech.py [--engine moonshine|moonshine-int8|pocketsphinx] [--part held-out|tuning] [--n 4] [--snr 0,5,10,20]
[--babble-min 10] [--min-snr DB] [--quick] [--calibrate]``
"""
from __future__ import annotations

import argparse
import math
import os
import sys
import tempfile
import time
from collections import defaultdict

sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), ".."))

import numpy as np  # noqa: E402

from waldo.assist.cli import main as waldo  # noqa: E402
from waldo.assist.speech import DEFAULT_ENGINE, ENGINES, noise, synth, testset  # noqa: E402
from waldo.assist.speech.grammar import build_grammar  # noqa: E402
from waldo.assist.speech.recognizer import Recognizer  # noqa: E402
from waldo.assist.speech.sources import chunks_of  # noqa: E402
from waldo.mapping.rigmap import load_rigmap  # noqa: E402

ROOT = os.path.join(os.path.dirname(os.path.abspath(__file__)), "..")
RIGS = {"drone": ("examples/drone.json", ["--elements", "3xlarge,1xmedium,1xultrasonic,hip"]),
        "lamp": ("examples/lamp.json", ["--elements", "3xlarge,1xmedium,1xtouch", "--mode", "tui"]),
        "horse": ("examples/rigify/horse.json", ["--elements", "3xlarge,1xmedium,1xultrasonic,hip"])}


def rigmap(name, tmp):
    arm, opts = RIGS[name]
    out = os.path.join(tmp, f"{name}.rigmap.json")
    with open(os.devnull, "w") as null:
        old, sys.stdout = sys.stdout, null
        try:
            assert waldo(["map", os.path.join(ROOT, arm), *opts, "-o", out]) == 0
        finally:
            sys.stdout = old
    return load_rigmap(out)


def run_stream(rec, audio):
    """All utterances of ``audio`` fed in 100 ms chunks, and the thread CPU seconds it took."""
    t0 = time.thread_time()
    us = list(rec.recognize(chunks_of(audio)))
    return us, time.thread_time() - t0


#: what became of a phrase, for the breakdown: decoder errors apart from rejection errors
OUTCOMES = {"correct": "accepted, right",
            "wrong": "a wrong command accepted",
            "refused": "decoded right but refused (confidence under the threshold)",
            "refused-w": "decoded wrong and refused",
            "partial": "not a whole phrase",
            "nothing": "no utterance detected"}


def classify(phrase, us, got):
    """The :data:`OUTCOMES` key of one test phrase: its utterances ``us``, the accepted ones ``got``."""
    if len(got) == 1 and got[0].command.phrase == phrase:
        return "correct"
    if any(u.command.phrase != phrase for u in got):
        return "wrong"
    if not us:
        return "nothing"
    if any(u.command is not None and u.command.phrase == phrase for u in us):
        return "refused"
    if any(u.command is not None for u in us):
        return "refused-w"
    return "partial"


def accepted(u, base):
    return u.command is not None and u.confidence >= base


def pct(a, q):
    return float(np.percentile(a, q)) if len(a) else float("nan")


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--part", default="held-out", choices=("held-out", "tuning"))
    ap.add_argument("--n", type=int, default=4, help="phrases per voice x noise x SNR cell")
    ap.add_argument("--snr", default="0,5,10,20")
    ap.add_argument("--noises", default=",".join(testset.NOISES))
    ap.add_argument("--oog", type=int, default=6, help="out-of-grammar sentences per voice x noise")
    ap.add_argument("--babble-min", type=float, default=10.0, help="minutes of background speech alone")
    ap.add_argument("--engine", default=DEFAULT_ENGINE, choices=ENGINES)
    ap.add_argument("--threshold", type=float, default=None, help="confidence threshold (default: the engine's)")
    ap.add_argument("--calibrate", action="store_true", help="print confidence distributions per estimated SNR")
    ap.add_argument("--min-snr", type=float, default=None,
                    help="refuse utterances estimated below this SNR, dB (Recognizer min_snr_db; default none)")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--quick", action="store_true",
                    help="a smaller draw (--n 2 --oog 2 --snr 5,10,20 --babble-min 1), about a quarter of the time")
    a = ap.parse_args()
    if a.quick:
        a.n, a.oog, a.snr, a.babble_min = 2, 2, "5,10,20", 1.0
    why = synth.available()
    if why:
        print(f"speech benchmark skipped: {why}")
        return 0
    from waldo.assist.speech.recognizer import default_threshold
    base = default_threshold(a.engine) if a.threshold is None else a.threshold
    part, snrs, kinds = a.part, [float(s) for s in a.snr.split(",")], a.noises.split(",")
    voices = testset.voices(part)
    rng = np.random.default_rng(a.seed)
    print(f"part {part}: voices {', '.join(voices)}; {len(testset.variants(part)) - 1} variants, rates "
          f"{testset.RATES[part]}, pitches {testset.PITCHES[part]}; rigs {', '.join(testset.RIGS[part])}; "
          f"engine {a.engine}, rejection threshold {base}")
    t_start = time.perf_counter()
    clips = testset.background_clips(part)
    cells = defaultdict(lambda: [0, 0, 0, 0])     # (voice, kind, snr) -> [correct, wrong, missed, n]
    scores = []                                   # (true kind, snr, est snr, score, correct?)
    oog_scores = []
    samples, oog_samples = [], []                 # per utterance: (phrase, [(decoded phrase, score)])
    by_speaker = []                               # (Speaker, correct?)
    delays, cpu, audio_s, decode_cpu, decoded_s = [], [], [], [], []
    failures = defaultdict(list)
    outcome = defaultdict(lambda: defaultdict(int))     # (kind, snr) -> outcome -> count (see OUTCOMES)
    with tempfile.TemporaryDirectory() as tmp:
        grammars = {r: build_grammar(rigmap(r, tmp)) for r in testset.RIGS[part]}
        recs = {r: Recognizer(g, engine=a.engine, threshold=-math.inf, min_snr_db=a.min_snr)
                for r, g in grammars.items()}
        for r, g in grammars.items():
            print(f"  {r}: {len(g.commands)} phrases, added pronunciations {sorted(g.added) or 'none'}")
        jobs = [(r, p) for r, g in grammars.items() for p in g.commands]
        order = rng.permutation(len(jobs))
        k = 0
        for voice in voices:
            for kind in kinds:
                for snr in snrs:
                    for _ in range(a.n):
                        rig, phrase = jobs[order[k % len(jobs)]]
                        k += 1
                        spk = testset.speaker(part, voice, rng)
                        s = testset.utterance(synth.synthesize(phrase, spk, cache=synth.CACHE), kind, snr, rng,
                                              clips)
                        us, c = run_stream(recs[rig], s.audio)
                        cpu.append(c)
                        audio_s.append(len(s.audio) / synth.RATE)
                        for u in us:
                            decode_cpu.append(u.decode_s)
                            decoded_s.append(u.end - u.start)
                        samples.append((phrase, [(u.command.phrase if u.command else None, u.confidence) for u in us]))
                        got = [u for u in us if accepted(u, base)]
                        cell = cells[voice, kind, snr]
                        cell[3] += 1
                        ok = len(got) == 1 and got[0].command.phrase == phrase
                        outcome[kind, snr][classify(phrase, us, got)] += 1
                        by_speaker.append((spk, ok))
                        if ok:
                            cell[0] += 1
                            delays.append((got[0].emitted - s.end, got[0].decode_s, got[0].ready - s.end))
                        elif any(u.command.phrase != phrase for u in got):
                            cell[1] += 1
                        else:
                            cell[2] += 1
                        if not ok:
                            failures[kind, snr].append(f"{spk} {phrase!r} -> " + (", ".join(
                                f"{u.text!r} {u.confidence:.2f}@{u.snr:.0f}dB" for u in us) or "nothing"))
                        for u in us:
                            if u.command is not None:
                                scores.append((kind, snr, u.snr, u.confidence, u.command.phrase == phrase))
        # ---------------------------------------------------------------- out of grammar
        fa = defaultdict(lambda: [0, 0])
        fa_list = []
        rig0 = testset.RIGS[part][-1]
        sentences = testset.OUT_OF_GRAMMAR[part]
        for voice in voices:
            for kind in kinds:
                for j in range(a.oog):
                    text = sentences[rng.integers(len(sentences))]
                    snr = snrs[j % len(snrs)]
                    spk = testset.speaker(part, voice, rng)
                    s = testset.utterance(synth.synthesize(text, spk, cache=synth.CACHE), kind, snr, rng, clips)
                    us, _ = run_stream(recs[rig0], s.audio)
                    hits = [u for u in us if accepted(u, base)]
                    oog_samples.append([u.confidence for u in us if u.command is not None])
                    fa[kind][0] += bool(hits)
                    fa[kind][1] += 1
                    fa_list += [f"{spk} {text!r} -> {u.text!r} {u.confidence:.2f}@{u.snr:.0f}dB" for u in hits]
                    oog_scores += [(kind, snr, u.snr, u.confidence) for u in us if u.command is not None]
        # ---------------------------------------------------------------- background speech alone
        minutes = a.babble_min
        n_bab = int(minutes * 60 * synth.RATE)
        bab = noise.mix(np.zeros(n_bab), noise.babble(n_bab, rng, clips), 0.0, speech_pow=1500.0 ** 2)
        t0 = time.thread_time()
        bus, _ = run_stream(recs[rig0], bab)
        bab_cpu = time.thread_time() - t0
        bab_hits = [u for u in bus if accepted(u, base)]
        oog_scores += [("babble-alone", None, u.snr, u.confidence) for u in bus if u.command is not None]
    # -------------------------------------------------------------------- report
    print(f"\naccuracy on the {part} part (correct = exactly one accepted utterance and it is the phrase; "
          f"n = {a.n} per voice x noise x SNR)")
    head = "  ".join(f"{s:>5.0f}dB" for s in snrs)
    print(f"  {'voice':15s} {'noise':7s} {head}")
    for voice in voices:
        for kind in kinds:
            row = "  ".join(f"{cells[voice, kind, s][0]:3d}/{cells[voice, kind, s][3]:<3d}" for s in snrs)
            print(f"  {voice:15s} {kind:7s} {row}")
    print(f"\n  all voices      noise   {head}    (wrong command / missed at each SNR)")
    for kind in kinds:
        cs = [[sum(cells[v, kind, s][i] for v in voices) for i in range(4)] for s in snrs]
        row = "  ".join(f"{100 * c[0] / max(1, c[3]):6.1f}%" for c in cs)
        extra = "  ".join(f"{c[1]}/{c[2]}" for c in cs)
        print(f"  {'':15s} {kind:7s} {row}    ({extra}; n = {cs[0][3]} each)")
    print("\n  what became of each phrase (" + "; ".join(f"{k}: {v}" for k, v in OUTCOMES.items()) + ")")
    print(f"  {'noise':7s} {'SNR':>5s}  " + " ".join(f"{k:>9s}" for k in OUTCOMES))
    for kind in kinds:
        for snr in snrs:
            print(f"  {kind:7s} {snr:5.0f}  " + " ".join(f"{outcome[kind, snr][k]:9d}" for k in OUTCOMES))
    tot = [sum(c[i] for c in cells.values()) for i in range(4)]
    print(f"  overall: {tot[0]}/{tot[3]} ({100 * tot[0] / max(1, tot[3]):.1f} %), wrong command {tot[1]}, "
          f"missed {tot[2]}")
    own = [ok for spk, ok in by_speaker if spk.variant is None]
    other = [ok for spk, ok in by_speaker if spk.variant is not None]
    print(f"  by speaker: the voice's own variant {sum(own)}/{len(own)}, another variant {sum(other)}/{len(other)}; "
          + ", ".join(f"{r} wpm {sum(ok for spk, ok in by_speaker if spk.rate == r)}/"
                      f"{sum(1 for spk, _ in by_speaker if spk.rate == r)}" for r in testset.RATES[part]))
    print("\n  some failures:")
    for key in sorted(failures, key=lambda k: (k[0], -k[1])):
        for f in failures[key][:2]:
            print(f"    {key[0]:7s} {key[1]:4.0f} dB  {f}")
    n_fa = sum(v[0] for v in fa.values())
    n_oog = sum(v[1] for v in fa.values())
    print(f"\nout-of-grammar sentences accepted as a command: {n_fa}/{n_oog} ({100 * n_fa / max(1, n_oog):.1f} %); "
          + ", ".join(f"{k} {v[0]}/{v[1]}" for k, v in fa.items()))
    for f in fa_list[:6]:
        print(f"    {f}")
    print(f"background speech alone ({minutes:.1f} min, 4 talkers at -27 dBFS): {len(bus)} utterances detected, "
          f"{len(bab_hits)} accepted as a command" + "".join(f"\n    {u.start:.1f} s {u.text!r} {u.confidence:.2f}"
                                                            f"@{u.snr:.0f}dB" for u in bab_hits[:5]))
    d = np.array(delays).reshape(-1, 3) * 1e3
    total = d[:, 2]
    print(f"\nlatency, end of the phrase -> command ready: median {np.median(total):.0f} ms, "
          f"p90 {pct(total, 90):.0f} ms; the endpointer's decision alone (audio time) median {np.median(d[:, 0]):.0f} "
          f"ms, the decode (CPU) median {np.median(d[:, 1]):.0f} ms, mostly hidden in the hangover by decoding ahead "
          f"(decision + decode would be {np.median(d[:, 0] + d[:, 1]):.0f} ms); a microphone adds up to one 100 ms "
          "chunk")
    dc = np.array(decode_cpu)
    print(f"decode: median {1e3 * np.median(dc):.0f} ms CPU per utterance, {np.sum(dc) / max(1e-9, sum(decoded_s)):.3f}"
          f" s of CPU per s of detected speech")
    rtf = np.sum(cpu) / np.sum(audio_s)
    print(f"whole streaming path (noise floor + VAD + endpointer + decode), one core: real-time factor {rtf:.3f} on "
          f"the test utterances, {bab_cpu / (minutes * 60):.3f} on background speech alone")
    print(f"bench wall time {time.perf_counter() - t_start:.0f} s")
    if a.calibrate:
        calibrate(scores, oog_scores)
        sweep(samples, oog_samples, [u.confidence for u in bus if u.command is not None], minutes)
    return 0


def sweep(samples, oog_samples, babble_scores, minutes):
    """Accuracy and false acceptance of this run's utterances at other thresholds (the operating curve)."""
    print("\noperating points: threshold -> phrases correct, out-of-grammar sentences accepted, commands from "
          f"{minutes:.1f} min of background speech alone")
    for thr in np.arange(-6.0, 0.01, 0.125):
        ok = sum(1 for phrase, us in samples
                 if [p for p, sc in us if p is not None and sc >= thr] == [phrase])
        fa = sum(1 for scs in oog_samples if any(sc >= thr for sc in scs))
        bab = sum(1 for sc in babble_scores if sc >= thr)
        print(f"  {thr:6.2f}  {100 * ok / max(1, len(samples)):5.1f} %   {100 * fa / max(1, len(oog_samples)):5.1f} % "
              f"({fa}/{len(oog_samples)})   {bab}")


def calibrate(scores, oog_scores):
    """Score distributions of correct decodes and of impostors per estimated-SNR band."""
    print("\nconfidences (the engine's unit, recognizer module docstring) per estimated SNR band:")
    print("  est. SNR    correct: n   p2     p5    median | impostors: n  p95    p98    max")
    bands = [(-math.inf, 5), (5, 10), (10, 15), (15, 20), (20, math.inf)]
    for lo, hi in bands:
        good = [s[3] for s in scores if s[4] and lo <= s[2] < hi]
        bad = [s[3] for s in scores if not s[4] and lo <= s[2] < hi] + [s[3] for s in oog_scores if lo <= s[2] < hi]
        print(f"  {lo:5.0f}-{hi:<4.0f}  {len(good):5d} {pct(good, 2):6.2f} {pct(good, 5):6.2f} {pct(good, 50):6.2f}"
              f" | {len(bad):5d} {pct(bad, 95):6.2f} {pct(bad, 98):6.2f} {max(bad, default=float('nan')):6.2f}")
    true = [(s[1], s[2]) for s in scores if s[1] is not None and math.isfinite(s[2])]
    for snr in sorted({t[0] for t in true}):
        est = [t[1] for t in true if t[0] == snr]
        print(f"  true SNR {snr:4.0f} dB: estimated median {np.median(est):5.1f} dB (p10 {pct(est, 10):5.1f}, "
              f"p90 {pct(est, 90):5.1f})")


if __name__ == "__main__":
    sys.exit(main())
