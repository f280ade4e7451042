"""Speech -> commands: pocketsphinx with the rig map's JSGF grammar, one command per utterance.

Audio is 16 kHz mono int16.  Each chunk gets a small Gaussian noise floor (:data:`NOISE_FLOOR`,
platform-notes §8: digital silence ruins the decoder's noise and cepstral-mean estimates), then
:class:`~assist.speech.endpoint.ForegroundEndpointer` (the Silero VAD model, and the level of the
foreground over the background) cuts the stream into utterances.  Each utterance, from
:data:`PRE_ROLL_S` before its start to :data:`POST_ROLL_S` after its end, is decoded as a whole
(``full_utt``) against the grammar.

Rejection (the grammar alone maps any sound onto its closest phrase).  An utterance is refused
when the decoder's best path does not end in the grammar's final state (its text is not one whole
phrase), or when its **confidence** is below :data:`THRESHOLD`.  The confidence is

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
``bench/speech.py``'s data set only (``--part tuning --calibrate``: the operating curve is in
docs/speech.md).

Latency: an utterance ends :data:`~assist.speech.endpoint.HANGOVER_S` after its last foreground
frame, and its audio is decoded to :data:`POST_ROLL_S` after that frame.  Since POST_ROLL_S is the
shorter, the utterance is decoded *ahead*, as soon as the foreground has been quiet for POST_ROLL_S;
when the hangover then ends it, that result is used as it is (the same audio), so the decode's time
is hidden in the hangover.  Speech that comes back within the hangover discards it.

The decoder runs without the lattice pass (``bestpath`` off): same accuracy, and no lattice blow-up
on long noisy utterances.
"""
from __future__ import annotations

import math
import os
import tempfile
import time
from dataclasses import dataclass

import numpy as np

from waldo.assist.speech.endpoint import ForegroundEndpointer

SAMPLE_RATE = 16000
FRAME_RATE = 100            # the decoder's frames per second
NOISE_FLOOR = 100.0         # standard deviation of the added noise, int16 units (-50 dBFS)
PRE_ROLL_S = 0.3            # audio decoded before the detected start, s
POST_ROLL_S = 0.2           # and after its end (at most the endpointer's hangover), s
MIN_SPEECH_S = 0.15         # shorter detections are clicks, seconds
MAX_UTTERANCE_S = 6.0       # a detection longer than this is cut and decoded, seconds
THRESHOLD = -3.25           # confidence (nats per frame) below which a phrase is refused (docs/speech.md)
COVERAGE_WEIGHT = 1.0       # nats per frame taken off the score for speech the words leave uncovered
#: without a lattice (``bestpath`` off) pocketsphinx reports segment scores shifted right by
#: SENSCR_SHIFT = 10 bits; ln(ascore) * 1024 is the log-likelihood in nats (checked against the
#: lattice's unshifted scores of the same words: -80.9 vs -81.6 nats for "insert")
_SENSCR_SCALE = 1024.0
_KEEP_S = MAX_UTTERANCE_S + PRE_ROLL_S + 2.0
_STEP = 1024                # samples per internal step (two VAD frames)


