"""RGB-D sources backed by libOpenNI2: ``.oni`` playback and live devices.

libOpenNI2 runs in a child process (:mod:`capture.rgbd.openni_worker`) because
this build segfaults now and then while closing devices; the child streams
frames back over a pipe and a crash there cannot take Waldo down.

:class:`OpenNIPlaybackSource` plays a recording frame by frame (playback speed
-1, "manual": each read releases exactly the next frame, so playback is
deterministic and as fast as the caller reads).  :class:`OpenNIDeviceSource`
reads a live device (``open_any()``, a URI, or OpenNI2's test device
``b"Dummy"``), with depth-to-colour registration where the device supports it.
"""
from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path
from typing import Iterator

import numpy as np

from .errors import OniFormatError, RGBDError
from .frames import Intrinsics, RGBDFrame
from .oni_format import U32_MAX
from .oni_reader import KINECT_FOV, OniReader
from .openni_runtime import candidate_dirs
from .openni_worker import END, FRAME


class _WorkerSource:
    """Parent side of the worker pipe."""

    def _spawn(self, args: list[str], what: str) -> None:
        if not candidate_dirs():
            raise RGBDError("libOpenNI2 not found: install libopenni2-dev, or set WALDO_OPENNI2_DIR to a folder "
                            "holding libOpenNI2.so and OpenNI2/Drivers/")
        self._proc = subprocess.Popen([sys.executable, "-m", "waldo.capture.rgbd.openni_worker", *args],
                                      stdin=subprocess.DEVNULL, stdout=subprocess.PIPE, stderr=subprocess.DEVNULL)
        line = self._proc.stdout.readline()
        try:
            self.info = json.loads(line)
        except ValueError:
            self.close()
            raise RGBDError(f"libOpenNI2 failed on {what} (worker exit code {self._proc.returncode})") from None
        if not self.info.get("ok"):
            self.close()
            raise RGBDError(f"libOpenNI2 cannot open {what}: {self.info.get('error')}")
        w, h = self.info["width"], self.info["height"]
        self.intrinsics = Intrinsics.from_fov(w, h, *(self.info["fov"] or KINECT_FOV))
        self._sizes = (w * h * 2, w * h * 3)
        self.status = None        # after the end: 0 all frames, 1 the player stalled
        self.frames_read = 0

    def _frames(self, t0_rebase: bool) -> Iterator[RGBDFrame]:
        pipe = self._proc.stdout
        w, h = self.info["width"], self.info["height"]
        t0 = None
        while True:
            head = pipe.read(FRAME.size)
            if head[:4] == b"WEND" and len(head) >= END.size - 4:
                head += pipe.read(END.size - len(head))
                _, self.status, _sent = END.unpack(head)
                return
            if len(head) < FRAME.size or head[:4] != b"WFRM":
                self._proc.wait()
                raise RGBDError(f"the libOpenNI2 worker died (exit code {self._proc.returncode})")
            _, index, ts = FRAME.unpack(head)
            depth = pipe.read(self._sizes[0])
            color = pipe.read(self._sizes[1])
            if len(color) < self._sizes[1]:
                raise RGBDError("the libOpenNI2 worker stopped mid-frame")
            if t0 is None:
                t0 = ts if t0_rebase else 0
            self.frames_read += 1
            yield RGBDFrame(np.frombuffer(color, np.uint8).reshape(h, w, 3).copy(),
                            np.frombuffer(depth, "<u2").astype(np.uint16).reshape(h, w),
                            (ts - t0) / 1e6, index, self.intrinsics)

    def close(self) -> None:
        proc = getattr(self, "_proc", None)
        if proc is not None:
            proc.stdout.close()
            if proc.poll() is None:
                proc.kill()
            proc.wait()
            self._proc = None

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()
        return False


class OpenNIPlaybackSource(_WorkerSource):
    """Play an ``.oni`` file through libOpenNI2 (``Device.open_file``, speed -1), frame by frame.

    Parameters
    ----------
    path : str or Path
    timeout_s : float
        How long the player may take for one frame before it counts as stalled (seconds).

    Notes
    -----
    Timestamps are the recorded ones (seconds, not rebased).  Intrinsics come
    from Waldo's own property in the file if present, else from ``xnFOV``.
    ``n_frames`` is the declared count (-1 for a recording cut off before its
    writer closed it: then playback runs to the end of the data).  If the player
    stops short of a declared count (a damaged file), iteration raises
    :class:`OniFormatError` with the byte offset found by Waldo's reader.
    """

    def __init__(self, path, timeout_s: float = 2.0):
        self.path = Path(path)
        # Waldo's reader checks the declarations first: libOpenNI2 crashes on a 0x0 video mode
        # and blocks forever on a FIFO; a file it refuses here would not play there either.
        with OniReader(self.path, check_codecs=False) as r:
            declared = r.intrinsics
        try:
            self._spawn(["--file", str(self.path), "--timeout", str(timeout_s)], str(self.path))
        except RGBDError as e:
            damage = self._locate_damage(None, "libOpenNI2 cannot open it; play it with onipy:")
            raise (damage if damage.offset is not None else e) from None
        self.n_frames = int(self.info["n_frames"])
        if self.n_frames >= U32_MAX:
            self.n_frames = -1
        self.intrinsics = declared

    def __iter__(self) -> Iterator[RGBDFrame]:
        last = None
        for fr in self._frames(t0_rebase=False):
            if last is not None and fr.timestamp < last:
                raise self._locate_damage(self.frames_read - 1, "libOpenNI2 played a timestamp that goes back")
            last = fr.timestamp
            yield fr
        if self.status == 1 and self.n_frames >= 0 and self.frames_read < self.n_frames:
            raise self._locate_damage(self.frames_read)

    def _locate_damage(self, played: int | None, reason: str | None = None) -> OniFormatError:
        """The error for a failed (``played`` None) or stalled player, located by Waldo's reader."""
        reason = reason or f"libOpenNI2 stopped after {played} of {self.n_frames} frames"
        try:
            with OniReader(self.path) as r:
                for _ in r:
                    pass
        except OniFormatError as e:
            return OniFormatError(self.path, e.offset, f"{reason}; {e.reason}", e.frames_before)
        except RGBDError:
            pass
        return OniFormatError(self.path, None, reason, played or 0)


class OpenNIDeviceSource(_WorkerSource):
    """Frames from a live OpenNI2 device.

    Parameters
    ----------
    uri : bytes or None
        Device URI; None opens any attached device; ``b"Dummy"`` opens OpenNI2's test device.
    registration : bool
        Ask for depth-to-colour registration (ignored where unsupported; see ``registered``).
    timeout_s : float
        Seconds to wait for a frame before giving up.

    Notes
    -----
    Timestamps are seconds since the first frame.  Iteration is endless (stop
    it, e.g. with ``itertools.islice``, and call :meth:`close`).  Without a
    reported field of view (DummyDevice) the Kinect's 58.5 x 45.6 degrees is assumed.
    """

    def __init__(self, uri: bytes | None = None, registration: bool = True, timeout_s: float = 2.0):
        args = ["--any"] if uri is None else ["--uri", uri.decode()]
        if not registration:
            args.append("--no-registration")
        what = "any OpenNI2 device" if uri is None else f"OpenNI2 device '{uri.decode(errors='replace')}'"
        self._spawn(args + ["--timeout", str(timeout_s)], what)
        self.registered = bool(self.info["registered"])
        self.timeout_s = timeout_s

    def __iter__(self) -> Iterator[RGBDFrame]:
        yield from self._frames(t0_rebase=True)
        raise RGBDError(f"the device delivered no frame for {self.timeout_s} s")
