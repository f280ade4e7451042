"""Voice commands in a real room: the noise generators, the Silero VAD, the foreground endpointer,
background speech, the data set's held-out split and ``waldo listen --calibrate``.

The facts are independent of the code under test: scipy's Welch spectra and Schroeder's backward
integration for the noise and the room response, where the synthesiser placed the phrase, the SNR
the mixture was made at, pocketsphinx's own WebRTC VAD as the baseline, and espeak-ng's own voice
lists.  Audio is synthesised once per module (a few seconds of CPU).
"""
import math

import numpy as np
import pytest
from scipy.signal import welch

pytest.importorskip("pocketsphinx")
pytest.importorskip("onnxruntime")
from waldo.assist.speech import noise, synth, testset  # noqa: E402

if synth.available():
    pytest.skip(f"speech tests need espeak-ng and sox: {synth.available()}", allow_module_level=True)

from waldo.assist.cli import main  # noqa: E402
from waldo.assist.speech.endpoint import ForegroundEndpointer  # noqa: E402
from waldo.assist.speech.grammar import build_grammar  # noqa: E402
from waldo.assist.speech.recognizer import Recognizer  # noqa: E402
from waldo.assist.speech.sources import chunks_of  # noqa: E402
from waldo.assist.speech.vad import FRAME, SileroVad  # noqa: E402
from waldo.mapping.rigmap import load_rigmap  # noqa: E402

RATE = 16000


@pytest.fixture(scope="module")
def clips():
    return testset.background_clips("tuning")


@pytest.fixture(scope="module")
def drone(tmp_path_factory):
    path = tmp_path_factory.mktemp("room") / "drone.rigmap.json"
    assert main(["map", "examples/drone.json", "--elements", "3xlarge,1xmedium,1xultrasonic,hip", "-o",
                 str(path)]) == 0
    return path


def _slope_db_per_octave(x, lo, hi):
    f, p = welch(x, RATE, nperseg=4096)
    m = (f >= lo) & (f <= hi)
    return np.polyfit(np.log2(f[m]), 10 * np.log10(p[m]), 1)[0]


def test_noise_spectra_levels_and_room_response():
    rng = np.random.default_rng(0)
    n = 8 * RATE
    assert abs(_slope_db_per_octave(noise.white(n, rng), 100, 7000)) < 0.3
    assert abs(_slope_db_per_octave(noise.pink(n, rng), 100, 7000) + 3.01) < 0.3     # 1/f: -3 dB per octave
    fan = noise.fan(n, rng)
    f, p = welch(fan, RATE, nperseg=8192)
    peak = f[np.argmax(p)]
    assert p[f < 300].sum() / p.sum() > 0.8 and min(peak % 50, 50 - peak % 50) < 2     # mains hum harmonics
    for x in (noise.white(n, rng), noise.pink(n, rng), fan):
        assert abs(np.mean(x ** 2) - 1) < 1e-9
    speech = synth.synthesize("insert keyframe")
    y = noise.mix(np.concatenate([speech, np.zeros(n - len(speech))]), noise.pink(n, rng), 10.0,
                  synth.speech_power(speech))
    resid = y.astype(np.float64)[len(speech):]
    assert abs(10 * np.log10(synth.speech_power(speech) / np.mean(resid ** 2)) - 10.0) < 0.3
    h = noise.room_response(rng, rt60=0.5)
    edc = np.cumsum(h[::-1] ** 2)[::-1]                            # Schroeder backward integration
    edc_db = 10 * np.log10(edc / edc[0])
    t = np.arange(len(h)) / RATE
    m = (edc_db < -5) & (edc_db > -25)                            # T20, extrapolated to 60 dB
    t60 = -60.0 / np.polyfit(t[m], edc_db[m], 1)[0]
    assert 0.4 < t60 < 0.6, t60


def test_silero_tells_speech_from_noise_where_webrtc_does_not():
    import pocketsphinx
    rng = np.random.default_rng(1)
    speech = synth.synthesize("rewind five frames", "en-gb")
    x = np.concatenate([np.zeros(RATE), speech, np.zeros(RATE)])
    a, b = synth.active_span(speech)
    truth_lo, truth_hi = RATE + a, RATE + b
    for kind in ("pink", "fan"):
        y = noise.mix(x, noise.make(kind, len(x), rng), 5.0, synth.speech_power(speech))
        p = SileroVad().feed(y)
        starts = np.arange(len(p)) * FRAME
        inside = (starts + FRAME > truth_lo) & (starts < truth_hi)
        outside = (starts + FRAME < truth_lo - 1600) | (starts > truth_hi + 1600)
        assert np.mean(p[inside] >= 0.5) >= 0.8, kind
        assert np.mean(p[outside] >= 0.5) <= 0.1, kind
        webrtc = pocketsphinx.Vad(pocketsphinx.Vad.STRICT, RATE, 0.03)
        n = webrtc.frame_bytes // 2
        calls = [webrtc.is_speech(y[i:i + n].tobytes()) for i in range(0, truth_lo - 1600 - n, n)]
        assert np.mean(calls) >= 0.5, kind                        # the energy VAD calls the noise speech


