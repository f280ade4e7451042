"""The hip as an element stream: EV3-Poller-style samples from any RGB-D source.

:class:`HipStream` reads frames from a :class:`~capture.rgbd.frames.Source`
(``open_source("onipy:take.oni")``, an OpenNI2 device, a frames folder,
rendered scenes), runs a :class:`~capture.body.hip.HipTracker` on each and
yields :class:`HipSample` objects, which are :class:`capture.ev3.stream.Sample`
objects (``t``, ``seq``, ``values``, ``stale``, ``rtt_s``) with the channels
``hip.x``, ``hip.y``, ``hip.z`` in metres (user frame, docs/body.md), so a
live session can merge them with the brick's samples and a
:class:`~capture.take.TakeWriter` can record them (``write_record``).

Like the Poller, a frame without a fresh estimate (person lost) gives a stale
sample that repeats the last good values (None before the first), and a
sample whose processing took longer than ``stale_after_s`` is flagged stale.
"""
from __future__ import annotations

import threading
import time
from dataclasses import dataclass

from waldo.capture.ev3.stream import Element, Sample

from .hip import CHANNELS, HipEstimate, HipTracker

ELEMENTS = tuple(Element(c, "hip", "m", "camera", 0) for c in CHANNELS)


def skeleton_elements():
    """The skeleton's channels: every ``kinect.<Joint>.rot.<a>`` the Kinect joint set offers
    (mapping/data/kinect_v1.json; degrees) and ``kinect.<Joint>.loc.<a>`` of the 20 joints (metres)."""
    from waldo.mapping.kinect import KinectSource
    k = KinectSource.load()
    out = []
    for j in k.names:
        out += [Element(f"kinect.{j}.rot.{a}", "kinect", "deg", "camera", 0) for a in k.rot_axes(j)]
    for j in k.names:
        out += [Element(f"kinect.{j}.loc.{a}", "kinect", "m", "camera", 0) for a in "xyz"]
    return tuple(out)


@dataclass
class HipSample(Sample):
    """A :class:`~capture.ev3.stream.Sample` with the tracker's verdict.

    Attributes
    ----------
    confidence : float
        0-1 (see :class:`~capture.body.hip.HipEstimate`); 0 when lost.
    frame_t : float
        The frame's own timestamp (seconds of the source's clock).
    estimate : HipEstimate or None
        The full estimate (camera-frame position, anchor, ...).
    """
    confidence: float = 0.0
    frame_t: float = 0.0
    estimate: HipEstimate | None = None


@dataclass
class StreamStats:
    frames: int = 0
    tracked: int = 0
    lost: int = 0
    stale: int = 0

    def as_dict(self):
        return {"frames": self.frames, "tracked": self.tracked, "lost": self.lost, "stale": self.stale}


class HipStream:
    """Samples of the hip channels from an RGB-D source.

    Parameters
    ----------
    source : Source
        Any RGB-D source (iterable of RGBDFrame with ``close()``).
    tracker : HipTracker, optional
        Default: a fresh ``HipTracker()``.
    clock : callable
        Seconds; ``t`` of a sample is ``clock()`` at the frame's arrival minus ``t0``.
    t0 : float or None
        The clock value that is t = 0 (pass the EV3 poller's start to share its time base);
        default: when :meth:`records` starts.
    frame_time : bool
        Use the frames' own timestamps (from the first frame) as ``t`` instead of the
        clock: right for recordings played as fast as they can be read.
    stale_after_s : float
        A frame that took longer than this to process is flagged stale (seconds).
    """

    elements = list(ELEMENTS)

    def __init__(self, source, tracker: HipTracker | None = None, clock=time.perf_counter, t0=None,
                 frame_time=False, stale_after_s=0.1):
        self.source = source
        self.tracker = tracker or HipTracker()
        self.clock, self.t0, self.frame_time, self.stale_after_s = clock, t0, frame_time, stale_after_s
        self.stats = StreamStats()
        self.last: HipEstimate | None = None
        self._values = {c: None for c in CHANNELS}
        self._stop = threading.Event()
        self._seq = 0
        self._first_frame_t = None

    def _update(self, frame):
        """(estimate, tracked, values) of one frame."""
        est = self.tracker.update(frame)
        tracked = est.status == "tracked"
        return est, tracked, (est.values() if tracked else None)

    def stop(self):
        """Make :meth:`records` return after the current frame."""
        self._stop.set()

    def close(self):
        self.source.close()

    def sample(self, frame, arrived=None) -> HipSample:
        """Track one frame and return its sample (``arrived``: clock value when it came in)."""
        arrived = self.clock() if arrived is None else arrived
        if self.t0 is None:
            self.t0 = arrived
        est, tracked, values = self._update(frame)
        done = self.clock()
        if self._first_frame_t is None:
            self._first_frame_t = frame.timestamp
        t = (frame.timestamp - self._first_frame_t) if self.frame_time else arrived - self.t0
        self.stats.frames += 1
        if tracked:
            self.stats.tracked += 1
            self._values = values
        else:
            self.stats.lost += 1
        stale = not tracked or (done - arrived) > self.stale_after_s
        self.stats.stale += int(stale)
        s = HipSample(t, self._seq, dict(self._values), stale, done - arrived,
                      confidence=self._confidence(est) if tracked else 0.0, frame_t=frame.timestamp, estimate=est)
        self._seq += 1
        self.last = est
        return s

    @staticmethod
    def _confidence(est):
        return est.confidence

    def records(self, duration_s=None, max_frames=None):
        """Yield a :class:`HipSample` per frame until the source ends, :meth:`stop`, ``duration_s`` or ``max_frames``."""
        start = self.clock()
        if self.t0 is None:
            self.t0 = start
        if max_frames is not None and max_frames < 1:
            return
        n = 0
        for frame in self.source:
            arrived = self.clock()
            if self._stop.is_set() or (duration_s is not None and arrived - start > duration_s):
                return
            yield self.sample(frame, arrived)
            n += 1
            if max_frames is not None and n >= max_frames:
                return


class SkeletonStream(HipStream):
    """Samples of the skeleton's channels (:func:`skeleton_elements`) and the hip's (``hip.x/y/z``: the
    HipCenter joint) from an RGB-D source, per frame; like :class:`HipStream` otherwise.

    ``tracker`` is a :class:`~capture.body.tracker.SkeletonTracker` (default: a fresh one); a frame is
    stale when it took longer than ``stale_after_s`` (0.5 s: a late pose still beats a frozen one).  A sample's
    ``confidence`` is the body's; ``estimate`` the :class:`~capture.body.tracker.SkeletonEstimate`.
    """

    def __init__(self, source, tracker=None, stale_after_s=0.5, **kw):
        from .tracker import SkeletonTracker
        super().__init__(source, tracker or SkeletonTracker(), stale_after_s=stale_after_s, **kw)
        self.elements = list(ELEMENTS) + list(skeleton_elements())
        self._values = {e.id: None for e in self.elements}

    def _update(self, frame):
        est = self.tracker.update(frame)
        tracked = est.status == "tracked"
        if not tracked:
            return est, False, None
        v = {e.id: est.values.get(e.id) for e in self.elements}
        hip = est.joints_user[0]
        v.update({"hip.x": float(hip[0]), "hip.y": float(hip[1]), "hip.z": float(hip[2])})
        return est, True, v

    @staticmethod
    def _confidence(est):
        return est.body_confidence
