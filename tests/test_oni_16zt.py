"""OpenNI2's 16zT depth codec: files libOpenNI2's own Recorder wrote play in Waldo's reader, and
16zT that Waldo encodes plays identically in libOpenNI2."""
import struct
import subprocess
import sys
import textwrap

import numpy as np
import pytest

from waldo.capture.rgbd import OniFormatError, OniReader, OniWriter
from waldo.capture.rgbd import oni_format as F
from waldo.capture.rgbd.frames import Intrinsics, RGBDFrame
from waldo.capture.rgbd.openni_runtime import candidate_dirs
from waldo.capture.rgbd.z16 import Z16Error, decode, encode

needs_openni = pytest.mark.skipif(not candidate_dirs(), reason="libOpenNI2 (libopenni2-dev) not installed")

RECORD = textwrap.dedent("""
    import os, sys, time
    from waldo.capture.rgbd.openni_runtime import openni2
    oni = openni2()
    dev = oni.Device(b"Dummy")
    ds = dev.create_depth_stream()
    ds.start()
    rec = oni.Recorder(sys.argv[1].encode())
    rec.attach(ds)
    rec.start()
    for _ in range(8):
        ds.read_frame()
    rec.stop()
    rec.close()
    os._exit(0)      # libOpenNI2 may crash while closing the DummyDevice (docs/oni.md)
""")


def test_hand_encoded_frame_from_the_codec_description():
    # depth 1000 1000 1001 0 1000: table [0, 1000, 1001], indices 1 1 2 0 1, first index 1,
    # differences (previous - current) 0 -1 | 2 -1 -> nibbles (0+6, -1+6) = 0x65, (2+6, -1+6) = 0x85
    payload = bytes.fromhex("0300" "0000e803e903" "0100" "6585")
    assert decode(payload, 5).tolist() == [1000, 1000, 1001, 0, 1000]
    # a run of 2k repeats is 0xE0 + k; 0xFF x is one pixel with difference x - 192; 0xFF hi lo an index
    assert decode(bytes.fromhex("0300" "0a001400e803" "0000" "e2" "ff0002"), 6).tolist() == [10] * 5 + [1000]
    assert decode(bytes.fromhex("0200" "0a001400" "0000" "ffbf"), 2).tolist() == [10, 20]    # 0xBF-192 = -1


def _awkward_depth(h=48, w=64, seed=3):
    """Zeros, flat runs, small steps, medium and large jumps, an odd pixel count."""
    rng = np.random.default_rng(seed)
    d = 900 + np.cumsum(rng.integers(-4, 5, (h, w)), axis=1)
    d[:, 20:30] = 1500
    d[5:15, 40:] = rng.integers(0, 9000, (10, w - 40))
    d[30:, :10] = 0
    d[20] = np.arange(w) * 40
    return np.clip(d, 0, 65535).astype(np.uint16)


def test_decode_inverts_encode_on_every_token_kind():
    d = _awkward_depth()
    for img in (d, d[:, :-1][:47, :61]):            # even and odd pixel counts
        assert np.array_equal(decode(encode(img), img.size), img.ravel())


def test_damaged_payloads_are_refused():
    p = encode(_awkward_depth())
    with pytest.raises(Z16Error):
        decode(p[:-3], 48 * 64)
    with pytest.raises(Z16Error):
        decode(p, 48 * 64 + 1)
    bad_index = bytes.fromhex("0100" "0a00" "0000" "ff0005")       # index 5 of a 1-entry table
    with pytest.raises(Z16Error):
        decode(bad_index, 2)


def _frames(n=4, h=48, w=64):
    k = Intrinsics(60.0, 60.0, w / 2, h / 2, w, h)
    base = _awkward_depth(h, w)
    rng = np.random.default_rng(0)
    return [RGBDFrame(rng.integers(0, 255, (h, w, 3), dtype=np.uint8), np.roll(base, 3 * i, axis=1),
                      i / 30, i, k) for i in range(n)]


