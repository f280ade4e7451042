"""``waldo listen``: recognise the voice commands of a rig map, from WAV files or the microphone.

    waldo listen RIGMAP.json --wav take1.wav [take2.wav ...] [--json]
    waldo listen RIGMAP.json --mic [--duration S]
    waldo listen RIGMAP.json --mic --calibrate

Prints each recognised command with its time and what it maps to (a configuration switch or a
live-link command, docs/protocol.md); ``--all`` also lists refused utterances with the reason;
``--vocabulary`` prints the phrases and the pronunciations Waldo added (docs/speech.md);
``--calibrate`` measures the room's noise and one spoken command and prints the accuracy band the
bench measured for that noise and SNR (:mod:`assist.speech.calibration`).
"""
from __future__ import annotations

import json
import math
import sys
import time

from waldo.assist.errors import UserError
from waldo.assist.speech import DEFAULT_ENGINE, ENGINES
from waldo.mapping.rigmap import load_rigmap


def register(sub):
    p = sub.add_parser("listen", help="recognise a rig map's voice commands (WAV files or microphone)",
                       description="Recognise the configuration phrases and animation commands of a rig map "
                                   "(Moonshine, or pocketsphinx); print each with its time and the command it "
                                   "maps to.")
    p.add_argument("rigmap", help="the rig map (its configurations' voice phrases are part of the grammar)")
    src = p.add_mutually_exclusive_group(required=True)
    src.add_argument("--wav", nargs="+", metavar="FILE", help="audio files (WAV of any rate; others through sox)")
    src.add_argument("--mic", action="store_true", help="listen to the default capture device (Ctrl-C ends)")
    src.add_argument("--vocabulary", action="store_true", help="print the phrases and added pronunciations")
    p.add_argument("--json", action="store_true", help="one JSON object per utterance")
    p.add_argument("--all", action="store_true", help="also print refused utterances and why")
    p.add_argument("--dict", default=None, metavar="FILE",
                   help="extra pronunciations, lines 'word  PH ON ES' (ARPAbet, as cmudict)")
    p.add_argument("--engine", default=DEFAULT_ENGINE, choices=ENGINES,
                   help="speech recogniser (default moonshine: the more accurate; moonshine-int8: its decoder's "
                        "products in integers, its decode about 1.5x faster, a little more out-of-grammar speech accepted; "
                        "pocketsphinx: the least CPU, docs/speech.md)")
    p.add_argument("--threshold", type=float, default=None,
                   help="confidence below which a phrase is refused, in the engine's unit (nats per token for "
                        "moonshine, per frame for pocketsphinx; default: the one calibrated on the bench's "
                        "tuning data, docs/speech.md)")
    p.add_argument("--device", default=None, help="capture device for --mic (ALSA name, e.g. hw:1,0)")
    p.add_argument("--duration", type=float, default=None, help="with --mic, stop after this many seconds")
    p.add_argument("--calibrate", action="store_true",
                   help="with --mic: measure the room's noise (stay quiet), then one spoken command, and print "
                        "the expected accuracy")
    p.add_argument("--calibrate-s", type=float, default=4.0, metavar="S",
                   help="seconds of each calibration phase (default 4)")
    p.set_defaults(func=run)


def _line(source, u):
    from waldo.assist.speech.voice import describe
    what = f"-> {describe(u.command)}" if u.accepted else f"refused: {u.reason}"
    conf = "-inf" if math.isinf(u.confidence) else f"{u.confidence:.2f}"
    return (f"{source}  {u.start:7.2f}-{u.end:.2f} s  {u.text!r:28s} {what}  "
            f"(confidence {conf}, {u.decode_s * 1e3:.0f} ms)")


