"""The voice channel of a live session: a recogniser in a thread, commands through a queue.

:func:`listen` reads an audio source (a :class:`~assist.speech.sources.MicSource`, or any
iterable of 16 kHz int16 chunks) in a daemon thread, runs the :class:`Recognizer` on it and hands
every accepted :class:`Utterance` over like any second stream of the live loop
(:class:`assist.streams.BackgroundStream`); the main loop drains and sends them (``waldo live --voice``).
:func:`from_microphone` is that for the default capture device, as ``waldo live`` and ``waldo assist``
start it.
"""
from __future__ import annotations

import json
import sys

from waldo.assist.streams import BackgroundStream


def describe(command):
    """One readable line for a command: ``configuration 'Head'`` or ``keyframe {"what": "rotation"}``."""
    if command.configuration is not None:
        return f"configuration {command.configuration!r}"
    return command.name + (f" {json.dumps(command.args, sort_keys=True)}" if command.args else "")


def listen(recognizer, source):
    """Recognise speech from ``source`` in a background thread; a started :class:`~assist.streams.BackgroundStream`.

    ``source``: 16 kHz mono int16 chunks (a :class:`~assist.speech.sources.MicSource`, or any
    iterable); its ``close()`` (if any) is what :meth:`~assist.streams.BackgroundStream.stop` calls,
    which ends the capture program and so the recognition.  Every accepted
    :class:`~assist.speech.recognizer.Utterance` is kept until drained (commands are never dropped).
    """
    utterances = (u for u in recognizer.recognize(source) if u.accepted)
    return BackgroundStream(utterances, maxlen=None, stop=getattr(source, "close", None)).start()


def load_recognizer(grammar, engine, threshold=None):
    """A :class:`~assist.speech.recognizer.Recognizer` with ``engine``, saying so on stderr when the engine
    takes seconds to load (Moonshine)."""
    from waldo.assist.speech.recognizer import Recognizer
    if engine.startswith("moonshine"):
        print("waldo: loading the Moonshine speech model (a few seconds) ...", file=sys.stderr, flush=True)
    return Recognizer(grammar, engine=engine, threshold=threshold)


def from_microphone(grammar, engine, device=None):
    """:func:`listen` to capture device ``device`` (None: the default) with ``engine``.  The microphone is
    opened first, so a missing one fails at once, not after the model has loaded; it is closed again
    when the recogniser cannot be made."""
    from waldo.assist.speech import sources
    mic = sources.MicSource(device).open()
    try:
        rec = load_recognizer(grammar, engine)
    except BaseException:
        mic.close()
        raise
    return listen(rec, mic)
