"""Every OpenGL call of the assistant runs in one thread.

The project's renderer keeps one EGL context per process (:func:`render.gl._context`), current in the
thread that created it; the assistant's threads (session, camera, tests' scene changes) therefore hand
their drawing to this one worker.  A process that already drew in another thread cannot host an
assistant (the tests run it in a child process, :mod:`.rig`).
"""
from __future__ import annotations

from concurrent.futures import ThreadPoolExecutor

_POOL = ThreadPoolExecutor(1, thread_name_prefix="waldo-assist-gl")


def on_gl(fn, *args, **kwargs):
    """Run ``fn(*args, **kwargs)`` in the GL thread and return its result (exceptions are re-raised)."""
    return _POOL.submit(fn, *args, **kwargs).result()
