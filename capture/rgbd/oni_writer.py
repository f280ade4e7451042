"""Write RGB-D frames as an OpenNI2 ``.oni`` recording that libOpenNI2 plays back.

The file holds a depth node (id 1, DEPTH_1_MM; codec ``NONE``, or ``16zT``
as OpenNI2's own recorder writes it) and an image node (id 2, RGB888, ``NONE``), and the properties libOpenNI2's player needs
(``xnCropping`` above all: without it the player drops every frame).  Like
OpenNI's own recorder, the header and node records carry "unknown" maxima
(all ones) until :meth:`OniWriter.close` patches in the real frame counts,
timestamps and seek tables, so a recording cut off by a crash still plays up
to its last complete frame.  See docs/oni.md for the layout.
"""
from __future__ import annotations

import struct
from pathlib import Path

import numpy as np

from . import oni_format as F
from . import z16
from waldo.mapping.outfile import backup_existing
from .frames import Intrinsics, RGBDFrame

DEPTH_NODE, COLOR_NODE = 1, 2


class _Node:
    def __init__(self, node_id, name, kind, bpp):
        self.id, self.name, self.kind, self.bpp = node_id, name, kind, bpp
        self.added_pos = 0          # offset of the NODE_ADDED record
        self.begin_pos = 0          # offset of the NODE_DATA_BEGIN record
        self.last_data_pos = 0      # offset of the previous NEW_DATA record
        self.entries = []           # (timestamp us, record offset) per frame
        self.min_ts = None
        self.max_ts = 0


