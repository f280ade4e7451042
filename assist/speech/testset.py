"""The synthetic voice-command data set: who speaks, over what, and which part is held out.

Two disjoint parts (docs/speech.md):

* **tuning** -- everything that sets a parameter (the rejection threshold, the endpointer's margins)
  is measured on this part only: voices :data:`TUNING_VOICES`, two thirds of espeak-ng's variants,
  rates 150/175/210 wpm, pitches 40/50/60, the Drone's and the desk lamp's rig maps, the first
  out-of-grammar and background sentences.
* **held-out** -- what the bench's table reports: voices :data:`HELD_OUT_VOICES` (Scottish,
  Caribbean, New York), every third variant in espeak-ng's sorted list, rates 130/195/230, pitches
  30/45/70, Rigify's horse (70 bones, 56 configuration phrases), and other sentences for
  out-of-grammar speech and for the background talk.

An utterance is 0.8 s of lead-in, the phrase, 0.8 s after it, all under noise of one kind of
:mod:`assist.speech.noise` (or ``reverb``: the phrase reverberated in a 0.5 s room, under pink
noise) at an SNR; the noise covers the lead-in too, so the endpointer has heard the room first.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from waldo.assist.speech import noise, synth

TUNING_VOICES = ("en-us", "en-gb", "en-gb-x-rp", "en-gb-x-gbclan", "en-gb-x-gbcwmd")
HELD_OUT_VOICES = ("en-gb-scotland", "en-029", "en-us-nyc")
RATES = {"tuning": (150, 175, 210), "held-out": (130, 195, 230)}
PITCHES = {"tuning": (40, 50, 60), "held-out": (30, 45, 70)}
RIGS = {"tuning": ("drone", "lamp"), "held-out": ("horse",)}
NOISES = ("white", "pink", "babble", "fan", "reverb")
LEAD_S = 0.8
TAIL_S = 0.8
RT60_S = 0.5

OUT_OF_GRAMMAR = {
    "tuning": ["the weather is nice today", "can you hear me", "what time is it", "open the door",
               "good morning", "I think so", "hello world", "turn on the lights", "where is my phone",
               "that looks great", "let me think", "one more time", "banana", "coffee", "keyboard",
               "seven", "yesterday", "recorder", "frame", "lower", "put the kettle on",
               "did you save the file", "it is too dark in here", "move it a bit to the left"],
    "held-out": ["shall we have lunch now", "the printer is out of paper", "I will call you back",
                 "this chair is broken", "right", "okay", "wait a second", "nice one",
                 "where did I put my glasses", "that was the wrong key", "the arm looks strange",
                 "let us try that again", "press the button", "zoom in a little", "hang on",
                 "the battery is low", "give me the other motor", "not bad at all", "sorry",
                 "what are you doing"],
}
BACKGROUND = {
    "tuning": ["the meeting was moved to thursday afternoon", "could you pass me the blue folder please",
               "I think the train leaves at seven", "we should paint the kitchen a lighter colour",
               "my sister lives near the old harbour", "nobody remembered to water the plants",
               "the results will be ready by the end of the week", "he bought three new chairs for the office"],
    "held-out": ["the bus was late again this morning", "they are building a bridge across the river",
                 "she said the soup needed more salt", "our team won the match on saturday",
                 "the library closes early on sundays", "I lost my umbrella in the taxi",
                 "can we move the deadline to friday", "the garden looks lovely in spring"],
}


def variants(part):
    """The espeak-ng variants of a part (every third of the sorted list is held out), plus None."""
    allv = sorted(synth.variants(), key=str.lower)
    keep = [v for i, v in enumerate(allv) if (i % 3 == 2) == (part == "held-out")]
    return [None] + keep


def voices(part):
    """The espeak-ng voices of a part that this espeak-ng has."""
    have = set(synth.english_voices())
    return [v for v in (HELD_OUT_VOICES if part == "held-out" else TUNING_VOICES) if v in have]


def speaker(part, voice, rng):
    """A random :class:`~assist.speech.synth.Speaker` of ``part`` with espeak-ng voice ``voice``."""
    vs = variants(part)
    return synth.Speaker(voice, vs[rng.integers(len(vs))], int(rng.choice(RATES[part])),
                         int(rng.choice(PITCHES[part])))


def background_clips(part, cache=synth.CACHE):
    """The part's background sentences in each of its voices (the talkers of ``babble``)."""
    return [synth.synthesize(t, synth.Speaker(v, None, 175, p), cache=cache)
            for t in BACKGROUND[part] for v, p in zip(voices(part), (35, 55, 75, 45, 65))]


@dataclass
class Sample:
    """One test utterance: ``audio`` (int16, 16 kHz) with the phrase between ``start`` and ``end`` s."""
    audio: np.ndarray
    start: float
    end: float


def utterance(speech, kind, snr_db, rng, clips=None, lead_s=LEAD_S, tail_s=TAIL_S):
    """``speech`` (int16) framed by lead-in and tail under noise ``kind`` at ``snr_db`` dB (None: none).

    ``kind`` is one of :data:`NOISES` or ``"clean"``; ``clips`` are the talkers of ``babble``.
    ``start`` / ``end`` are the first and last active 10 ms frames of the phrase.
    """
    a, b = synth.active_span(speech)
    power = synth.speech_power(speech)
    fg = np.asarray(speech, np.float64)
    if kind == "reverb":
        fg = noise.reverberate(fg, rng, RT60_S)
    fg = np.concatenate([np.zeros(int(lead_s * synth.RATE)), fg, np.zeros(int(tail_s * synth.RATE))])
    if kind == "clean" or snr_db is None:
        n = None
    else:
        n = noise.make("pink" if kind == "reverb" else kind, len(fg), rng, clips)
    return Sample(noise.mix(fg, n, snr_db, power), lead_s + a / synth.RATE, lead_s + b / synth.RATE)
