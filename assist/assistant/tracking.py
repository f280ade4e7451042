"""The tag tracker (and the hip) in a thread of their own: the latest camera frame in, the latest poses out.

The session composites *every* camera frame as it comes, with the newest poses this thread has; the
tracker meanwhile works on the newest frame there is and skips the ones that came while it worked
(it never queues).  So the view runs at the camera's rate whatever tracking costs, and an overlay is
at most one tracking period older than the picture under it (``age_ms`` in the state; the bench
prints it).  Poses are never extrapolated: a result is the tracker's for one real frame.
"""
from __future__ import annotations

import threading
import time
from dataclasses import dataclass

from .worker import Worker

RATE_WINDOW_S = 1.0              # tracking rate: results in the last this many seconds


@dataclass
class Tracked:
    """One tracking result: ``seq`` counts results; ``t_wall`` the camera frame's capture time (s);
    ``dets`` the tag detections; ``poses`` {brick id: 4x4 T_cam_brick, m} of the bricks tracked;
    ``tracker`` the tracker that made it; ``hip`` the hip estimate (None, or not asked for); ``passes`` the
    search passes the frame needed and the bricks still missing (:attr:`capture.tags.search.TagSearch.last`)."""
    seq: int
    t_wall: float
    dets: list
    poses: dict
    tracker: object
    ms: float
    hip: object = None
    error: str | None = None
    passes: tuple = ()


def track(tracker, frame):
    """(detections, {brick id: T_cam_brick}) of one RGB-D frame with a :class:`capture.tags.PropTracker`.

    The detections are the tracker's own (its region-of-interest search), so the outlines drawn are
    the very tags the poses came from."""
    K = frame.intrinsics.matrix()
    if tracker.search is not None:
        predicted, last = tracker.predictions(1, frame.timestamp)
        dets = tracker.search.find(frame.color, tracker.layout, predicted, K, last)
    else:
        dets = tracker.detector.detect(frame.color)
    poses = {b: p.T_cam_brick for b, p in tracker.track(frame, detections=dets).items() if p.status == "tracked"}
    return dets, poses


class Tracking(Worker):
    """Tracks the newest frame of ``camera`` (a :class:`.devices.CameraFeed`) with ``choose()``'s tracker.

    ``hip`` (a :class:`capture.body.HipTracker` or None) is updated too while ``want_hip()`` is true.
    """

    def __init__(self, camera, choose, hip=None, want_hip=lambda: False):
        self.camera, self.choose, self.hip, self.want_hip = camera, choose, hip, want_hip
        self._latest = None
        self.cpu_s = 0.0                 # CPU seconds spent tracking (bench figures)
        self._times = []
        self._lock = threading.Lock()
        Worker.__init__(self, "waldo-assist-tracking")

    def _run(self):
        seen, seq = 0, 0
        while not self._stop.is_set():
            got = self.camera.wait(seen, 0.1)
            if got is None:
                continue
            seen = self.camera.frames
            _t_perf, t_wall, frame = got
            t0, c0 = time.perf_counter(), time.thread_time()
            tracker = self.choose()
            dets, poses, hip, error = [], {}, None, None
            try:
                if tracker is not None:
                    dets, poses = track(tracker, frame)
            except Exception as e:           # noqa: BLE001 - a frame the tracker cannot take: said, skipped
                error = f"tracking failed on a frame ({type(e).__name__}: {e})"
            if self.hip is not None and self.want_hip():
                try:
                    est = self.hip.update(frame)
                    hip = est.values() if est.status == "tracked" else None
                except Exception as e:       # noqa: BLE001 - a hip failure must not stop the view
                    error = f"hip: {e}"
            seq += 1
            self.cpu_s += time.thread_time() - c0
            now = time.perf_counter()
            search = getattr(tracker, "search", None)
            last = (search.last or {}) if search is not None else {}
            passes = tuple(last.get("passes", ())) + tuple(f"missing {b}" for b in last.get("missing", ()))
            res = Tracked(seq, t_wall, dets, poses, tracker, 1000 * (now - t0), hip, error, passes)
            with self._lock:
                self._latest = res
                self._times = [t for t in self._times if now - t <= RATE_WINDOW_S] + [now]

    def latest(self):
        """The newest :class:`Tracked`, or None before the first."""
        with self._lock:
            return self._latest

    def rate_hz(self) -> float:
        """Tracking results per second over the last :data:`RATE_WINDOW_S`."""
        with self._lock:
            now = time.perf_counter()
            return len([t for t in self._times if now - t <= RATE_WINDOW_S]) / RATE_WINDOW_S
