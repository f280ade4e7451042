"""Byte layout of OpenNI2 ``.oni`` recordings (file format 1.0.1.0, little-endian).

Shared by :mod:`capture.rgbd.oni_writer` and :mod:`capture.rgbd.oni_reader`;
docs/oni.md describes the same layout in prose.  Only what Waldo writes and
reads is here: one depth node (DEPTH_1_MM, codec ``NONE`` or ``16zT``) and one
image node (RGB888, ``NONE``).
"""
from __future__ import annotations

import struct

MAGIC = b"NI10"
VERSION = (1, 0, 1, 0)                 # major, minor, maintenance, build
FILE_HEADER = struct.Struct("<4sBBHIQI")   # magic, major, minor, maint, build, maxTs, maxNodeId
FILE_HEADER_SIZE = FILE_HEADER.size        # 24 bytes
assert FILE_HEADER_SIZE == 24

RECORD_MAGIC = b"NIR\x00"
RECORD_HEADER = struct.Struct("<4sIIIIQ")  # magic, type, nodeId, fieldsSize, payloadSize, undoPos
RECORD_HEADER_SIZE = RECORD_HEADER.size    # 28 bytes
assert RECORD_HEADER_SIZE == 28

# Record types
INT_PROPERTY = 0x03
REAL_PROPERTY = 0x04
STRING_PROPERTY = 0x05
GENERAL_PROPERTY = 0x06
NODE_REMOVED = 0x07
NODE_DATA_BEGIN = 0x08
NODE_STATE_READY = 0x09
NEW_DATA = 0x0A
END = 0x0B
NODE_ADDED = 0x0D
SEEK_TABLE = 0x0E
RECORD_NAMES = {
    INT_PROPERTY: "INT_PROPERTY", REAL_PROPERTY: "REAL_PROPERTY", STRING_PROPERTY: "STRING_PROPERTY",
    GENERAL_PROPERTY: "GENERAL_PROPERTY", NODE_REMOVED: "NODE_REMOVED", NODE_DATA_BEGIN: "NODE_DATA_BEGIN",
    NODE_STATE_READY: "NODE_STATE_READY", NEW_DATA: "NEW_DATA", END: "END", NODE_ADDED: "NODE_ADDED",
    SEEK_TABLE: "SEEK_TABLE",
}

# Node types (XnProductionNodeType)
NODE_TYPE_DEPTH = 2
NODE_TYPE_IMAGE = 3

CODEC_NONE = b"NONE"                   # uncompressed
CODEC_16ZT = b"16zT"                   # 16-bit z with embedded tables (OpenNI's depth default)

# Pixel formats
XN_PIXEL_FORMAT_RGB24 = 1
XN_PIXEL_FORMAT_GRAYSCALE_16_BIT = 4
ONI_PIXEL_FORMAT_DEPTH_1_MM = 100
ONI_PIXEL_FORMAT_RGB888 = 200

NODE_ADDED_FIELDS = struct.Struct("<I4sIQQQ")   # after the name: type, codec, nFrames, minTs, maxTs, seekTablePos
NEW_DATA_FIELDS = struct.Struct("<QI")           # timestamp (microseconds), frame id (from 1)
DATA_BEGIN_FIELDS = struct.Struct("<IQ")         # nFrames, maxTs
SEEK_ENTRY = struct.Struct("<QIQ")               # timestamp, configuration id, record position (20 bytes, packed)
MAP_OUTPUT_MODE = struct.Struct("<III")          # xRes, yRes, fps
CROPPING = struct.Struct("<IHHHH")               # enabled, xOffset, yOffset, xSize, ySize
FOV = struct.Struct("<dd")                       # horizontal, vertical (radians)
WALDO_INTRINSICS = struct.Struct("<dddd")        # fx, fy, cx, cy (pixels) -- Waldo's own property
WALDO_INTRINSICS_PROP = "waldoIntrinsics"

U64_MAX = 2**64 - 1
U32_MAX = 2**32 - 1
# libOpenNI2's player buffer: 1600x1200 at 3 bytes per pixel, plus the record header.
PLAYER_MAX_FRAME_BYTES = 1600 * 1200 * 3


def pack_string(s: str) -> bytes:
    """An .oni string: u32 length including the terminating NUL, then the bytes."""
    b = s.encode("ascii") + b"\x00"
    return struct.pack("<I", len(b)) + b


def pack_record(rtype: int, node_id: int, fields: bytes, payload_size: int = 0, undo_pos: int = 0) -> bytes:
    """Header + fields of one record (the payload, if any, follows it)."""
    return RECORD_HEADER.pack(RECORD_MAGIC, rtype, node_id, RECORD_HEADER_SIZE + len(fields),
                              payload_size, undo_pos) + fields
