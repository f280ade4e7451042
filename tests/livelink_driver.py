"""Run a ``waldo`` command in a thread while the test's main thread ticks a live-link server,
as Blender's timer does on its main thread (shared by the ``waldo live`` tests)."""
import threading
import time

from waldo.assist.cli import main


def run_ticking(server, argv, during=None):
    """``main(argv)`` in a thread; tick ``server`` until it returns; ``during(t)`` each tick (seconds since start).

    Returns the command's exit status (None if it raised).
    """
    rc = {}
    worker = threading.Thread(target=lambda: rc.setdefault("rc", main(argv)))
    try:
        worker.start()
        t0 = time.monotonic()
        while worker.is_alive():
            server.tick()
            if during is not None:
                during(time.monotonic() - t0)
            time.sleep(0.002)
        for _ in range(50):
            server.tick()
    finally:
        worker.join(5)
        server.stop()
    return rc.get("rc")