@dataclass
class Utterance:
    """One detected utterance and what it was recognised as.

    Attributes
    ----------
    start, end : float
        Speech start and end, seconds from the start of the stream.
    text : str
        The decoder's hypothesis ('' when nothing).
    command : Command or None
        The command, when accepted.
    score : float
        Mean acoustic log-likelihood of the words per 10 ms frame, nats, relative to the best-scoring
        senone of each frame (``-inf`` when there are no words).
    reason : str
        ``"ok"``, or why it was refused.
    decode_s : float
        Decoding time, CPU seconds of the decoding thread.
    emitted : float
        Stream time when the end of speech was detected, seconds.
    ready : float
        Stream time when the command is ready, seconds: ``emitted`` plus the decode's CPU time, or,
        when the utterance was decoded ahead (module docstring), the later of ``emitted`` and the
        end of that decode.
    snr : float
        The endpointer's estimate of the utterance's SNR, dB (``inf`` when unknown).
    coverage : float
        The words' frames over the detected speech's frames (``nan`` when unknown).
    confidence : float
        What the threshold is applied to (module docstring), nats per frame.
    """
    start: float
    end: float
    text: str
    command: object
    score: float
    reason: str
    decode_s: float
    emitted: float = 0.0
    snr: float = math.inf
    coverage: float = math.nan
    confidence: float = -math.inf
    ready: float = 0.0

    @property
    def accepted(self):
        return self.command is not None

    def as_dict(self):
        c = self.command
        return {"start": round(self.start, 3), "end": round(self.end, 3), "text": self.text,
                "accepted": self.accepted, "command": c.name if c else None, "args": dict(c.args) if c else None,
                "configuration": c.configuration if c else None,
                "score": None if math.isinf(self.score) else round(self.score, 3),
                "coverage": None if math.isnan(self.coverage) else round(self.coverage, 3),
                "confidence": None if math.isinf(self.confidence) else round(self.confidence, 3),
                "reason": self.reason,
                "decode_ms": round(self.decode_s * 1e3, 1),
                "snr_db": None if math.isinf(self.snr) else round(self.snr, 1)}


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


