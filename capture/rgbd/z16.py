"""OpenNI's ``16zT`` depth codec ("16-bit z with embedded tables"), decoder and encoder.

OpenNI2's recorder (``Recorder`` in libOpenNI2, NiViewer, the OpenNI2
Recorder tool) stores every DEPTH_1_MM frame with this codec
(``XnStreamCompressDepth16ZWithEmbTable`` / ``...Uncompress...`` in OpenNI2's
``XnStreamCompression.cpp``).  A frame is:

1. u16 ``n`` (little-endian), then ``n`` u16 values: the table, the distinct
   depth values of the frame in increasing order;
2. u16: the table index of the first pixel;
3. a byte stream of the differences between consecutive pixels' table
   indices, each ``d = previous - current``:

   ========================  =====================================================
   byte                      meaning
   ========================  =====================================================
   ``0xE0 + k`` (k 0..30)    ``2k`` pixels equal to the previous one
   ``0xFF, x`` (x >= 0x80)   one pixel, ``d = x - 192`` (|d| <= 63)
   ``0xFF, hi, lo`` (hi<0x80) one pixel with table index ``hi << 8 | lo``
   ``HL`` (< 0xE0)           pixels with ``d = H - 6``, then (L not F or D) ``d = L - 6``
   ``H F`` + the above       ``d = H - 6``, then a 0xFF-style tail without the 0xFF
   ``H D``                   one pixel ``d = H - 6`` (the odd last one)
   ========================  =====================================================

Indices are 16-bit and wrap, as in the C decoder.  :func:`decode` is
vectorised (numpy; tens of milliseconds per 640x480 frame); :func:`encode` is a
plain loop (tests and :class:`~capture.rgbd.oni_writer.OniWriter`'s
``depth_codec="16zT"``).
"""
from __future__ import annotations

import numpy as np


class Z16Error(ValueError):
    """A 16zT payload that cannot be decoded (truncated, or an index outside its table)."""


def _token_lengths(b: np.ndarray) -> np.ndarray:
    """Bytes taken by the token that would start at each position (1, 2 or 3)."""
    nxt = np.empty_like(b)
    nxt[:-1], nxt[-1:] = b[1:], 0x80
    long_tail = np.where(nxt & 0x80, 2, 3)
    tail = (b == 0xFF) | ((b < 0xE0) & ((b & 0x0F) == 0x0F))
    return np.where(tail, long_tail, 1).astype(np.int64)


def _token_starts(lengths: np.ndarray) -> np.ndarray:
    """Offsets of the tokens of the byte stream, given each position's would-be token length.

    Single-byte tokens just step on; only the (rarer) positions that would start
    a 2- or 3-byte token are walked one by one, to learn which of them really
    start one and which lie inside another.
    """
    inside = np.zeros(lengths.size + 3, bool)
    skip_to = 0
    for q in np.flatnonzero(lengths > 1).tolist():
        if q >= skip_to:
            skip_to = q + int(lengths[q])
            inside[q + 1:skip_to] = True
    return np.flatnonzero(~inside[:lengths.size])