def run(args) -> int:
    from waldo.assist.speech.grammar import build_grammar
    from waldo.assist.speech.sources import MicSource, chunks_of, read_audio
    from waldo.assist.speech.voice import describe, load_recognizer

    doc = load_rigmap(args.rigmap)
    grammar = build_grammar(doc, args.dict)
    if args.vocabulary:
        for phrase, cmd in grammar.commands.items():
            print(f"{phrase:28s} {describe(cmd)}")
        for w, (pron, rule) in sorted(grammar.added.items()):
            print(f"added pronunciation: {w}  {pron}  ({rule})")
        try:
            from waldo.assist.speech.bpe import Bpe
            from waldo.assist.speech.moonshine import kept_spellings, tokenizer_json
            kept = kept_spellings(grammar.spellings, Bpe.from_json(tokenizer_json()))
        except UserError:                           # Moonshine's tokenizer is not installed
            kept = {}
        for w, alts in sorted(kept.items()):
            print(f"also written (Moonshine): {w} -> {', '.join(alts)}")
        return 0
    if args.calibrate:
        if not args.mic:
            raise UserError("--calibrate listens to the microphone: use it with --mic")
        return _calibrate(MicSource(args.device).open(), args.calibrate_s, args.engine)
    if args.wav:                                    # read every file before loading or printing anything
        sources = [(path, lambda x=read_audio(path): chunks_of(x)) for path in args.wav]
    else:
        mic = MicSource(args.device).open()
        sources = [("mic", lambda: _timed(mic, args.duration))]
    n = accepted = 0
    try:
        rec = load_recognizer(grammar, args.engine, args.threshold)
        if not args.wav:
            print(f"listening ({len(grammar.commands)} phrases); Ctrl-C ends", file=sys.stderr, flush=True)
        for name, chunks in sources:
            for u in rec.recognize(chunks()):
                n += 1
                accepted += u.accepted
                if not (u.accepted or args.all):
                    continue
                if args.json:
                    print(json.dumps({"source": name, **u.as_dict()}), flush=True)
                else:
                    print(_line(name, u), flush=True)
    except KeyboardInterrupt:
        pass
    finally:
        if not args.wav:
            mic.close()
    if not args.json:
        print(f"{accepted} commands recognised, {n - accepted} utterances refused")
    return 0


def _timed(chunks, duration):
    t_end = None if duration is None else time.monotonic() + duration
    for c in chunks:
        yield c
        if t_end is not None and time.monotonic() >= t_end:
            return


def _take(chunks, seconds):
    import numpy as np
    need, got = int(seconds * 16000), []
    for c in chunks:
        got.append(c)
        if sum(len(g) for g in got) >= need:
            break
    return np.concatenate(got)[:need] if got else np.zeros(0, np.int16)


def _calibrate(mic, seconds, engine):
    """``--calibrate``: the room, then one command; the report (assist.speech.calibration)."""
    from waldo.assist.speech import calibration as cal
    try:
        chunks = iter(mic)
        print(f"calibrating: please stay quiet for {seconds:.0f} s ...", file=sys.stderr, flush=True)
        room = _take(chunks, seconds)
        print(f"now say a command, e.g. 'insert keyframe', within {seconds:.0f} s ...", file=sys.stderr, flush=True)
        said = _take(chunks, seconds)
    finally:
        mic.close()
    if len(room) < 16000 or len(said) < 16000:
        raise UserError("the microphone stopped during calibration")
    n = cal.measure_noise(room)
    snr = cal.measure_snr(said, n["power"])
    print(f"room noise: {n['level_dbfs']:.1f} dBFS, {n['kind']} ({100 * n['speech_fraction']:.0f} % of it sounds "
          f"like speech, {100 * n['low_share']:.0f} % of its power below {cal.LOW_HZ:.0f} Hz)")
    if snr is None:
        print("your command: not heard")
    else:
        lo, hi = cal.expected_band(n["kind"], snr, engine)
        print(f"your command: {snr:.1f} dB above the noise")
        print(f"expected accuracy: {lo:.0f}-{hi:.0f} % of commands recognised ({engine}; bench/speech.py, held-out "
              f"voices, {n['kind']} noise at {snr - 3:.0f}-{snr + 3:.0f} dB)")
    print(cal.advice(n["kind"], snr))
    return 0
