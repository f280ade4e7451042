"""Audio sources for the recogniser: 16 kHz mono int16 chunks.

* :func:`read_audio` / :func:`wav_chunks`: a WAV file of any rate, width and channel count (PCM
  through Python's ``wave`` + scipy's polyphase resampler; other encodings through ``sox`` when it
  is installed).
* :class:`MicSource`: the default capture device through ``arecord -f S16_LE -r 16000 -c 1 -t raw``
  (alsa-utils) or, failing that, sox's ``rec``, in a subprocess.  It fails with one sentence when
  neither program exists or there is no capture device.
"""
from __future__ import annotations

import os
import re
import select
import shutil
import subprocess
import wave

import numpy as np

from waldo.assist.errors import UserError

RATE = 16000
CHUNK_S = 0.1                 # seconds per chunk
FIRST_AUDIO_TIMEOUT_S = 3.0   # how long a capture program may take to deliver its first chunk


class SourceError(UserError):
    """No audio: a missing or unreadable file, no capture program, no capture device."""


def _to_16k_mono(x, rate):
    """float samples (frames x channels, int16 scale) -> int16 mono at 16 kHz."""
    x = x.mean(axis=1) if x.ndim == 2 else x
    if rate != RATE:
        from math import gcd

        from scipy.signal import resample_poly
        g = gcd(int(rate), RATE)
        x = resample_poly(x, RATE // g, int(rate) // g)
    return np.clip(np.rint(x), -32768, 32767).astype(np.int16)


def _read_pcm_wav(path):
    with wave.open(str(path), "rb") as w:
        width, channels, rate, n = w.getsampwidth(), w.getnchannels(), w.getframerate(), w.getnframes()
        raw = w.readframes(n)
    if width == 1:
        x = (np.frombuffer(raw, np.uint8).astype(np.float64) - 128.0) * 256.0
    elif width == 2:
        x = np.frombuffer(raw, "<i2").astype(np.float64)
    elif width == 3:
        b = np.frombuffer(raw, np.uint8).reshape(-1, 3).astype(np.int32)
        v = b[:, 0] | (b[:, 1] << 8) | (b[:, 2] << 16)
        x = (np.where(v >= 1 << 23, v - (1 << 24), v)).astype(np.float64) / 256.0
    elif width == 4:
        x = np.frombuffer(raw, "<i4").astype(np.float64) / 65536.0
    else:
        raise wave.Error(f"{8 * width}-bit samples")
    return _to_16k_mono(x.reshape(-1, channels), rate)


def _sox_message(line):
    """sox's last stderr line without its ``/usr/bin/sox FAIL formats:`` prefix."""
    return re.sub(r"^.*?\bFAIL( \w+)?: *", "", line.strip())


def _read_with_sox(path):
    sox = shutil.which("sox")
    if sox is None:
        return None
    r = subprocess.run([sox, "-q", str(path), "-t", "raw", "-r", str(RATE), "-c", "1", "-b", "16",
                        "-e", "signed-integer", "-L", "-"], capture_output=True)
    if r.returncode != 0:
        lines = r.stderr.decode(errors="replace").strip().splitlines()
        raise SourceError(f"{path} is not an audio file sox can read "
                          f"({_sox_message(lines[-1]) if lines else 'sox failed'})")
    return np.frombuffer(r.stdout, "<i2").astype(np.int16)


def read_audio(path):
    """A WAV (or any file sox reads) as 16 kHz mono int16 samples.

    Raises
    ------
    SourceError
        Missing or unreadable file, or an encoding neither ``wave`` nor sox can read.
    """
    if not os.path.isfile(path):
        raise SourceError(f"cannot read {path}: " + ("it is a folder" if os.path.isdir(path)
                                                     else "no such file"))
    try:
        return _read_pcm_wav(path)
    except (wave.Error, EOFError, ValueError) as e:
        out = _read_with_sox(path)
        if out is None:
            raise SourceError(f"{path} is not a PCM WAV file ({e}); install sox to read other encodings") from None
        return out
    except OSError as e:
        raise SourceError(f"cannot read {path}: {e.strerror}") from None


def chunks_of(samples, chunk_s=CHUNK_S):
    """Split samples into chunks of ``chunk_s`` seconds."""
    n = max(1, int(round(chunk_s * RATE)))
    for i in range(0, len(samples), n):
        yield samples[i:i + n]


def wav_chunks(path, chunk_s=CHUNK_S):
    """The chunks of an audio file (read whole, then split)."""
    return chunks_of(read_audio(path), chunk_s)


def capture_command(device=None):
    """The argv of the capture program found on PATH (arecord first, then rec), or None."""
    if shutil.which("arecord"):
        return ["arecord", "-q", "-f", "S16_LE", "-r", str(RATE), "-c", "1", "-t", "raw"] + \
            (["-D", device] if device else [])
    if shutil.which("rec"):
        return ["rec", "-q", "-t", "raw", "-r", str(RATE), "-c", "1", "-b", "16", "-e", "signed-integer",
                "-L", "-"]
    return None


class MicSource:
    """Live 16 kHz mono capture through ``arecord`` or ``rec``; iterate for int16 chunks.

    Parameters
    ----------
    device : str, optional
        ALSA device (``arecord -D``; for ``rec`` set ``AUDIODEV``).
    chunk_s : float
        Seconds per chunk.
    """

    def __init__(self, device=None, chunk_s=CHUNK_S):
        self.device, self.chunk_bytes = device, 2 * max(1, int(round(chunk_s * RATE)))
        self.proc, self._first = None, None

    def open(self):
        """Start the capture program and wait for its first chunk.

        Raises
        ------
        SourceError
            No program, or it stopped (no capture device) before giving audio.
        """
        argv = capture_command(self.device)
        if argv is None:
            raise SourceError("no audio capture program: install alsa-utils (arecord) or sox (rec) to use the "
                              "microphone")
        env = dict(os.environ, AUDIODEV=self.device) if self.device and argv[0] == "rec" else None
        try:
            self.proc = subprocess.Popen(argv, stdout=subprocess.PIPE, stderr=subprocess.PIPE, env=env)
        except OSError as e:
            raise SourceError(f"cannot run {argv[0]}: {e.strerror}") from None
        self._first = self._read(FIRST_AUDIO_TIMEOUT_S)
        if self._first is None:
            why = self._why()
            self.close()
            raise SourceError(f"no microphone: {argv[0]} {why}")
        return self

    def _why(self):
        try:
            err = self.proc.stderr.read().decode(errors="replace").strip().splitlines()
        except (OSError, ValueError):
            err = []
        msg = next((line for line in reversed(err) if "FAIL" in line or "error" in line.lower()),
                   err[-1] if err else "")
        return f"says {_sox_message(msg)!r}" if msg else "gave no audio"

    def _read(self, timeout=None):
        buf = b""
        try:
            fd = self.proc.stdout.fileno()
            while len(buf) < self.chunk_bytes:
                if timeout is not None and not select.select([fd], [], [], timeout)[0]:
                    return None
                data = os.read(fd, self.chunk_bytes - len(buf))
                if not data:
                    return None
                buf += data
        except (AttributeError, OSError, ValueError):     # closed under us (close() from another thread)
            return None
        return np.frombuffer(buf, "<i2").astype(np.int16)

    def __iter__(self):
        if self.proc is None:
            self.open()
        if self._first is not None:
            first, self._first = self._first, None
            yield first
        while self.proc is not None:
            chunk = self._read()
            if chunk is None:
                return
            yield chunk

    def close(self):
        """Stop the capture program (it is this object's own child)."""
        p, self.proc = self.proc, None
        if p is not None and p.poll() is None:
            p.terminate()
            try:
                p.wait(2)
            except subprocess.TimeoutExpired:
                p.kill()
                p.wait()
