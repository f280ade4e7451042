"""How well voice commands will work in this room: the noise, the speaker's SNR, the expected accuracy.

``waldo listen RIGMAP --mic --calibrate`` records a few seconds of the room (nobody speaking to
Waldo), then one spoken command, and reports:

* the noise level (dBFS) and kind: ``babble`` when the Silero VAD calls at least
  :data:`~assist.speech.endpoint.Q_BABBLE` of its frames speech (other people talking), ``fan``
  when at least :data:`LOW_SHARE` of its power lies below :data:`LOW_HZ` (fans, mains hum, air
  conditioning), else ``pink`` (broadband);
* the SNR of the spoken command, as the bench defines it (the speech's active power over the
  noise power, dB);
* the accuracy band that ``bench/speech.py`` measured on its held-out voices for that kind of noise
  between 3 dB below and 3 dB above that SNR, for the engine chosen (:data:`MEASURED`, interpolated
  linearly in SNR).
"""
from __future__ import annotations

import math

import numpy as np

from waldo.assist.speech.endpoint import Q_BABBLE
from waldo.assist.speech.vad import FRAME, RATE, SileroVad

LOW_HZ = 300.0
LOW_SHARE = 0.7
SPEECH_P = 0.5
#: held-out accuracy (%) by engine, noise kind and SNR (dB): ``bench/speech.py --engine E`` (the default
#: draw: 12 phrases per point, three held-out voices, Rigify's horse grammar, each engine's default
#: rejection; both engines on the same utterances; docs/speech.md)
MEASURED = {
    "moonshine": {
        "pink": ((0, 25.0), (5, 25.0), (10, 41.7), (20, 66.7)),
        "babble": ((0, 0.0), (5, 16.7), (10, 41.7), (20, 58.3)),
        "fan": ((0, 33.3), (5, 33.3), (10, 66.7), (20, 83.3)),
    },
    "moonshine-int8": {
        "pink": ((0, 25.0), (5, 33.3), (10, 41.7), (20, 66.7)),
        "babble": ((0, 0.0), (5, 16.7), (10, 50.0), (20, 58.3)),
        "fan": ((0, 41.7), (5, 33.3), (10, 66.7), (20, 83.3)),
    },
    "pocketsphinx": {
        "pink": ((0, 0.0), (5, 0.0), (10, 0.0), (20, 41.7)),
        "babble": ((0, 0.0), (5, 0.0), (10, 0.0), (20, 16.7)),
        "fan": ((0, 33.3), (5, 25.0), (10, 50.0), (20, 50.0)),
    },
}


def _dbfs(power):
    return 10.0 * math.log10(max(power, 1e-12) / 32768.0 ** 2)


def speech_probabilities(samples):
    """Silero's speech probability of each 32 ms frame of ``samples`` (int16)."""
    return SileroVad().feed(np.asarray(samples, np.int16))


def measure_noise(samples):
    """The room without the animator speaking.

    Returns
    -------
    dict
        ``power`` (int16 units squared), ``level_dbfs``, ``speech_fraction`` (of 32 ms frames) and
        ``kind`` (``babble``, ``fan`` or ``pink``).
    """
    x = np.asarray(samples, np.float64)
    p = speech_probabilities(samples)
    power = float(np.mean(x ** 2))
    spec = np.abs(np.fft.rfft(x - x.mean())) ** 2
    f = np.fft.rfftfreq(len(x), 1.0 / RATE)
    low = float(spec[f < LOW_HZ].sum() / max(spec.sum(), 1e-12))
    q = float(np.mean(p >= SPEECH_P)) if len(p) else 0.0
    kind = "babble" if q >= Q_BABBLE else "fan" if low >= LOW_SHARE else "pink"
    return {"power": power, "level_dbfs": _dbfs(power), "speech_fraction": q, "low_share": low, "kind": kind}


def measure_snr(samples, noise_power):
    """The SNR of speech in ``samples`` over a noise of ``noise_power``, dB, or None when no speech is heard.

    The speech's power is that of the 10 ms frames, within the 32 ms frames the VAD calls speech, whose
    power is at least twice the noise's, less the noise power; its active power counts those within
    30 dB of the loudest (as :func:`assist.speech.synth.speech_power`).
    """
    x = np.asarray(samples, np.float64)
    p = speech_probabilities(samples)
    on = np.nonzero(p >= SPEECH_P)[0]
    if len(on) < 3:
        return None
    seg = np.concatenate([x[i * FRAME:(i + 1) * FRAME] for i in on])
    fp = np.mean(seg[: len(seg) // 160 * 160].reshape(-1, 160) ** 2, axis=1) - noise_power
    fp = fp[fp > noise_power]              # frames at least twice the noise: the talker, not the room's ups
    if not len(fp):
        return None
    active = float(np.mean(fp[fp >= fp.max() * 1e-3]))
    return 10.0 * math.log10(active / max(noise_power, 1e-6))


def accuracy_at(kind, snr_db, engine="moonshine"):
    """The measured held-out accuracy (%) of ``engine`` for noise ``kind`` at ``snr_db``, interpolated (clamped
    at the ends)."""
    pts = MEASURED[engine][kind]
    return float(np.interp(snr_db, [s for s, _ in pts], [a for _, a in pts]))


def expected_band(kind, snr_db, engine="moonshine"):
    """(low, high) accuracy in % over ``snr_db - 3`` to ``snr_db + 3`` dB (the measured curve is not monotone)."""
    acc = [accuracy_at(kind, snr_db + d, engine) for d in np.linspace(-3.0, 3.0, 13)]
    return min(acc), max(acc)


def advice(kind, snr_db):
    """What to change, one sentence."""
    if snr_db is None:
        return "no speech was heard: check the microphone's level and say the phrase closer to it"
    if kind == "babble" and snr_db < 15:
        return ("other people's talk is close to your level: use a headset microphone (5 cm from the mouth "
                "instead of 50 cm is 20 dB more)")
    if snr_db < 10:
        return "the room is loud for this microphone: use a headset, or move the microphone closer"
    return "good: keep the microphone where it is"
