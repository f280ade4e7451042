"""Pure-Python reader of ``.oni`` recordings that survives damage.

libOpenNI2 either refuses a damaged file or stalls at the damage; this reader
checks every record header (magic, sizes, type, node, frame-id order, the
back-link to the previous frame) and, at the first inconsistency or at an
early end of file, raises :class:`~capture.rgbd.errors.OniFormatError` naming
the byte offset -- after yielding every complete frame before it.

Supported: depth (DEPTH_1_MM) uncompressed (``NONE``, what
:mod:`capture.rgbd.oni_writer` writes by default) or ``16zT`` (what OpenNI2's
own recorder, NiViewer and real devices' recordings use; :mod:`capture.rgbd.z16`),
and colour (RGB888, ``NONE``).  Video modes must be 1..4096 pixels a side;
timestamps must not go back within a stream.  Only regular files are read (a
FIFO or device is refused at once rather than waited on).  The format has no
checksums, so flipped bits inside pixel data cannot be detected.
"""
from __future__ import annotations

import os
import stat
import struct
from dataclasses import dataclass, field
from pathlib import Path
from typing import Iterator

import numpy as np

from . import oni_format as F
from . import z16
from .errors import OniFormatError, RGBDError
from .frames import Intrinsics, RGBDFrame

KINECT_FOV = (1.0210176, 0.7959940)   # 58.5 x 45.6 degrees (radians), used when a file has no xnFOV
MAX_SIDE = 4096                       # largest width or height accepted (pixels)
CODECS = {"depth": (F.CODEC_NONE, F.CODEC_16ZT), "color": (F.CODEC_NONE,)}


@dataclass
class OniStream:
    """One node (stream) of a recording, as declared before its data."""

    node_id: int
    name: str
    kind: str                    # "depth", "color" or "other"
    codec: bytes
    n_frames: int                # as declared (all ones while a recording is unfinished)
    min_ts: int                  # microseconds
    max_ts: int                  # microseconds
    props: dict = field(default_factory=dict)   # property name -> int, float or bytes
    prop_pos: dict = field(default_factory=dict)  # property name -> byte offset of its record

    @property
    def mode(self) -> tuple[int, int, int]:
        """(width, height, fps) from ``xnMapOutputMode``."""
        raw = self.props.get("xnMapOutputMode")
        if not isinstance(raw, bytes) or len(raw) != F.MAP_OUTPUT_MODE.size:
            raise RGBDError(f"stream '{self.name}' has no valid xnMapOutputMode")
        return F.MAP_OUTPUT_MODE.unpack(raw)

    @property
    def frame_bytes(self) -> int:
        w, h, _ = self.mode
        return w * h * (2 if self.kind == "depth" else 3)

    @property
    def fov(self) -> tuple[float, float]:
        """(horizontal, vertical) field of view in radians."""
        raw = self.props.get("xnFOV")
        if isinstance(raw, bytes) and len(raw) == F.FOV.size:
            return F.FOV.unpack(raw)
        return KINECT_FOV

    @property
    def intrinsics(self) -> Intrinsics:
        """Waldo's stored intrinsics if present, else the pinhole model of ``xnFOV``."""
        w, h, _ = self.mode
        raw = self.props.get(F.WALDO_INTRINSICS_PROP)
        if isinstance(raw, bytes) and len(raw) == F.WALDO_INTRINSICS.size:
            fx, fy, cx, cy = F.WALDO_INTRINSICS.unpack(raw)
            return Intrinsics(fx, fy, cx, cy, w, h)
        return Intrinsics.from_fov(w, h, *self.fov)


@dataclass
class RawFrame:
    """One NEW_DATA record: a single depth or colour image."""

    node_id: int
    kind: str
    frame_id: int                # from 1
    timestamp_us: int
    offset: int                  # byte offset of the record
    image: np.ndarray            # HxW uint16 (depth) or HxWx3 uint8 (colour)


