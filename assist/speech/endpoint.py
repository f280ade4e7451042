"""Endpointing on the *foreground* speech: where a command starts and ends when other people talk.

Each 32 ms frame has a speech probability ``p`` (:class:`assist.speech.vad.SileroVad`) and a level
``e``: the mean power of the latest :data:`SMOOTH_FRAMES` frames (192 ms), in dB.  Frame by frame,
a talker 10 dB over background talk is often no louder than it (the median foreground frame is
only ~5 dB above the median babble frame); over 0.2 s the mixture stands clear.  (A pre-emphasised
level was worse: 9/36 utterances over babble mis-cut on the tuning data against 3/36.)  The
**background** is what the frames outside utterances sound like over the last :data:`BACKGROUND_S`
seconds: its level ``B`` (the :data:`BG_PERCENTILE` percentile of their levels
``e``) and its speechiness ``q`` (the fraction of them with ``p >= P_SPEECH``).

A frame is **foreground** when ``p >= P_SPEECH`` and ``e >= B + margin``, where the margin is
:data:`MARGIN_DB` when the background is speech (``q >= Q_BABBLE``: other people talking, whom the
VAD rightly calls speech too) and :data:`QUIET_MARGIN_DB` otherwise (stationary noise, which the VAD
already rejects).  An utterance starts at the first of :data:`START_FRAMES` foreground frames in a
row and ends :data:`HANGOVER_S` after the last foreground frame: the end is a *fall of the
foreground*, not silence, so a command spoken over background talk closes when the speaker stops.
No utterance starts before :data:`WARM_UP_FRAMES` of background have been heard.

Each utterance also gets an SNR estimate: the median level of its foreground frames over the
background's level, dB (``bench/speech.py --calibrate`` compares it with the true SNR).
"""
from __future__ import annotations

import math
from collections import deque

import numpy as np

from waldo.assist.speech.vad import FRAME, RATE, SileroVad

FRAME_S = FRAME / RATE
P_SPEECH = 0.5              # Silero probability above which a frame is speech
BACKGROUND_S = 3.0          # the background is judged on this much of the latest non-utterance audio, s
Q_BABBLE = 0.3              # a background with at least this fraction of speech frames is other talk
SMOOTH_FRAMES = 6           # the level is the mean power of the latest this many frames (192 ms)
BG_PERCENTILE = 50.0        # the background level is this percentile of its frames' levels
MARGIN_DB = 4.0             # foreground over a talking background: this far above its level, dB
QUIET_MARGIN_DB = 0.0       # over a background of noise, dB
START_FRAMES = 2            # foreground frames in a row that start an utterance
HANGOVER_S = 0.29           # an utterance ends this long after its last foreground frame, s
WARM_UP_FRAMES = 12         # frames (0.38 s) of background heard before any utterance may start


def frame_power(frame):
    """Mean power of one frame, int16 units squared."""
    x = np.asarray(frame, np.float64)
    return float(np.mean(x ** 2))


class ForegroundEndpointer:
    """Streaming start / end of foreground speech.

    :meth:`feed` takes int16 samples of any chunk length and returns the events of the frames it
    completed: ``("start", t)`` and ``("end", t_start, t_end, snr_db)``, times in seconds of stream,
    ``snr_db`` the estimated SNR of the utterance (module docstring).
    """

    def __init__(self, vad=None):
        self.vad = vad or SileroVad()
        self.reset()

    def reset(self):
        self.vad.reset()
        self._pending = np.zeros(0, np.int16)
        self._powers = deque(maxlen=SMOOTH_FRAMES)
        self._bg = deque(maxlen=int(BACKGROUND_S / FRAME_S))      # (level dB, speech?) outside utterances
        self._run = []                                            # (t, level, p) of the frames being judged
        self.n = 0                                                # frames seen
        self.in_speech = False
        self.start = self.last = None
        self._levels = []

    @property
    def background(self):
        """(median level dB, speech fraction) of the background, or (None, 0.0) before any."""
        if not self._bg:
            return None, 0.0
        lv = np.array([b[0] for b in self._bg])
        return float(np.percentile(lv, BG_PERCENTILE)), float(np.mean([b[1] for b in self._bg]))

    def _foreground(self, p, level):
        if p < P_SPEECH:
            return False
        if len(self._bg) < WARM_UP_FRAMES:
            return False
        b, q = self.background
        return level >= b + (MARGIN_DB if q >= Q_BABBLE else QUIET_MARGIN_DB)

    def feed(self, samples):
        x = np.concatenate([self._pending, np.asarray(samples, np.int16)])
        n = len(x) // FRAME * FRAME
        self._pending = x[n:]
        probs = self.vad.feed(x[:n])
        events = []
        for k, p in enumerate(probs):
            frame = x[k * FRAME:(k + 1) * FRAME]
            self._powers.append(frame_power(frame))
            level = 10 * math.log10(sum(self._powers) / len(self._powers) + 1.0)
            t = self.n * FRAME_S
            self.n += 1
            fg = self._foreground(p, level)
            if not self.in_speech:
                self._run = self._run + [(t, level, p)] if fg else []
                if len(self._run) >= START_FRAMES:
                    self.in_speech, self.start, self.last = True, self._run[0][0], t + FRAME_S
                    self._levels = [r[1] for r in self._run]
                    events.append(("start", self.start))
                    self._run = []
                elif not fg:
                    self._bg.append((level, p >= P_SPEECH))
            elif fg:
                self.last = t + FRAME_S
                self._levels.append(level)
            elif t + FRAME_S - self.last >= HANGOVER_S:
                self.in_speech = False
                events.append(("end", self.start, self.last, self.snr()))
        return events

    def snr(self):
        """The estimated SNR of the utterance in progress (or just ended), dB."""
        b = self.background[0]
        return float(np.median(self._levels) - b) if b is not None and self._levels else math.inf

    @property
    def time(self):
        """Seconds of audio judged so far."""
        return self.n * FRAME_S
