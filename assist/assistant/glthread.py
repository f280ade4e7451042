"""Every OpenGL call of the assistant runs in one thread.

The project's renderer keeps one EGL context per process (:func:`render.gl._context`), current in the
thread that created it; the assistant's threads (session, camera, tests' scene changes) therefore hand
their drawing to this one worker.  A process that already drew in another thread cannot host an
assistant (the tests run it in a child process, :mod:`.rig`).
"""
from __future__ import annotations

import time
from concurrent.futures import ThreadPoolExecutor

_POOL = ThreadPoolExecutor(1, thread_name_prefix="waldo-assist-gl")
_CPU = [0.0]                     # CPU seconds the GL thread spent in calls (bench figures)


def _timed(fn, args, kwargs):
    t = time.thread_time()
    try:
        return fn(*args, **kwargs)
    finally:
        _CPU[0] += time.thread_time() - t


def on_gl(fn, *args, **kwargs):
    """Run ``fn(*args, **kwargs)`` in the GL thread and return its result (exceptions are re-raised)."""
    return _POOL.submit(_timed, fn, args, kwargs).result()


def cpu_s() -> float:
    """CPU seconds spent so far in the GL thread's calls."""
    return _CPU[0]
