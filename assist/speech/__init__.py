"""Voice commands (paper §3.1, §4.1.5): each configuration is switched by saying its phrase, and the
animator speaks the animation commands ("insert keyframe", "next frame", ...).

* :mod:`.grammar`: the rig map's phrases and the fixed command vocabulary as a JSGF grammar, the
  pronunciation dictionary, and hypothesis -> command.
* :mod:`.recognizer`: voice-activity segmentation, one engine decoding each utterance, rejection;
  the engines: :mod:`.moonshine` (the default; with :mod:`.ortformat`, :mod:`.int8`, :mod:`.bpe`) and
  :mod:`.sphinx` (pocketsphinx with that grammar).
* :mod:`.sources`: 16 kHz mono int16 audio from WAV files or a microphone (arecord / sox ``rec``).
* :mod:`.voice`: the recogniser in a thread, commands through a queue (``waldo live --voice``).
* :mod:`.synth`: espeak-ng test speech with white noise (bench and tests).

See docs/speech.md for the vocabulary, the added pronunciations and the measured accuracy and latency.
"""

#: the speech engines (:func:`assist.speech.recognizer.make_engine`), here so that the commands' options can
#: name them without loading the recogniser
ENGINES = ("moonshine", "moonshine-int8", "pocketsphinx")
DEFAULT_ENGINE = "moonshine"
