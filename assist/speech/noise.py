"""Room noise for test speech: white, pink, background speech, a fan with mains hum, reverberation.

Every generator returns float64 samples at 16 kHz with unit mean power (``mean(x**2) == 1``);
:func:`mix` scales one to a given SNR below a speech signal's active power
(:func:`assist.speech.synth.speech_power`).  Used by ``bench/speech.py`` and the speech tests.

* ``white``: Gaussian.
* ``pink``: Gaussian shaped to a 1/f power spectrum (-3 dB per octave) above 20 Hz.
* ``babble``: background speech, ``talkers`` streams of other utterances (each a random sequence of
  the given clips with 0.1-0.6 s pauses, at equal power) summed -- the "other people talking".
* ``fan``: 50 Hz mains hum with its harmonics to 400 Hz, plus broadband noise with a 1/f^2 (brown)
  spectrum above 60 Hz, amplitude-modulated at a blade rate of 12 Hz; the two parts at equal power.
* :func:`reverberate`: convolution with a synthetic room impulse response (exponentially decaying
  Gaussian noise, ``rt60`` seconds, after a unit direct path).
"""
from __future__ import annotations

import numpy as np
from scipy.signal import fftconvolve

from waldo.assist.speech.synth import RATE, speech_power

KINDS = ("white", "pink", "babble", "fan")


def _unit(x):
    x = np.asarray(x, np.float64)
    p = np.mean(x ** 2)
    return x / np.sqrt(p) if p > 0 else x


def _shaped(n, rng, exponent, f_lo):
    """Gaussian noise with power spectrum ~ f**-exponent above ``f_lo`` Hz (zero below), unit power."""
    spec = np.fft.rfft(rng.normal(size=n))
    f = np.fft.rfftfreq(n, 1.0 / RATE)
    gain = np.zeros_like(f)
    gain[f >= f_lo] = f[f >= f_lo] ** (-exponent / 2.0)
    return _unit(np.fft.irfft(spec * gain, n))


def white(n, rng):
    """``n`` samples of white Gaussian noise, unit power."""
    return _unit(rng.normal(size=n))


def pink(n, rng):
    """``n`` samples of pink (1/f) noise, unit power."""
    return _shaped(n, rng, 1.0, 20.0)


def fan(n, rng):
    """``n`` samples of a fan beside mains hum (module docstring), unit power."""
    t = np.arange(n) / RATE
    hum = sum(rng.uniform(0.3, 1.0) / k * np.sin(2 * np.pi * 50.0 * k * t + rng.uniform(0, 2 * np.pi))
              for k in range(1, 9))
    air = _shaped(n, rng, 2.0, 60.0) * (1.0 + 0.3 * np.sin(2 * np.pi * 12.0 * t))
    return _unit(_unit(hum) + _unit(air))


def babble(n, rng, clips, talkers=4):
    """``n`` samples of background speech: ``talkers`` streams of ``clips`` (int16 arrays), unit power."""
    if not clips:
        raise ValueError("babble needs speech clips")
    total = np.zeros(n)
    for _ in range(talkers):
        skip = int(rng.uniform(0, 1.5) * RATE)                # each talker starts mid-sentence
        stream, filled = [], 0
        while filled < n + skip:
            c = _unit(clips[rng.integers(len(clips))])
            gap = np.zeros(int(rng.uniform(0.1, 0.6) * RATE))
            stream += [c, gap]
            filled += len(c) + len(gap)
        s = np.concatenate(stream)[skip:skip + n]
        total += _unit(s)
    return _unit(total)


def make(kind, n, rng, clips=None):
    """``n`` samples of noise ``kind`` (one of :data:`KINDS`), unit power."""
    if kind == "white":
        return white(n, rng)
    if kind == "pink":
        return pink(n, rng)
    if kind == "fan":
        return fan(n, rng)
    if kind == "babble":
        return babble(n, rng, clips)
    raise ValueError(f"unknown noise {kind!r}; one of {', '.join(KINDS)}")


def room_response(rng, rt60=0.5, length_s=None):
    """A synthetic room impulse response: a unit direct path, then Gaussian noise decaying by 60 dB in ``rt60`` s.

    The reverberant tail starts 5 ms after the direct path and carries as much energy as it
    (a direct-to-reverberant ratio of 0 dB, a few metres from the talker in a small room).
    """
    length = int((length_s or rt60) * RATE)
    t = np.arange(length) / RATE
    tail = rng.normal(size=length) * 10 ** (-3.0 * t / rt60)
    tail[: int(0.005 * RATE)] = 0.0
    tail /= np.sqrt(np.sum(tail ** 2))
    h = tail
    h[0] = 1.0
    return h


def reverberate(x, rng, rt60=0.5):
    """``x`` (any dtype) convolved with :func:`room_response`, float64, same length as ``x``."""
    return fftconvolve(np.asarray(x, np.float64), room_response(rng, rt60))[: len(x)]


def mix(speech, noise, snr_db, speech_pow=None):
    """``speech + noise`` with the noise scaled ``snr_db`` below the speech's active power, as int16.

    Parameters
    ----------
    speech : array
        The foreground, int16 units (any length; ``noise`` must be as long).
    noise : array
        Unit-power noise (from :func:`make`), or None for none.
    snr_db : float
        Speech power over noise power, dB.
    speech_pow : float, optional
        The speech's active power (default :func:`speech_power` of ``speech``), int16 units squared.
    """
    y = np.asarray(speech, np.float64)
    if noise is not None:
        p = speech_power(speech) if speech_pow is None else speech_pow
        y = y + np.asarray(noise, np.float64) * np.sqrt(p / 10 ** (snr_db / 10))
    return np.clip(np.rint(y), -32768, 32767).astype(np.int16)