def decode(payload: bytes, n_pixels: int) -> np.ndarray:
    """Decode one 16zT depth frame.

    Parameters
    ----------
    payload : bytes
        The NEW_DATA record's payload.
    n_pixels : int
        Width x height of the frame.

    Returns
    -------
    numpy.ndarray
        ``n_pixels`` uint16 depth values (millimetres), row by row.

    Raises
    ------
    Z16Error
        If the payload is truncated, holds more or fewer pixels than
        ``n_pixels``, or points outside its table.
    """
    buf = np.frombuffer(payload, np.uint8)
    if buf.size < 2:
        raise Z16Error("16zT frame shorter than its table size")
    n_table = int(buf[0]) | int(buf[1]) << 8
    head = 2 + 2 * n_table + 2
    if buf.size < head:
        raise Z16Error(f"16zT frame of {buf.size} bytes cannot hold its {n_table}-entry table")
    table = buf[2:2 + 2 * n_table].view("<u2").astype(np.uint16)
    first = int(buf[head - 2]) | int(buf[head - 1]) << 8
    b = buf[head:]
    all_lengths = _token_lengths(b) if b.size else np.zeros(0, np.int64)
    starts = _token_starts(all_lengths)
    tb = b[starts].astype(np.int64)
    b1 = np.append(b, [0, 0]).astype(np.int64)          # bytes after each token start (0 past the end)
    nx1, nx2 = b1[starts + 1], b1[starts + 2]
    lengths = all_lengths[starts]
    if starts.size and starts[-1] + lengths[-1] > b.size:
        raise Z16Error("16zT frame ends inside a value")
    hi, lo = tb >> 4, tb & 0x0F
    nib = tb < 0xE0
    run = (tb >= 0xE0) & (tb < 0xFF)
    ff = tb == 0xFF
    with_tail = ff | (nib & (lo == 0x0F))
    # Up to three output slots per token: [nibble H][nibble L or tail][...]; counts per token:
    n_first = np.where(nib, 1, 0)
    n_second = np.where(nib & (lo != 0x0F) & (lo != 0x0D), 1, 0)
    n_tail = np.where(with_tail, 1, 0)
    n_run = np.where(run, 2 * (tb - 0xE0), 0)
    counts = n_first + n_second + n_tail + n_run
    total = 1 + int(counts.sum())
    if total != n_pixels:
        raise Z16Error(f"16zT frame decodes to {total} pixels, expected {n_pixels}")
    # tail values: relative (x - 192) when x has bit 7, else absolute index hi << 8 | lo
    t_byte = np.where(ff, nx1, np.where(nib, nx1, 0))
    t_byte2 = np.where(ff, nx2, np.where(nib, nx2, 0))
    t_abs = (t_byte & 0x80) == 0
    t_val = np.where(t_abs, (t_byte << 8) | t_byte2, t_byte - 192)
    # one row per token, slots: H, L, tail, then the run (a single slot repeated)
    delta = np.zeros(total, np.int64)
    is_abs = np.zeros(total, bool)
    absval = np.zeros(total, np.int64)
    is_abs[0], absval[0] = True, first
    base = 1 + np.concatenate(([0], np.cumsum(counts)[:-1])) if counts.size else np.zeros(0, np.int64)
    i_h = base[n_first == 1]
    delta[i_h] = hi[n_first == 1] - 6
    m2 = n_second == 1
    delta[base[m2] + 1] = lo[m2] - 6
    mt = n_tail == 1
    i_t = base[mt] + n_first[mt]
    rel = ~t_abs[mt]
    delta[i_t[rel]] = t_val[mt][rel]
    is_abs[i_t[~rel]] = True
    absval[i_t[~rel]] = t_val[mt][~rel]
    # runs: delta 0 (already)
    step = np.where(is_abs, 0, -delta)
    c = np.cumsum(step)
    last = np.maximum.accumulate(np.where(is_abs, np.arange(total), 0))
    idx = (absval[last] + c - c[last]) & 0xFFFF
    if idx.size and int(idx.max()) >= n_table:
        raise Z16Error(f"16zT frame points at table entry {int(idx.max())} of {n_table}")
    return table[idx]


def encode(depth: np.ndarray) -> bytes:
    """Encode one depth frame as 16zT, as OpenNI2's recorder does.

    Parameters
    ----------
    depth : numpy.ndarray
        uint16 depth image (millimetres), any shape; encoded row by row.

    Returns
    -------
    bytes
        The payload (decodable by libOpenNI2 and by :func:`decode`).

    Notes
    -----
    OpenNI2's encoder writes a pending run of repeated pairs *after* an odd
    last pixel; this one writes it before, which is what its decoder reads
    back correctly.  Every other byte is the same.
    """
    flat = np.ascontiguousarray(depth, dtype=np.uint16).ravel()
    if flat.size == 0:
        raise ValueError("an empty depth frame cannot be encoded")
    values, index = np.unique(flat, return_inverse=True)
    if values.size > 0x7FFF:
        raise ValueError("16zT tables hold at most 32767 distinct values")
    out = bytearray()
    out += int(values.size).to_bytes(2, "little") + values.astype("<u2").tobytes()
    idx = index.astype(np.int64).tolist()
    out += idx[0].to_bytes(2, "little")
    stage, char, zeros = 0, 0, 0
    last = idx[0]

    def flush_zeros():
        nonlocal zeros
        if zeros:
            out.append(0xE0 + zeros)
            zeros = 0

    for cur in idx[1:]:
        d = last - cur
        if -6 <= d <= 6:
            if stage == 0:
                char, stage = (d + 6) << 4, 1
            else:
                char += d + 6
                stage = 0
                if char == 0x66:
                    zeros += 1
                    if zeros == 15:
                        out.append(0xEF)
                        zeros = 0
                else:
                    flush_zeros()
                    out.append(char)
        else:
            flush_zeros()
            out.append(0xFF if stage == 0 else char + 0x0F)
            stage = 0
            if -63 <= d <= 63:
                out.append(d + 192)
            else:
                out += bytes((cur >> 8, cur & 0xFF))
        last = cur
    flush_zeros()
    if stage:
        out.append(char + 0x0D)
    return bytes(out)