class OniWriter:
    """Record RGB-D frames to an ``.oni`` file.

    Parameters
    ----------
    path : str or Path
        Output file.  An existing file is renamed to ``<name>.bak`` first.
    intrinsics : Intrinsics
        Camera intrinsics (pixels); gives the image size and the stored field of view.
    fps : int
        Nominal frame rate written into the video mode (frames per second).
    max_depth_mm : int
        ``xnDeviceMaxDepth`` (millimetres).
    depth_codec : bytes
        ``b"NONE"`` (uncompressed, the default) or ``b"16zT"`` (OpenNI2's
        lossless depth compression, :mod:`capture.rgbd.z16`).

    Notes
    -----
    Timestamps are stored in whole microseconds (``round(t * 1e6)``) and must
    not decrease.  Use as a context manager or call :meth:`close`.
    """

    def __init__(self, path, intrinsics: Intrinsics, fps: int = 30, max_depth_mm: int = 10000,
                 depth_codec: bytes = F.CODEC_NONE):
        self.path = Path(path)
        if depth_codec not in (F.CODEC_NONE, F.CODEC_16ZT):
            raise ValueError(f"depth codec {depth_codec!r} is not one of NONE, 16zT")
        self.depth_codec = depth_codec
        self.intrinsics = intrinsics
        w, h = int(intrinsics.width), int(intrinsics.height)
        if w * h * 3 > F.PLAYER_MAX_FRAME_BYTES:
            raise ValueError(f"{w}x{h} is larger than libOpenNI2's player accepts (1600x1200 RGB)")
        self.width, self.height, self.fps, self.max_depth_mm = w, h, int(fps), int(max_depth_mm)
        self.backup = backup_existing(self.path)
        self._nodes = [_Node(DEPTH_NODE, "Depth", "depth", 2), _Node(COLOR_NODE, "Image", "color", 3)]
        self._f = open(self.path, "w+b")
        self._last_ts = None
        self.frames = 0
        self._write_preamble()

    # -- layout -----------------------------------------------------------
    def _tell(self):
        return self._f.tell()

    def _record(self, rtype, node_id, fields=b"", payload=b"", undo_pos=0):
        pos = self._tell()
        self._f.write(F.pack_record(rtype, node_id, fields, len(payload), undo_pos))
        if payload:
            self._f.write(payload)
        return pos

    def _int_prop(self, node, name, value):
        self._record(F.INT_PROPERTY, node.id, F.pack_string(name) + struct.pack("<IQ", 8, int(value)))

    def _general_prop(self, node, name, data: bytes):
        self._record(F.GENERAL_PROPERTY, node.id, F.pack_string(name) + struct.pack("<I", len(data)) + data)

    def _node_added_fields(self, node, n_frames, min_ts, max_ts, seek_pos):
        depth = node.kind == "depth"
        node_type = F.NODE_TYPE_DEPTH if depth else F.NODE_TYPE_IMAGE
        codec = self.depth_codec if depth else F.CODEC_NONE
        return F.pack_string(node.name) + F.NODE_ADDED_FIELDS.pack(node_type, codec, n_frames,
                                                                  min_ts, max_ts, seek_pos)

    def _write_preamble(self):
        self._f.write(F.FILE_HEADER.pack(F.MAGIC, *F.VERSION, F.U64_MAX, len(self._nodes)))
        w, h, k = self.width, self.height, self.intrinsics
        mode = F.MAP_OUTPUT_MODE.pack(w, h, self.fps)
        hfov, vfov = k.fov
        for node in self._nodes:
            node.added_pos = self._record(F.NODE_ADDED, node.id,
                                          self._node_added_fields(node, F.U32_MAX, 0, F.U64_MAX, 0))
            self._int_prop(node, "oniRequiredFrameSize", w * h * node.bpp)
            self._int_prop(node, "xnIsGenerating", 1)
            if node.kind == "depth":
                self._int_prop(node, "xnDeviceMaxDepth", self.max_depth_mm)
            self._int_prop(node, "xnSupportedMapOutputModesCount", 1)
            self._general_prop(node, "xnSupportedMapOutputModes", mode)
            self._general_prop(node, "xnMapOutputMode", mode)
            depth = node.kind == "depth"
            self._int_prop(node, "xnPixelFormat", F.XN_PIXEL_FORMAT_GRAYSCALE_16_BIT if depth else F.XN_PIXEL_FORMAT_RGB24)
            self._int_prop(node, "oniPixelFormat", F.ONI_PIXEL_FORMAT_DEPTH_1_MM if depth else F.ONI_PIXEL_FORMAT_RGB888)
            self._general_prop(node, "xnFOV", F.FOV.pack(hfov, vfov))
            self._int_prop(node, "Cropping", 1)
            self._general_prop(node, "xnCropping", F.CROPPING.pack(0, 0, 0, 0, 0))
            self._general_prop(node, F.WALDO_INTRINSICS_PROP, F.WALDO_INTRINSICS.pack(k.fx, k.fy, k.cx, k.cy))
        for node in self._nodes:
            self._record(F.NODE_STATE_READY, node.id)
            node.begin_pos = self._record(F.NODE_DATA_BEGIN, node.id, F.DATA_BEGIN_FIELDS.pack(F.U32_MAX, F.U64_MAX))
        self._f.flush()

    # -- frames -----------------------------------------------------------
    def write(self, frame: RGBDFrame) -> None:
        """Append one frame (depth record, then colour record, same timestamp and frame id)."""
        if self._f is None:
            raise ValueError("writer is closed")
        if frame.depth.shape != (self.height, self.width):
            raise ValueError(f"frame is {frame.depth.shape[1]}x{frame.depth.shape[0]}, "
                             f"recording is {self.width}x{self.height}")
        depth = np.ascontiguousarray(frame.depth, dtype="<u2")
        self.write_raw(frame.timestamp, z16.encode(depth) if self.depth_codec == F.CODEC_16ZT else depth.tobytes(),
                       np.ascontiguousarray(frame.color, dtype=np.uint8).tobytes())

    def write_raw(self, timestamp: float, depth_payload: bytes, color_payload: bytes) -> None:
        """Append one frame whose payloads are already in the nodes' codecs.

        Parameters
        ----------
        timestamp : float
            Seconds; stored as whole microseconds, must not decrease.
        depth_payload : bytes
            The depth image in ``depth_codec`` (e.g. 16zT bytes copied from another recording).
        color_payload : bytes
            H x W x 3 RGB bytes.
        """
        if self._f is None:
            raise ValueError("writer is closed")
        ts = int(round(float(timestamp) * 1e6))
        if ts < 0 or (self._last_ts is not None and ts < self._last_ts):
            raise ValueError(f"timestamps must be >= 0 and not decrease (got {timestamp} s)")
        if len(color_payload) != self.width * self.height * 3:
            raise ValueError(f"colour payload of {len(color_payload)} bytes for a {self.width}x{self.height} frame")
        self._last_ts = ts
        frame_id = self.frames + 1
        payloads = (bytes(depth_payload), bytes(color_payload))
        for node, data in zip(self._nodes, payloads):
            pos = self._record(F.NEW_DATA, node.id, F.NEW_DATA_FIELDS.pack(ts, frame_id), data,
                               undo_pos=node.last_data_pos)
            node.last_data_pos = pos
            node.entries.append((ts, pos))
            node.min_ts = ts if node.min_ts is None else node.min_ts
            node.max_ts = ts
        self.frames = frame_id
        self._f.flush()

    # -- closing ----------------------------------------------------------
    def close(self) -> None:
        """Write seek tables and the END record, and patch counts and maxima in place."""
        if self._f is None:
            return
        f = self._f
        seek_pos = {}
        for node in self._nodes:
            self._record(F.NODE_REMOVED, node.id, undo_pos=node.added_pos)
            table = F.SEEK_ENTRY.pack(0, 0, 0) + b"".join(F.SEEK_ENTRY.pack(ts, 0, pos) for ts, pos in node.entries)
            seek_pos[node.id] = self._record(F.SEEK_TABLE, node.id, payload=table)
        self._record(F.END, 0)
        end = f.tell()
        max_ts = max((n.max_ts for n in self._nodes), default=0)
        for node in self._nodes:
            fields = self._node_added_fields(node, self.frames, node.min_ts or 0, node.max_ts,
                                             seek_pos[node.id] if self.frames else 0)
            f.seek(node.added_pos + F.RECORD_HEADER_SIZE)
            f.write(fields)
            f.seek(node.begin_pos + F.RECORD_HEADER_SIZE)
            f.write(F.DATA_BEGIN_FIELDS.pack(self.frames, node.max_ts))
        f.seek(0)
        f.write(F.FILE_HEADER.pack(F.MAGIC, *F.VERSION, max_ts, len(self._nodes)))
        f.seek(end)
        f.close()
        self._f = None

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()
        return False


def write_oni(path, frames, intrinsics: Intrinsics | None = None, fps: int = 30) -> int:
    """Write an iterable of :class:`RGBDFrame` to ``path``; returns the frame count.

    ``intrinsics`` defaults to the first frame's.
    """
    it = iter(frames)
    first = next(it, None)
    if first is None and intrinsics is None:
        raise ValueError("no frames to write and no intrinsics given")
    with OniWriter(path, intrinsics or first.intrinsics, fps=fps) as w:
        if first is not None:
            w.write(first)
            for fr in it:
                w.write(fr)
        return w.frames