def test_waldo_reader_reads_its_16zt_recording(tmp_path):
    frames = _frames()
    with OniWriter(tmp_path / "z.oni", frames[0].intrinsics, depth_codec=F.CODEC_16ZT) as w:
        for f in frames:
            w.write(f)
    got = list(OniReader(tmp_path / "z.oni"))
    assert len(got) == len(frames)
    assert all(np.array_equal(a.depth, b.depth) and np.array_equal(a.color, b.color) for a, b in zip(got, frames))


def test_damaged_16zt_frame_names_its_offset(tmp_path):
    frames = _frames(3)
    with OniWriter(tmp_path / "z.oni", frames[0].intrinsics, depth_codec=F.CODEC_16ZT) as w:
        for f in frames:
            w.write(f)
    data = bytearray((tmp_path / "z.oni").read_bytes())
    with OniReader(tmp_path / "z.oni") as r:
        second = [raw.offset for raw in r.raw_frames() if raw.kind == "depth"][1]
    struct.pack_into("<H", data, second + 28 + F.NEW_DATA_FIELDS.size, 60000)   # table size past the payload
    (tmp_path / "bad.oni").write_bytes(bytes(data))
    got = []
    with pytest.raises(OniFormatError) as ei:
        for fr in OniReader(tmp_path / "bad.oni"):
            got.append(fr)
    assert ei.value.offset == second and len(got) == 1


@needs_openni
def test_libopenni2_decodes_waldo_16zt_identically(tmp_path):
    from waldo.capture.rgbd.openni_source import OpenNIPlaybackSource
    frames = _frames()
    with OniWriter(tmp_path / "z.oni", frames[0].intrinsics, depth_codec=F.CODEC_16ZT) as w:
        for f in frames:
            w.write(f)
    with OpenNIPlaybackSource(tmp_path / "z.oni") as src:
        theirs = list(src)
    assert len(theirs) == len(frames)
    assert all(np.array_equal(a.depth, b.depth) for a, b in zip(theirs, frames))


@needs_openni
def test_recording_written_by_libopenni2_recorder(tmp_path):
    """libOpenNI2's Recorder (DummyDevice, 16zT): Waldo's reader plays it; the same libOpenNI2-encoded
    payloads, re-wrapped with xnCropping so that libOpenNI2's player delivers them, decode identically."""
    from waldo.capture.rgbd.openni_source import OpenNIPlaybackSource
    native = tmp_path / "native.oni"
    subprocess.run([sys.executable, "-c", RECORD, str(native)], timeout=60, check=True)
    r = OniReader(native)
    assert r.depth_stream.codec == F.CODEC_16ZT
    raws = list(r.raw_frames())
    assert len(raws) >= 4 and all(raw.image.shape == (240, 320) for raw in raws)
    payloads = []
    for raw in raws:
        r._f.seek(raw.offset)
        _, _, _, fsize, psize, _ = F.RECORD_HEADER.unpack(r._f.read(F.RECORD_HEADER_SIZE))
        r._f.seek(raw.offset + fsize)
        payloads.append((raw.timestamp_us, r._f.read(psize)))
    r.close()
    k = Intrinsics.from_fov(320, 240, 1.0, 0.8)
    with OniWriter(tmp_path / "rewrapped.oni", k, depth_codec=F.CODEC_16ZT) as w:
        for ts, p in payloads:
            w.write_raw(ts / 1e6, p, bytes(320 * 240 * 3))
    with OpenNIPlaybackSource(tmp_path / "rewrapped.oni") as src:
        theirs = [f.depth for f in src]
    assert len(theirs) == len(raws)
    assert all(np.array_equal(raw.image, d) for raw, d in zip(raws, theirs))
    valid = theirs[0][theirs[0] > 0]
    assert valid.size > 100 and valid.max() == 2000          # the Dummy pattern (docs/oni.md)
    out = subprocess.run([sys.executable, "-m", "waldo.assist.cli", "camera", "play", "--quiet", str(native)],
                         capture_output=True, text=True, timeout=60)
    assert out.returncode == 0 and f"{len(raws)} frames, 320x240" in out.stdout, out.stderr
