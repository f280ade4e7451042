"""Synthetic test speech: espeak-ng voices and variants, rates and pitches, resampled by sox to 16 kHz.

Used by ``bench/speech.py`` and the speech tests to measure the recogniser without a microphone.
A :class:`Speaker` is one espeak-ng English voice (``espeak-ng --voices=en``, the ``gmw/`` ones: the
MBROLA voices it lists need Debian's non-free ``mbrola-*`` packages), one variant
(``espeak-ng --voices=variant``), a speaking rate in words per minute and a pitch (0-99, default 50).
Noise and room effects are in :mod:`assist.speech.noise`.

SNR everywhere is the mean power of the active speech (the 10 ms frames within 30 dB of the loudest
one) over the noise power, in dB (:func:`speech_power`).
"""
from __future__ import annotations

import functools
import hashlib
import os
import shutil
import subprocess
from dataclasses import dataclass

import numpy as np

RATE = 16000
#: the voices of the original bench and tests (all in the tuning part of the data set)
VOICES = ("en-us", "en-gb", "en-us+f2", "en-us+m3")
#: where synthesised utterances are kept between runs (gitignored: under build/)
CACHE = os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", "..", "build", "speech-cache")


def available():
    """None when espeak-ng and sox are both on PATH, else the reason they are not."""
    missing = [p for p in ("espeak-ng", "sox") if shutil.which(p) is None]
    return None if not missing else f"{' and '.join(missing)} not installed"


def _voice_table(kind):
    out = subprocess.run(["espeak-ng", f"--voices={kind}"], capture_output=True, text=True, check=True).stdout
    return [line.split() for line in out.splitlines()[1:] if line.strip()]


@functools.lru_cache(maxsize=1)
def english_voices():
    """The espeak-ng English voices that need no MBROLA data, by language code (e.g. ``en-gb-scotland``).

    espeak-ng lists some languages twice (``en-us`` is also an MBROLA voice); the ``gmw/`` file is the
    espeak-ng voice.  Returned in espeak-ng's order.
    """
    out = []
    for cols in _voice_table("en"):
        lang, path = cols[1], cols[4]
        if path.startswith("gmw/") and lang not in out:
            out.append(lang)
    return tuple(out)


@functools.lru_cache(maxsize=1)
def variants():
    """Every espeak-ng voice variant (``!v/NAME`` files), by the name ``-v VOICE+NAME`` takes."""
    return tuple(cols[4].split("/", 1)[1] for cols in _voice_table("variant") if cols[4].startswith("!v/"))


@dataclass(frozen=True)
class Speaker:
    """One synthetic talker.

    Attributes
    ----------
    voice : str
        espeak-ng voice (language code, e.g. ``en-gb-x-rp``).
    variant : str or None
        espeak-ng variant (``f2``, ``Annie``, ...), or None for the voice's own.
    rate : int
        Speaking rate, words per minute (espeak-ng's default is 175).
    pitch : int
        Pitch, 0-99 (default 50).
    """
    voice: str
    variant: str | None = None
    rate: int = 175
    pitch: int = 50

    @property
    def spec(self):
        """The ``-v`` argument of espeak-ng."""
        return self.voice + (f"+{self.variant}" if self.variant else "")

    def __str__(self):
        return f"{self.spec}@{self.rate}wpm/p{self.pitch}"


def _espeak(text, spec, speed, pitch):
    argv = ["espeak-ng", "-v", spec, "--stdout"] + (["-s", str(int(speed))] if speed else []) + \
        (["-p", str(int(pitch))] if pitch is not None else []) + [text]
    wav = subprocess.run(argv, capture_output=True, check=True).stdout
    raw = subprocess.run(["sox", "-q", "-t", "wav", "-", "-t", "raw", "-r", str(RATE), "-c", "1", "-b", "16",
                          "-e", "signed-integer", "-L", "-"], input=wav, capture_output=True, check=True).stdout
    return np.frombuffer(raw, "<i2").astype(np.int16)


def synthesize(text, voice="en-us", speed=None, pitch=None, cache=None):
    """``text`` spoken by espeak-ng as 16 kHz mono int16 samples.

    Parameters
    ----------
    text : str
        What to say.
    voice : str or Speaker
        An espeak-ng ``-v`` argument (``en-us``, ``en-gb+f2``), or a :class:`Speaker` (its rate and
        pitch then apply unless ``speed`` / ``pitch`` are given).
    speed : int, optional
        Words per minute.
    pitch : int, optional
        0-99.
    cache : str, optional
        A folder to keep the result in (``.npy`` named by a hash of the arguments), e.g. :data:`CACHE`.
    """
    if isinstance(voice, Speaker):
        voice, speed, pitch = voice.spec, speed or voice.rate, voice.pitch if pitch is None else pitch
    if cache is None:
        return _espeak(text, voice, speed, pitch)
    key = hashlib.sha1(repr((text, voice, speed, pitch)).encode()).hexdigest()[:20]
    path = os.path.join(cache, key[:2], key + ".npy")
    try:
        return np.load(path)
    except (OSError, ValueError):
        pass
    x = _espeak(text, voice, speed, pitch)
    os.makedirs(os.path.dirname(path), exist_ok=True)
    tmp = f"{path}.{os.getpid()}.tmp.npy"
    np.save(tmp, x)
    os.replace(tmp, path)
    return x


def frame_powers(x, frame=160):
    """Mean power of each ``frame``-sample frame of ``x`` (10 ms at 16 kHz), int16 units squared."""
    x = np.asarray(x, np.float64)
    n = len(x) // frame * frame
    return np.mean(x[:n].reshape(-1, frame) ** 2, axis=1)


def speech_power(x):
    """Mean power of the active 10 ms frames of ``x`` (within 30 dB of the loudest), int16 units squared."""
    p = frame_powers(x)
    if len(p) == 0:
        x = np.asarray(x, np.float64)
        return float(np.mean(x ** 2)) if len(x) else 0.0
    return float(np.mean(p[p >= p.max() * 1e-3]))


def active_span(x):
    """(first, last) sample of the active 10 ms frames of ``x`` (within 30 dB of the loudest), end exclusive."""
    p = frame_powers(x)
    on = np.nonzero(p >= p.max() * 1e-3)[0]
    return int(on[0]) * 160, int(on[-1] + 1) * 160


def with_noise(x, snr_db, rng, power=None):
    """``x`` plus white Gaussian noise ``snr_db`` below ``power`` (default: ``x``'s speech power)."""
    p = speech_power(x) if power is None else power
    y = np.asarray(x, np.float64) + rng.normal(0.0, np.sqrt(p / 10 ** (snr_db / 10)), len(x))
    return np.clip(np.rint(y), -32768, 32767).astype(np.int16)


def silence(seconds):
    """Digital silence (the recogniser adds its own noise floor)."""
    return np.zeros(int(round(seconds * RATE)), np.int16)