class Recognizer:
    """Streaming recogniser: feed audio, get :class:`Utterance` s.

    Parameters
    ----------
    grammar : Grammar
        From :func:`assist.speech.grammar.build_grammar`.
    threshold : float
        Confidence below which a phrase is refused (see the module docstring), nats per frame.
    noise_floor : float
        Standard deviation of the Gaussian noise added to every sample, int16 units (0: none).
    seed : int
        Seed of the noise floor (decoding is deterministic for a given input).
    coverage_weight : float
        :data:`COVERAGE_WEIGHT`.
    decode_ahead : bool
        Decode each utterance while the endpointer's hangover runs (module docstring).
    """

    def __init__(self, grammar, threshold=THRESHOLD, noise_floor=NOISE_FLOOR, seed=0, coverage_weight=COVERAGE_WEIGHT,
                 decode_ahead=True):
        self.grammar, self.threshold, self.noise_floor, self.seed = grammar, threshold, noise_floor, seed
        self.coverage_weight = coverage_weight
        self.decode_ahead = decode_ahead
        self.decoder = make_decoder(grammar)
        self.endpointer = ForegroundEndpointer()
        self.reset()

    def reset(self):
        """Start a new stream (times count from 0 again)."""
        self.endpointer.reset()
        self._rng = np.random.default_rng(self.seed)
        self._buf = np.zeros(0, np.int16)       # the latest _KEEP_S of input (with the floor)
        self._buf_t0 = 0.0                      # stream time of _buf[0], s
        self._t = 0.0                           # stream time of the end of the input, s
        self._ahead = None                      # ((start, last), stream time, decode result) decoded ahead

    # ------------------------------------------------------------ decoding
    def decode(self, samples, speech_s=None):
        """Decode one utterance (int16 samples, noise floor already in).

        Parameters
        ----------
        samples : array
            The utterance with its pre- and post-roll.
        speech_s : float, optional
            How much of it the endpointer called foreground speech, seconds (default: all of it).

        Returns
        -------
        tuple
            (text, command, score, coverage, confidence, reason, seconds): see :class:`Utterance`.
        """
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
        speech_frames = (len(samples) / SAMPLE_RATE if speech_s is None else speech_s) * FRAME_RATE
        coverage = frames / speech_frames if speech_frames > 0 else math.nan
        confidence = score - self.coverage_weight * (1.0 - min(1.0, coverage)) if frames else -math.inf
        command = self.grammar.parse(text)
        limit = self.threshold
        if command is None:
            reason = "nothing recognised" if not text else f"{text!r} is not a whole phrase of the grammar"
        elif confidence < limit:
            reason = (f"confidence {confidence:.2f} (score {score:.2f}, coverage {coverage:.2f}) below the "
                      f"threshold {limit:.2f}")
            command = None
        else:
            reason = "ok"
        return text, command, score, coverage, confidence, reason, dt

    def _finish(self, start, end, snr_db):
        """Decode the input from ``start - PRE_ROLL_S`` to ``end + POST_ROLL_S`` (seconds)."""
        if end - start < MIN_SPEECH_S:
            return None
        now = self.endpointer.time
        ahead, self._ahead = self._ahead, None
        if ahead is not None and ahead[0] == (start, end):
            (_, t_ahead, res) = ahead                               # decoded while the hangover ran
            ready = max(now, t_ahead + res[-1])
        else:
            lo = max(0, int(round((start - PRE_ROLL_S - self._buf_t0) * SAMPLE_RATE)))
            hi = int(round((end + POST_ROLL_S - self._buf_t0) * SAMPLE_RATE))
            res = self.decode(self._buf[lo:hi], end - start)
            ready = now + res[-1]
        text, command, score, coverage, confidence, reason, dt = res
        return Utterance(start, end, text, command, score, reason, dt, now, snr_db, coverage, confidence, ready)

    def _decode_ahead(self):
        """Decode the utterance in progress once its foreground has been quiet for POST_ROLL_S.

        Its audio, up to ``last + POST_ROLL_S``, is then all in: if the hangover ends the utterance
        without more foreground speech, this is exactly what :meth:`_finish` would decode, and the
        command is ready as soon as the end is declared instead of one decode later.
        """
        ep = self.endpointer
        key = (ep.start, ep.last)
        if (self._ahead is not None and self._ahead[0] == key) or ep.time - ep.last < POST_ROLL_S \
                or ep.last - ep.start < MIN_SPEECH_S:
            return
        lo = max(0, int(round((ep.start - PRE_ROLL_S - self._buf_t0) * SAMPLE_RATE)))
        hi = int(round((ep.last + POST_ROLL_S - self._buf_t0) * SAMPLE_RATE))
        self._ahead = (key, ep.time, self.decode(self._buf[lo:hi], ep.last - ep.start))

    # ------------------------------------------------------------ streaming
    def with_floor(self, samples):
        """``samples`` plus the noise floor, clipped to int16."""
        x = np.asarray(samples, dtype=np.float64)
        if self.noise_floor > 0:
            x = x + self._rng.normal(0.0, self.noise_floor, x.shape)
        return np.clip(np.rint(x), -32768, 32767).astype(np.int16)

    def feed(self, samples):
        """Process a chunk of 16 kHz mono int16 samples; returns the utterances it completed."""
        x, out = self.with_floor(samples), []
        for i in range(0, len(x), _STEP):                   # in small steps: the buffer keeps only _KEEP_S
            out += self._step(x[i:i + _STEP])
        return out

    def _step(self, x):
        self._buf = np.concatenate([self._buf, x])
        self._t += len(x) / SAMPLE_RATE
        drop = len(self._buf) - int(_KEEP_S * SAMPLE_RATE)
        if drop > 0:
            self._buf, self._buf_t0 = self._buf[drop:], self._buf_t0 + drop / SAMPLE_RATE
        ep, out = self.endpointer, []
        for ev in ep.feed(x):
            if ev[0] == "end":
                out.append(self._finish(*ev[1:]))
        if ep.in_speech and ep.time - ep.start > MAX_UTTERANCE_S:
            self._ahead = None
            out.append(self._finish(ep.start, ep.time, ep.snr()))
            ep.in_speech = False
        elif ep.in_speech and self.decode_ahead:
            self._decode_ahead()
        return [u for u in out if u is not None]

    def flush(self):
        """End of stream: decode speech still in progress; returns the utterances completed."""
        ep = self.endpointer
        out = []
        if ep.in_speech:
            self._ahead = None
            u = self._finish(ep.start, self._t, ep.snr())
            ep.in_speech = False
            if u is not None:
                out.append(u)
        return out

    def recognize(self, chunks):
        """Every utterance of an audio stream (an iterable of int16 chunks), in order, as they end."""
        self.reset()
        for chunk in chunks:
            yield from self.feed(chunk)
        yield from self.flush()
