"""Speech -> commands: one command per utterance, from the rig map's phrases only.

Audio is 16 kHz mono int16.  Each chunk gets a small Gaussian noise floor (:data:`NOISE_FLOOR`,
platform-notes §8: digital silence ruins pocketsphinx's noise and cepstral-mean estimates), then
:class:`~assist.speech.endpoint.ForegroundEndpointer` (the Silero VAD model, and the level of the
foreground over the background) cuts the stream into utterances.  Each utterance, from
:data:`PRE_ROLL_S` before its start to :data:`POST_ROLL_S` after its end, is decoded as a whole by an
engine:

* ``moonshine`` (the default, :mod:`assist.speech.moonshine`): the Moonshine base English model, its
  decoder searching the grammar's phrases beside a free transcription; the confidence is their
  likelihood ratio per token; ``moonshine-int8`` the same with integer matrix products
  (:mod:`assist.speech.int8`: about 1.45x faster, slightly less accurate);
* ``pocketsphinx`` (:mod:`assist.speech.sphinx`): the en-us model searching the JSGF grammar; the
  confidence is the words' acoustic score less a penalty for speech they leave uncovered.

Rejection (a grammar alone maps any sound onto its closest phrase): an utterance is refused when no
whole phrase was decoded, or when the confidence is below the engine's threshold (each chosen on
the tuning part of ``bench/speech.py``'s data set only; the operating curves are in docs/speech.md).

Latency: an utterance ends :data:`~assist.speech.endpoint.HANGOVER_S` after its last foreground
frame, and its audio is decoded to :data:`POST_ROLL_S` after that frame.  Since POST_ROLL_S is the
shorter, the utterance is decoded *ahead*, as soon as the foreground has been quiet for POST_ROLL_S;
when the hangover then ends it, that result is used as it is (the same audio), so the decode's time
is hidden in the hangover.  Speech that comes back within the hangover discards it.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from waldo.assist.speech import DEFAULT_ENGINE, ENGINES
from waldo.assist.speech.endpoint import ForegroundEndpointer

SAMPLE_RATE = 16000
NOISE_FLOOR = 100.0         # standard deviation of the added noise, int16 units (-50 dBFS)
PRE_ROLL_S = 0.3            # audio decoded before the detected start, s
POST_ROLL_S = 0.2           # and after its end (at most the endpointer's hangover), s
MIN_SPEECH_S = 0.15         # shorter detections are clicks, seconds
MAX_UTTERANCE_S = 6.0       # a detection longer than this is cut and decoded, seconds
_KEEP_S = MAX_UTTERANCE_S + PRE_ROLL_S + 2.0
_STEP = 512                 # samples per internal step (one VAD frame: the end and the decode ahead to the frame)


#: the Moonshine engines: which models run in integers (:data:`assist.speech.moonshine.INT8`)
MOONSHINE_INT8 = {"moonshine": "none", "moonshine-int8": "decoder"}


def _engine_class(name):
    if name in MOONSHINE_INT8:
        from waldo.assist.speech.moonshine import MoonshineEngine
        return MoonshineEngine
    if name == "pocketsphinx":
        from waldo.assist.speech.sphinx import SphinxEngine
        return SphinxEngine
    raise ValueError(f"unknown speech engine {name!r} (one of {', '.join(ENGINES)})")


def make_engine(name, grammar):
    """The decoding engine ``name`` (one of :data:`ENGINES`) for ``grammar``."""
    if name in MOONSHINE_INT8:
        from waldo.assist.speech.moonshine import load
        return _engine_class(name)(grammar, load(int8=MOONSHINE_INT8[name]))
    return _engine_class(name)(grammar)


def default_threshold(engine=DEFAULT_ENGINE):
    """The confidence threshold of engine ``engine`` (its unit is the engine's), without loading it."""
    return _engine_class(engine).threshold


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
        The phrase's mean log-likelihood: per 10 ms frame relative to the best senone (pocketsphinx)
        or per token (Moonshine), nats (``-inf`` when no phrase).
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
        The words' frames over the detected speech's frames (pocketsphinx; ``nan`` when unknown).
    confidence : float
        What the threshold is applied to (module docstring), in the engine's unit.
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


class Recognizer:
    """Streaming recogniser: feed audio, get :class:`Utterance` s.

    Parameters
    ----------
    grammar : Grammar
        From :func:`assist.speech.grammar.build_grammar`.
    engine : str or object
        One of :data:`ENGINES`, or an engine object (``decode(samples, speech_s, rate)``, ``threshold``).
    threshold : float, optional
        Confidence below which a phrase is refused (default: the engine's), in the engine's unit.
    noise_floor : float
        Standard deviation of the Gaussian noise added to every sample, int16 units (0: none).
    seed : int
        Seed of the noise floor (decoding is deterministic for a given input).
    decode_ahead : bool
        Decode each utterance while the endpointer's hangover runs (module docstring).
    min_snr_db : float or None
        Refuse an utterance whose estimated SNR (its foreground over the background, dB) is below this
        (None, the default: never).  At 4 dB it refused every out-of-grammar sentence of the held-out
        bench, and on the tuning part it cost more right commands at 0 dB than the threshold it
        allowed gave back (docs/speech.md), so it is not on by default.
    """

    def __init__(self, grammar, engine=DEFAULT_ENGINE, threshold=None, noise_floor=NOISE_FLOOR, seed=0,
                 decode_ahead=True, min_snr_db=None):
        self.engine = make_engine(engine, grammar) if isinstance(engine, str) else engine
        self.grammar, self.noise_floor, self.seed = grammar, noise_floor, seed
        self.threshold = self.engine.threshold if threshold is None else threshold
        self.decode_ahead, self.min_snr_db = decode_ahead, min_snr_db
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
        text, score, coverage, confidence, made_of, dt = self.engine.decode(samples, speech_s, SAMPLE_RATE)
        command = self.grammar.parse(text)
        limit = self.threshold
        if command is None:
            reason = (f"nothing recognised ({made_of})" if made_of else "nothing recognised") if not text else \
                f"{text!r} is not a whole phrase of the grammar"
        elif confidence < limit:
            reason = f"confidence {confidence:.2f} ({made_of}) below the threshold {limit:.2f}"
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
        if command is not None and self.min_snr_db is not None and snr_db < self.min_snr_db:
            command, reason = None, (f"too noisy: the voice {snr_db:.1f} dB above the room, under "
                                     f"{self.min_snr_db:.0f} dB (a headset microphone helps)")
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
