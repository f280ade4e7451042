"""Voice activity detection with the Silero VAD model (a neural network; onnxruntime, no torch).

The model is the ``silero_vad.onnx`` that the ``silero-vad`` wheel ships in ``silero_vad/data/``.
That package's Python code imports torch, so Waldo installs the wheel without its dependencies
(``requirements-nodeps.txt``) and runs the model with onnxruntime the way its own ``OnnxWrapper``
does: 512 new samples (32 ms at 16 kHz) per call, preceded by the previous call's last 64 samples,
with a recurrent state of shape (2, 1, 128) carried from call to call.  The output is the
probability that the frame holds speech.

Measured against WebRTC's VAD (``webrtcvad-wheels``, the same algorithm as pocketsphinx's
Endpointer) in docs/speech.md: Silero separates speech from pink noise and fan hum at 0-5 dB SNR,
where the WebRTC GMM calls most noise frames speech.
"""
from __future__ import annotations

import importlib.util
import os

import numpy as np

RATE = 16000
FRAME = 512                   # samples per call (32 ms)
CONTEXT = 64                  # samples of the previous call prepended to each


class VadError(RuntimeError):
    """The model or onnxruntime is missing."""


def model_path():
    """The path of ``silero_vad.onnx`` in the installed ``silero-vad`` wheel (the package is not imported)."""
    spec = importlib.util.find_spec("silero_vad")
    if spec is None or not spec.submodule_search_locations:
        raise VadError("the silero-vad package is not installed (pip install --no-deps silero-vad==6.2.3)")
    path = os.path.join(list(spec.submodule_search_locations)[0], "data", "silero_vad.onnx")
    if not os.path.isfile(path):
        raise VadError(f"no Silero model at {path}")
    return path


_SESSIONS = {}


def _session():
    """One onnxruntime session per process, single-threaded (the recogniser's budget is one core)."""
    if "s" not in _SESSIONS:
        try:
            import onnxruntime
        except ImportError:
            raise VadError("onnxruntime is not installed") from None
        opts = onnxruntime.SessionOptions()
        opts.inter_op_num_threads = opts.intra_op_num_threads = 1
        opts.log_severity_level = 3
        _SESSIONS["s"] = onnxruntime.InferenceSession(model_path(), sess_options=opts,
                                                      providers=["CPUExecutionProvider"])
    return _SESSIONS["s"]


class SileroVad:
    """Streaming speech probability, one value per 32 ms frame.

    Feed int16 (or float in [-1, 1)) samples of any chunk length to :meth:`feed`; it returns the
    probabilities of the whole frames completed so far.
    """

    def __init__(self):
        self.session = _session()
        self.reset()

    def reset(self):
        self._state = np.zeros((2, 1, 128), np.float32)
        self._context = np.zeros(CONTEXT, np.float32)
        self._pending = np.zeros(0, np.float32)

    def frame(self, samples):
        """The speech probability of exactly :data:`FRAME` float32 samples in [-1, 1)."""
        x = np.concatenate([self._context, samples])[None, :]
        out, self._state = self.session.run(None, {"input": x, "state": self._state,
                                                   "sr": np.array(RATE, np.int64)})
        self._context = x[0, -CONTEXT:]
        return float(out[0, 0])

    def feed(self, samples):
        """Probabilities (array) of the 32 ms frames that ``samples`` completes."""
        s = np.asarray(samples)
        s = s.astype(np.float32) / 32768.0 if s.dtype.kind in "iu" else s.astype(np.float32)
        x = np.concatenate([self._pending, s])
        n = len(x) // FRAME * FRAME
        self._pending = x[n:]
        return np.array([self.frame(x[i:i + FRAME]) for i in range(0, n, FRAME)], np.float64)
