"""Truncated and corrupt .oni files: clear errors naming the offset; the frames before still play."""
import re
import shutil
import struct

import numpy as np
import pytest

from waldo.capture.rgbd import OniFormatError, OniReader, OniWriter
from waldo.capture.rgbd.openni_runtime import candidate_dirs
from waldo.capture.rgbd.pattern import PatternSource

needs_openni = pytest.mark.skipif(not candidate_dirs(), reason="libOpenNI2 (libopenni2-dev) not installed")
N, DAMAGED = 10, 6          # damage the depth record of frame 6 (the 13th NEW_DATA record)


@pytest.fixture(scope="module")
def take(tmp_path_factory):
    d = tmp_path_factory.mktemp("damage")
    frames = list(PatternSource(N))
    w = OniWriter(d / "good.oni", frames[0].intrinsics)
    for f in frames:
        w.write(f)
    shutil.copy(d / "good.oni", d / "cut.oni")        # what a crash before close() leaves behind
    w.close()
    data = (d / "good.oni").read_bytes()
    # NEW_DATA record offsets, found by scanning for the record header bytes (not with our reader)
    starts = [m.start() for m in re.finditer(re.escape(b"NIR\x00" + struct.pack("<I", 0x0A)), data)]
    assert len(starts) == 2 * N
    at = starts[2 * DAMAGED]
    files = {
        "truncated": data[:at + 100],
        "bad_magic": data[:at] + b"JUNK" + data[at + 4:],
        "bad_size": data[:at + 16] + struct.pack("<I", 10**8) + data[at + 20:],
        "bad_header": b"XX" + data[2:],
    }
    for name, blob in files.items():
        (d / f"{name}.oni").write_bytes(blob)
    return d, frames, at


def _play_ours(path):
    got = []
    with pytest.raises(OniFormatError) as ei:
        with OniReader(path) as r:
            for fr in r:
                got.append(fr)
    return got, ei.value


@pytest.mark.parametrize("name", ["truncated", "bad_magic", "bad_size"])
def test_reader_names_offset_and_plays_frames_before(take, name):
    d, frames, at = take
    got, err = _play_ours(d / f"{name}.oni")
    assert err.offset == at and err.frames_before == DAMAGED
    assert f"byte {at}" in str(err) and str(d / f"{name}.oni") in str(err)
    assert len(got) == DAMAGED
    for a, b in zip(got, frames):
        assert np.array_equal(a.depth, b.depth) and np.array_equal(a.color, b.color)


def test_bad_header_refused_at_offset_0(take):
    d, _, _ = take
    with pytest.raises(OniFormatError) as ei:
        OniReader(d / "bad_header.oni")
    assert ei.value.offset == 0 and "not an .oni file" in str(ei.value)


def test_cut_off_recording_keeps_every_frame(take):
    d, frames, _ = take
    got, err = _play_ours(d / "cut.oni")
    assert len(got) == N and "cut off" in err.reason and err.offset == (d / "cut.oni").stat().st_size


@needs_openni
def test_libopenni2_on_damaged_files(take):
    """What libOpenNI2 itself does (see docs/oni.md), through our playback source."""
    from waldo.capture.rgbd.openni_source import OpenNIPlaybackSource
    d, frames, at = take
    # truncated: the seek table lies past the end, libOpenNI2 refuses to open; we locate the damage
    with pytest.raises(OniFormatError) as ei:
        OpenNIPlaybackSource(d / "truncated.oni", timeout_s=1.0)
    assert ei.value.offset == at and "cannot open" in str(ei.value)
    # bad record magic: it plays the frames before, then stalls
    src = OpenNIPlaybackSource(d / "bad_magic.oni", timeout_s=1.0)
    got = []
    with pytest.raises(OniFormatError) as ei:
        for fr in src:
            got.append(fr)
    src.close()
    assert len(got) == DAMAGED and ei.value.offset == at
    assert all(np.array_equal(a.depth, b.depth) for a, b in zip(got, frames))
    # cut off by a crash: frame count unknown (-1), every frame plays
    with OpenNIPlaybackSource(d / "cut.oni", timeout_s=1.0) as src:
        assert src.n_frames == -1
        got = list(src)
    assert len(got) == N and np.array_equal(got[-1].depth, frames[-1].depth)
