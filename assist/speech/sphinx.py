"""The pocketsphinx engine: the en-us model in the pocketsphinx wheel, searching the rig map's JSGF grammar.

Each utterance is decoded as a whole (``full_utt``) against the grammar, without the lattice pass
(``bestpath`` off: same accuracy, and no lattice blow-up on long noisy utterances).

Confidence (the grammar alone maps any sound onto its closest phrase)::

    score - COVERAGE_WEIGHT * (1 - min(1, coverage))

* ``score``: the mean acoustic log-likelihood of the phrase's words per 10 ms frame, in nats,
  relative to the best-scoring senone of each frame (pocketsphinx normalises senone scores that
  way): 0 would be a perfect fit.  Only the words' frames count, so background talk around a
  command (decoded as silence) does not lower it.
* ``coverage``: the words' frames over the frames the endpointer called foreground speech.  A
  sentence outside the grammar is most often forced onto a *short* phrase with the rest of the
  speech decoded as silence ("where did I put my glasses" -> "hip"): its words cover little of
  the speech, while a phrase that was said covers all of it (median 1.0 on the held-out data).

:data:`COVERAGE_WEIGHT` and :data:`THRESHOLD` were chosen on the tuning part of
``bench/speech.py``'s data set only (``--engine pocketsphinx --part tuning --calibrate``; docs/speech.md).
"""
from __future__ import annotations

import math
import os
import tempfile
import time

import numpy as np

FRAME_RATE = 100            # the decoder's frames per second
THRESHOLD = -3.25           # confidence (nats per frame) below which a phrase is refused (docs/speech.md)
COVERAGE_WEIGHT = 1.0       # nats per frame taken off the score for speech the words leave uncovered
#: without a lattice (``bestpath`` off) pocketsphinx reports segment scores shifted right by
#: SENSCR_SHIFT = 10 bits; ln(ascore) * 1024 is the log-likelihood in nats (checked against the
#: lattice's unshifted scores of the same words: -80.9 vs -81.6 nats for "insert")
_SENSCR_SCALE = 1024.0


def make_decoder(grammar):
    """A pocketsphinx Decoder (the en-us model in the pocketsphinx wheel) searching ``grammar`` only."""
    import pocketsphinx
    with tempfile.TemporaryDirectory(prefix="waldo-speech-") as tmp:
        dic, gram = os.path.join(tmp, "waldo.dict"), os.path.join(tmp, "waldo.gram")
        with open(dic, "w", encoding="utf-8") as f:
            f.write(grammar.dict_text())
        with open(gram, "w", encoding="utf-8") as f:
            f.write(grammar.jsgf)
        return pocketsphinx.Decoder(lm=None, jsgf=gram, dict=dic, loglevel="FATAL", bestpath=False)


class SphinxEngine:
    """Decodes one utterance at a time with pocketsphinx (see the module docstring)."""

    name = "pocketsphinx"
    threshold = THRESHOLD
    unit = "nats per frame"

    def __init__(self, grammar, coverage_weight=COVERAGE_WEIGHT):
        self.grammar, self.coverage_weight = grammar, coverage_weight
        self.decoder = make_decoder(grammar)

    def decode(self, samples, speech_s, sample_rate):
        """(text, score, coverage, confidence, what the confidence is made of, CPU seconds) of one utterance."""
        pcm = np.ascontiguousarray(samples, dtype=np.int16).tobytes()
        d = self.decoder
        t0 = time.thread_time()
        d.start_utt()
        d.process_raw(pcm, full_utt=True)
        d.end_utt()
        hyp = d.hyp()
        text = hyp.hypstr.strip() if hyp is not None else ""
        logs, frames = 0.0, 0
        for s in (d.seg() if hyp is not None else None) or ():
            if s.word.startswith(("<", "[", "(")) or not s.word:      # <s> </s> <sil> [NOISE] (NULL)
                continue
            frames += s.end_frame - s.start_frame + 1
            logs += math.log(s.ascore) if s.ascore > 0 else -math.inf
        dt = time.thread_time() - t0
        score = _SENSCR_SCALE * logs / frames if frames else -math.inf
        speech_frames = (len(samples) / sample_rate if speech_s is None else speech_s) * FRAME_RATE
        coverage = frames / speech_frames if speech_frames > 0 else math.nan
        confidence = score - self.coverage_weight * (1.0 - min(1.0, coverage)) if frames else -math.inf
        made_of = f"score {score:.2f}, coverage {coverage:.2f}" if frames else ""
        return text, score, coverage, confidence, made_of, dt
