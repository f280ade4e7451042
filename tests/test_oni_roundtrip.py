"""Our .oni writer -> libOpenNI2 playback (and our own reader): everything identical."""
import struct

import numpy as np
import pytest

from waldo.capture.rgbd import OniReader, write_oni
from waldo.capture.rgbd.openni_runtime import candidate_dirs
from waldo.capture.rgbd.pattern import DEFAULT_INTRINSICS as K, PatternSource

W, H = K.width, K.height


def synth_frames(n):
    """Test-pattern frames; their timestamps are deliberately not whole microseconds."""
    return list(PatternSource(n))


def ts_us(frame) -> int:
    """What the writer must store: the timestamp in whole microseconds."""
    return int(round(frame.timestamp * 1e6))

needs_openni = pytest.mark.skipif(not candidate_dirs(), reason="libOpenNI2 (libopenni2-dev) not installed")
N = 12


@pytest.fixture(scope="module")
def recording(tmp_path_factory):
    path = tmp_path_factory.mktemp("oni") / "take.oni"
    frames = synth_frames(N)
    assert write_oni(path, frames) == N
    return path, frames


# libOpenNI2 used directly, in a child process (it segfaults now and then while closing
# devices): dump what it plays -- raw bytes, timestamps, frame indices -- then os._exit.
LIB_PLAYER = r"""
import ctypes, json, os, sys
from openni import openni2 as oni
oni.initialize(sys.argv[2])
dev = oni.Device.open_file(sys.argv[1].encode())
dev.playback.set_speed(-1.0)
dev.playback.set_repeat_enabled(False)
ds, cs = dev.create_depth_stream(), dev.create_color_stream()
vm, cm = ds.get_video_mode(), cs.get_video_mode()
meta = {"n": [dev.playback.get_number_of_frames(ds), dev.playback.get_number_of_frames(cs)],
        "depth_mode": [vm.resolutionX, vm.resolutionY, int(vm.pixelFormat)],
        "color_mode": [cm.resolutionX, cm.resolutionY, int(cm.pixelFormat)], "frames": []}
ds.start(); cs.start()
with open(sys.argv[3], "wb") as out:
    while True:
        row = []
        for s in (ds, cs):
            if oni.wait_for_any_stream([s], 1.0) is None:
                break
            f = s.read_frame()
            out.write(ctypes.string_at(f.data, f.dataSize))
            row.append([int(f.timestamp), int(f.frameIndex), f.width, f.height, f.dataSize])
        if len(row) < 2:
            break
        meta["frames"].append(row)
print(json.dumps(meta), flush=True)
os._exit(0)
"""


@needs_openni
def test_libopenni2_plays_every_value_exactly(recording, tmp_path):
    import json
    import subprocess
    import sys
    path, frames = recording
    raw_path = tmp_path / "raw.bin"
    res = subprocess.run([sys.executable, "-c", LIB_PLAYER, str(path), candidate_dirs()[0], str(raw_path)],
                         capture_output=True, text=True, timeout=60)
    assert res.returncode == 0, res.stderr
    meta = json.loads(res.stdout)
    assert meta["n"] == [N, N]
    assert meta["depth_mode"] == [W, H, 100]      # ONI_PIXEL_FORMAT_DEPTH_1_MM
    assert meta["color_mode"] == [W, H, 200]      # ONI_PIXEL_FORMAT_RGB888
    assert len(meta["frames"]) == N               # and nothing after the last one (repeat off)
    raw, at = raw_path.read_bytes(), 0
    for k, (fr, (d, c)) in enumerate(zip(frames, meta["frames"])):
        assert d[:4] == [ts_us(fr), k + 1, W, H] and c[:4] == [ts_us(fr), k + 1, W, H]
        depth = np.frombuffer(raw, "<u2", count=W * H, offset=at).reshape(H, W)
        at += d[4]
        color = np.frombuffer(raw, np.uint8, count=W * H * 3, offset=at).reshape(H, W, 3)
        at += c[4]
        assert np.array_equal(depth, fr.depth) and np.array_equal(color, fr.color)
    assert at == len(raw)


@needs_openni
def test_playback_source_matches_and_reports_fov(recording):
    from waldo.capture.rgbd.openni_source import OpenNIPlaybackSource
    path, frames = recording
    with OpenNIPlaybackSource(path) as src:
        got = list(src)
        hfov, vfov = src.info["fov"]
    assert len(got) == N
    for a, b in zip(got, frames):
        assert a.index == b.index and int(round(a.timestamp * 1e6)) == ts_us(b)
        assert np.array_equal(a.depth, b.depth) and np.array_equal(a.color, b.color)
    assert got[0].intrinsics == K                       # our exact intrinsics survive the file
    assert (hfov, vfov) == pytest.approx(K.fov, rel=1e-6)  # FOV libOpenNI2 reports = the intrinsics' FOV


def test_our_reader_matches(recording):
    path, frames = recording
    with OniReader(path) as r:
        got = list(r)
        assert r.depth_stream.n_frames == N and r.color_stream.n_frames == N
    assert [int(round(f.timestamp * 1e6)) for f in got] == [ts_us(f) for f in frames]
    assert all(np.array_equal(a.depth, b.depth) and np.array_equal(a.color, b.color) for a, b in zip(got, frames))


def test_header_and_records_follow_platform_notes(recording):
    """Check the bytes against the layout in platform-notes section 6, parsed here by hand."""
    path, frames = recording
    data = path.read_bytes()
    magic, major, minor, maint, build, max_ts, max_node = struct.unpack_from("<4sBBHIQI", data, 0)
    assert (magic, major, minor, maint, build) == (b"NI10", 1, 0, 1, 0)
    assert max_ts == ts_us(frames[-1]) and max_node == 2
    # walk the records with offset + fieldsSize + payloadSize
    pos, types, names = 24, [], []
    while True:
        rmagic, rtype, node, fsize, psize, undo = struct.unpack_from("<4sIIIIQ", data, pos)
        assert rmagic == b"NIR\x00"
        types.append(rtype)
        if rtype in (0x03, 0x06):
            (n,) = struct.unpack_from("<I", data, pos + 28)
            names.append(data[pos + 32: pos + 32 + n - 1].decode())
        if rtype == 0x0B:
            break
        pos += fsize + psize
    assert pos + 28 == len(data)
    assert types.count(0x0A) == 2 * N and types.count(0x0E) == 2 and types.count(0x0D) == 2
    assert {"xnCropping", "xnMapOutputMode", "xnFOV", "oniPixelFormat"} <= set(names)
