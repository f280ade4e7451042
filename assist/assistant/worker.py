"""One background thread with a stop flag: the lifecycle the assistant's devices, link and session share."""
from __future__ import annotations

import threading


class Worker:
    """Runs ``self._run`` in a daemon thread named ``name``; :meth:`stop` sets ``self._stop``, calls
    :meth:`_wake` (to release a thread blocked on something else), joins for ``join_s`` seconds, then
    :meth:`_stopped` (to let go of what the thread held)."""

    def __init__(self, name: str, join_s: float = 2.0):
        self._join_s = join_s
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, name=name, daemon=True)

    def _run(self):                      # pragma: no cover - every subclass has its own
        raise NotImplementedError

    def start(self):
        self._thread.start()
        return self

    def stop(self):
        self._stop.set()
        self._wake()
        self._thread.join(self._join_s)
        self._stopped()

    def _wake(self):
        pass

    def _stopped(self):
        pass