class OniReader:
    """Read an ``.oni`` file record by record.

    Parameters
    ----------
    path : str or Path
    check_codecs : bool
        Refuse, on opening, streams whose codec this reader cannot decode
        (False: only when such a frame is read; libOpenNI2 playback uses that).

    Raises
    ------
    OniFormatError
        If the header or the stream declarations are damaged (on opening), or
        later while iterating, at the first damaged record.
    """

    def __init__(self, path, check_codecs: bool = True):
        self.path = Path(path)
        self._check_codecs = check_codecs
        self._f = open_regular(self.path)
        self.size = os.fstat(self._f.fileno()).st_size
        self.streams: dict[int, OniStream] = {}
        try:
            self._read_header()
            self._data_start = self._read_declarations()
            self._check_streams()
        except BaseException:
            self._f.close()
            raise

    # -- helpers ----------------------------------------------------------
    def _damage(self, offset, reason):
        return OniFormatError(self.path, offset, reason)

    def _read_header(self):
        raw = self._f.read(F.FILE_HEADER_SIZE)
        if len(raw) < F.FILE_HEADER_SIZE:
            raise self._damage(0, f"file is {self.size} bytes, shorter than the 24-byte header")
        magic, major, minor, maint, build, max_ts, max_node = F.FILE_HEADER.unpack(raw)
        if magic != F.MAGIC:
            raise self._damage(0, f"not an .oni file (magic {magic!r}, expected b'NI10')")
        if (major, minor, maint) != F.VERSION[:3]:
            raise self._damage(4, f"unsupported .oni version {major}.{minor}.{maint}.{build}")
        self.max_ts, self.max_node_id = max_ts, max_node

    def _records(self, start) -> Iterator[tuple]:
        """Yield (offset, type, node, undo, fields bytes, payload size); raise OniFormatError on damage."""
        pos = start
        f, size = self._f, self.size
        while True:
            if pos == size:
                raise self._damage(pos, "file ends without an END record (recording cut off)")
            if pos + F.RECORD_HEADER_SIZE > size:
                raise self._damage(pos, f"truncated record header ({size - pos} of 28 bytes)")
            f.seek(pos)
            magic, rtype, node, fsize, psize, undo = F.RECORD_HEADER.unpack(f.read(F.RECORD_HEADER_SIZE))
            if magic != F.RECORD_MAGIC:
                raise self._damage(pos, f"bad record magic {magic!r}")
            if rtype not in F.RECORD_NAMES:
                raise self._damage(pos, f"unknown record type {rtype:#x}")
            if fsize < F.RECORD_HEADER_SIZE or fsize > 1 << 20:
                raise self._damage(pos, f"bad fields size {fsize}")
            if pos + fsize > size:
                raise self._damage(pos, f"truncated {F.RECORD_NAMES[rtype]} record")
            if pos + fsize + psize > size:
                raise self._damage(pos, f"truncated {F.RECORD_NAMES[rtype]} payload "
                                        f"({size - pos - fsize} of {psize} bytes)")
            fields = f.read(fsize - F.RECORD_HEADER_SIZE)
            yield pos, rtype, node, undo, fields, psize
            if rtype == F.END:
                return
            pos += fsize + psize

    @staticmethod
    def _string(buf, at):
        (n,) = struct.unpack_from("<I", buf, at)
        raw = buf[at + 4: at + 4 + n]
        if n == 0 or len(raw) != n or raw[-1:] != b"\x00":
            raise ValueError("bad string")
        return raw[:-1].decode("latin-1"), at + 4 + n

    def _read_declarations(self) -> int:
        """Parse records up to the first NEW_DATA; return its offset."""
        for pos, rtype, node, _undo, fields, psize in self._records(F.FILE_HEADER_SIZE):
            try:
                if rtype == F.NEW_DATA or rtype == F.END:
                    if not self.streams:
                        raise self._damage(pos, "no streams are declared before the data")
                    return pos
                if rtype == F.NODE_ADDED:
                    name, at = self._string(fields, 0)
                    ntype, codec, n, min_ts, max_ts, _seek = F.NODE_ADDED_FIELDS.unpack_from(fields, at)
                    kind = {F.NODE_TYPE_DEPTH: "depth", F.NODE_TYPE_IMAGE: "color"}.get(ntype, "other")
                    self.streams[node] = OniStream(node, name, kind, codec, n, min_ts, max_ts)
                elif rtype in (F.INT_PROPERTY, F.REAL_PROPERTY, F.GENERAL_PROPERTY, F.STRING_PROPERTY):
                    if node not in self.streams:
                        raise self._damage(pos, f"property for undeclared node {node}")
                    name, at = self._string(fields, 0)
                    (n,) = struct.unpack_from("<I", fields, at)
                    data = fields[at + 4: at + 4 + n]
                    if len(data) != n:
                        raise ValueError("short property")
                    value = (struct.unpack("<Q", data)[0] if rtype == F.INT_PROPERTY and n == 8 else
                             struct.unpack("<d", data)[0] if rtype == F.REAL_PROPERTY and n == 8 else data)
                    self.streams[node].props[name] = value
                    self.streams[node].prop_pos[name] = pos
            except (struct.error, ValueError):
                raise self._damage(pos, f"malformed {F.RECORD_NAMES[rtype]} record") from None
        raise AssertionError("unreachable")  # _records always returns via END or raises

    def _check_streams(self):
        """Refuse video modes and codecs that cannot be played (before any frame is read)."""
        for s in self.streams.values():
            if s.kind not in CODECS:
                continue
            at = s.prop_pos.get("xnMapOutputMode")
            try:
                w, h, _fps = s.mode
            except RGBDError:
                raise self._damage(at, f"stream '{s.name}' has no valid video mode (xnMapOutputMode)") from None
            if not (1 <= w <= MAX_SIDE and 1 <= h <= MAX_SIDE):
                raise self._damage(at, f"stream '{s.name}' declares a {w}x{h} video mode; "
                                       f"each side must be 1 to {MAX_SIDE} pixels")
            if s.codec not in CODECS[s.kind] and self._check_codecs:
                raise self._codec_error(s)

    def _codec_error(self, s):
        """The error for a stream in a codec this reader does not decode."""
        known = " or ".join(c.decode() for c in CODECS[s.kind])
        return RGBDError(f"{self.path}: the {s.kind} stream '{s.name}' uses codec "
                         f"{s.codec.decode('latin-1')!r}, which Waldo's reader does not decode "
                         f"({known} only); play it through libOpenNI2 (--openni)")

    # -- frames -----------------------------------------------------------
    def raw_frames(self) -> Iterator[RawFrame]:
        """Every image record in file order; raises OniFormatError at the first damage."""
        last_pos = {nid: 0 for nid in self.streams}
        last_id = {nid: 0 for nid in self.streams}
        last_ts = {nid: 0 for nid in self.streams}
        for pos, rtype, node, undo, fields, psize in self._records(self._data_start):
            if rtype != F.NEW_DATA:
                continue
            s = self.streams.get(node)
            if s is None:
                raise self._damage(pos, f"frame for undeclared node {node}")
            if len(fields) != F.NEW_DATA_FIELDS.size:
                raise self._damage(pos, "malformed NEW_DATA record")
            ts, frame_id = F.NEW_DATA_FIELDS.unpack(fields)
            if undo != last_pos[node]:
                raise self._damage(pos, "frame's link to the previous frame is wrong")
            if frame_id <= last_id[node]:
                raise self._damage(pos, f"frame id {frame_id} does not follow {last_id[node]}")
            if ts < last_ts[node]:
                raise self._damage(pos, f"timestamp {ts} us goes back in time (the previous frame's is "
                                        f"{last_ts[node]} us)")
            if ts > self.max_ts:
                raise self._damage(pos, f"timestamp {ts} us is past the file's last timestamp {self.max_ts} us")
            if s.kind not in CODECS:
                continue
            if s.codec not in CODECS[s.kind]:
                raise self._codec_error(s)
            w, h, _ = s.mode
            if s.codec == F.CODEC_NONE and psize != s.frame_bytes:
                raise self._damage(pos, f"frame has {psize} bytes, expected {s.frame_bytes}")
            self._f.seek(pos + F.RECORD_HEADER_SIZE + len(fields))
            data = self._f.read(psize)
            if s.codec == F.CODEC_16ZT:
                try:
                    image = z16.decode(data, w * h).reshape(h, w)
                except z16.Z16Error as e:
                    raise self._damage(pos, str(e)) from None
            elif s.kind == "depth":
                image = np.frombuffer(data, dtype="<u2").astype(np.uint16).reshape(h, w)
            else:
                image = np.frombuffer(data, dtype=np.uint8).reshape(h, w, 3).copy()
            last_pos[node], last_id[node], last_ts[node] = pos, frame_id, ts
            yield RawFrame(node, s.kind, frame_id, ts, pos, image)

    @property
    def depth_stream(self) -> OniStream | None:
        return next((s for s in self.streams.values() if s.kind == "depth"), None)

    @property
    def color_stream(self) -> OniStream | None:
        return next((s for s in self.streams.values() if s.kind == "color"), None)

    @property
    def intrinsics(self) -> Intrinsics:
        s = self.depth_stream or self.color_stream
        if s is None:
            raise RGBDError(f"{self.path} has neither a depth nor a colour stream")
        return s.intrinsics

    def __iter__(self) -> Iterator[RGBDFrame]:
        """Pair the k-th depth image with the k-th colour image into RGB-D frames.

        A stream that is missing is filled with zeros (invalid depth / black).
        On damage, raises OniFormatError whose ``frames_before`` counts the
        frames yielded.
        """
        k = self.intrinsics
        d_s, c_s = self.depth_stream, self.color_stream
        queues = {"depth": [], "color": []}
        n = 0
        try:
            for raw in self.raw_frames():
                queues[raw.kind].append(raw)
                if (d_s is None or queues["depth"]) and (c_s is None or queues["color"]):
                    d = queues["depth"].pop(0) if d_s else None
                    c = queues["color"].pop(0) if c_s else None
                    ref = d or c
                    depth = d.image if d else np.zeros((k.height, k.width), np.uint16)
                    color = c.image if c else np.zeros((k.height, k.width, 3), np.uint8)
                    if color.shape[:2] != depth.shape:
                        raise RGBDError(f"{self.path}: colour and depth sizes differ")
                    yield RGBDFrame(color, depth, ref.timestamp_us / 1e6, n, k)
                    n += 1
        except OniFormatError as e:
            raise e.with_frames_before(n) from None

    def close(self) -> None:
        self._f.close()

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()
        return False


def open_regular(path: Path):
    """Open ``path`` for reading if it is a regular file; never block on a FIFO or device.

    Raises
    ------
    RGBDError
        If it is missing, unreadable, or not a regular file.
    """
    try:
        fd = os.open(path, os.O_RDONLY | os.O_NONBLOCK | getattr(os, "O_CLOEXEC", 0))
    except FileNotFoundError:
        raise RGBDError(f"no such recording: {path}") from None
    except OSError as e:
        raise RGBDError(f"cannot open {path}: {e.strerror}") from None
    if not stat.S_ISREG(os.fstat(fd).st_mode):
        os.close(fd)
        raise RGBDError(f"{path} is not a regular file (a FIFO, device or folder); "
                        "copy the recording to a file first")
    os.set_blocking(fd, True)
    return os.fdopen(fd, "rb")