def test_endpointer_closes_on_the_fall_of_the_foreground_over_background_talk(clips):
    rng = np.random.default_rng(2)
    got = []
    for text, voice in (("insert keyframe", "en-us"), ("rewind ten frames", "en-gb"), ("lower arm", "en-gb-x-rp")):
        s = testset.utterance(synth.synthesize(text, voice), "babble", 10.0, rng, clips, lead_s=1.5, tail_s=1.5)
        ep = ForegroundEndpointer()
        ends = [e for e in ep.feed(s.audio) if e[0] == "end"]
        got.append([(round(e[1] - s.start, 2), round(e[2] - s.end, 2)) for e in ends])
        assert len(ends) == 1, got
        assert abs(ends[0][1] - s.start) < 0.25 and -0.2 < ends[0][2] - s.end < 0.35, got
    # pocketsphinx's WebRTC endpointer (the one before) never closes while the others talk on
    import pocketsphinx
    ep = pocketsphinx.Endpointer(vad_mode=2)
    closed = 0
    for i in range(0, len(s.audio) - ep.frame_bytes // 2, ep.frame_bytes // 2):
        was = ep.in_speech
        ep.process(s.audio[i:i + ep.frame_bytes // 2].tobytes())
        closed += was and not ep.in_speech
    assert closed == 0


def test_background_talk_alone_gives_no_command(drone, clips):
    rng = np.random.default_rng(3)
    rec = Recognizer(build_grammar(load_rigmap(drone)))
    n = 30 * RATE
    talk = noise.mix(np.zeros(n), noise.babble(n, rng, clips), 0.0, speech_pow=1500.0 ** 2)
    heard = list(rec.recognize(chunks_of(talk)))
    assert [u.text for u in heard if u.accepted] == []


def test_an_utterance_too_little_above_the_room_is_refused_when_asked(drone):
    """min_snr_db refuses, naming why, what its SNR estimate puts below it; by default nothing is."""
    g = build_grammar(load_rigmap(drone))
    rng = np.random.default_rng(5)
    s = testset.utterance(synth.synthesize("insert keyframe", "en-gb"), "pink", 20.0, rng)
    plain = [u for u in Recognizer(g).recognize(chunks_of(s.audio)) if u.command is not None]
    assert [u.text for u in plain] == ["insert keyframe"] and 14.0 < plain[0].snr < 26.0
    strict = list(Recognizer(g, min_snr_db=plain[0].snr + 1.0).recognize(chunks_of(s.audio)))
    assert [u.text for u in strict] == ["insert keyframe"] and strict[0].command is None
    assert strict[0].reason.startswith("too noisy") and not strict[0].accepted


def test_held_out_part_shares_nothing_with_tuning_and_covers_every_voice():
    assert not set(testset.voices("tuning")) & set(testset.voices("held-out"))
    assert set(testset.voices("tuning")) | set(testset.voices("held-out")) == set(synth.english_voices())
    tv, hv = set(testset.variants("tuning")) - {None}, set(testset.variants("held-out")) - {None}
    assert not tv & hv and tv | hv == set(synth.variants()) and len(synth.variants()) > 60
    assert not set(testset.RATES["tuning"]) & set(testset.RATES["held-out"])
    assert not set(testset.PITCHES["tuning"]) & set(testset.PITCHES["held-out"])
    for d in (testset.OUT_OF_GRAMMAR, testset.BACKGROUND):
        assert not set(d["tuning"]) & set(d["held-out"])
    assert not set(testset.RIGS["tuning"]) & set(testset.RIGS["held-out"])
    rng = np.random.default_rng(4)
    spk = testset.speaker("held-out", "en-029", rng)                  # espeak-ng accepts every spec
    assert len(synth.synthesize("next frame", spk)) > RATE // 4


def test_listen_calibrate_measures_the_room_and_the_speaker(drone, clips, monkeypatch, capsys):
    from waldo.assist.speech import sources
    rng = np.random.default_rng(5)
    speech = synth.synthesize("insert keyframe")
    for kind, snr in (("fan", 15.0), ("babble", 8.0)):
        room = noise.make(kind, 6 * RATE, rng, clips)
        scale = math.sqrt(synth.speech_power(speech) / 10 ** (snr / 10))
        quiet = noise.mix(np.zeros(4 * RATE), room[:4 * RATE], 0.0, speech_pow=scale ** 2)
        said = np.concatenate([np.zeros(RATE), speech, np.zeros(2 * RATE)])[:2 * RATE + len(speech)]
        spoken = noise.mix(said, room[:len(said)], snr, synth.speech_power(speech))
        audio = np.concatenate([quiet, spoken, np.zeros(4 * RATE, np.int16)])

        class FakeMic:
            def __init__(self, device=None):
                self.closed = False

            def open(self):
                return self

            def __iter__(self):
                return chunks_of(audio)

            def close(self):
                self.closed = True
        monkeypatch.setattr(sources, "MicSource", FakeMic)
        assert main(["listen", str(drone), "--mic", "--calibrate"]) == 0
        out = capsys.readouterr().out
        assert f", {kind} (" in out, out
        measured = float(out.split("your command: ")[1].split(" dB")[0])
        assert abs(measured - snr) < 2.5, out
        assert "expected accuracy:" in out
    rc = main(["listen", str(drone), "--wav", "x.wav", "--calibrate"])
    assert rc == 2 and capsys.readouterr().err.startswith("waldo: --calibrate listens to the microphone")
