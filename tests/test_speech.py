"""Voice commands: espeak-ng speaks every phrase of real rig maps, pocketsphinx must hear them back.

The facts are what the synthesiser was told to say, where in the WAV it was placed, cmudict's own
lines, pocketsphinx's FSG acceptor, the live-link schema of blender.livelink.protocol, numpy's FFT
and the live-link server receiving the commands.  Audio: espeak-ng voices en-us and en-gb, sox to
16 kHz, white noise at 20 dB SNR (assist.speech.synth), synthesised once per module.
"""
import json
import math
import re
import stat
import threading
import time
import wave
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("pocketsphinx")
from waldo.assist.speech import synth  # noqa: E402

if synth.available():
    pytest.skip(f"speech tests need espeak-ng and sox: {synth.available()}", allow_module_level=True)

from waldo.assist.cli import main  # noqa: E402
from waldo.assist.live import LiveSession, SessionError  # noqa: E402
from waldo.assist.speech.grammar import COMMAND_PHRASES, GrammarError, build_grammar, cmudict_path  # noqa: E402
from waldo.assist.speech.recognizer import Recognizer  # noqa: E402
from waldo.assist.speech.sources import chunks_of, read_audio  # noqa: E402
from waldo.blender.livelink import protocol  # noqa: E402
from waldo.mapping.rigmap import load_rigmap  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
VOICES = ("en-us", "en-gb")
SNR_DB = 20.0
ACCURACY_FLOOR = 0.90      # 58/60 (96.7 %) with the old score rule; passes with the confidence rule


@pytest.fixture(scope="module")
def rigs(tmp_path_factory):
    d = tmp_path_factory.mktemp("speech")
    out = {}
    for name, arm, opts in (("drone", "examples/drone.json", ["--elements", "3xlarge,1xmedium,1xultrasonic,hip"]),
                            ("lamp", "examples/lamp.json", ["--elements", "3xlarge,1xmedium,1xtouch", "--mode", "tui"])):
        path = d / f"{name}.rigmap.json"
        assert main(["map", str(ROOT / arm), *opts, "-o", str(path)]) == 0
        out[name] = path
    return out


@pytest.fixture(scope="module")
def say():
    cache = {}

    def say(text, voice="en-us"):
        if (text, voice) not in cache:
            cache[text, voice] = synth.synthesize(text, voice)
        return cache[text, voice]
    return say


def _noisy(parts, seed):
    """Speech and silences joined, white noise at SNR_DB below the speech's power."""
    speech = [p for p in parts if np.any(p)]
    power = np.mean([synth.speech_power(p) for p in speech]) if speech else 1000.0 ** 2
    return synth.with_noise(np.concatenate(parts), SNR_DB, np.random.default_rng(seed), power=power)


def _write_wav(path, x, rate=16000, channels=1):
    with wave.open(str(path), "wb") as w:
        w.setnchannels(channels)
        w.setsampwidth(2)
        w.setframerate(rate)
        w.writeframes(np.ascontiguousarray(x, "<i2").tobytes())


def _cmudict_lines(word):
    with open(cmudict_path(), encoding="utf-8") as f:
        return [" ".join(line.split()[1:]) for line in f if re.fullmatch(rf"{re.escape(word)}(\(\d+\))?", line.split()[0])]


def test_grammar_holds_every_phrase_and_maps_onto_the_live_link(rigs, capsys):
    import pocketsphinx
    doc = load_rigmap(rigs["drone"])
    g = build_grammar(doc)
    fsg = pocketsphinx.Decoder(lm=None, loglevel="FATAL").parse_jsgf(g.jsgf)
    for c in doc["configurations"]:                               # every configuration by its phrase
        assert fsg.accept(c["phrase"]) and g.parse(c["phrase"]).as_tuple() == ("configuration", c["name"])
    for phrase in COMMAND_PHRASES:
        assert fsg.accept(phrase)
        cmd = g.parse(phrase)
        args = {"values": {"large1": 0.0}} if cmd.name == "register" else cmd.args
        protocol.validate({"type": "command", "seq": 1, "name": cmd.name, "args": args})
    assert g.parse("next frame").args == {"n": 1} and g.parse("rewind ten frames").args == {"n": -10}
    assert g.parse("stop recording").args == {"on": False} and g.parse("paste mirrored").args == {"mirrored": True}
    assert not fsg.accept("insert") and g.parse("insert") is None and g.parse("head wheel") is None
    words = {w for p in g.commands for w in p.split()}
    assert set(g.dictionary) == words                              # every word has a pronunciation
    for w in ("head", "frame", "mirrored"):
        assert g.dictionary[w] == _cmudict_lines(w)
    assert _cmudict_lines("keyframe") == [] and g.added["keyframe"][0] == "K IY F R EY M"   # platform notes §8
    assert main(["listen", str(rigs["drone"]), "--vocabulary"]) == 0
    out = capsys.readouterr().out
    assert "lower arm" not in out and "head" in out and "keyframe  K IY F R EY M" in out


def test_unknown_words_are_derived_by_the_rules_or_named(rigs, tmp_path, capsys):
    doc = load_rigmap(rigs["lamp"])
    doc["configurations"][0]["phrase"] = "toebone bk"               # compound + spelled letters
    g = build_grammar(doc)
    assert g.dictionary["toebone"] == [_cmudict_lines("toe")[0] + " " + _cmudict_lines("bone")[0]]
    assert g.dictionary["bk"] == [_cmudict_lines("b")[0] + " " + _cmudict_lines("k")[0]]
    assert g.spellings["toebone"] == ["toe bone"] and g.spellings["bk"] == ["BK"]    # how else it may be written
    doc["configurations"][1]["phrase"] = "mane base"                  # a homophone, from cmudict's own lines
    g = build_grammar(doc)
    assert "main" in g.spellings["mane"] and set(_cmudict_lines("main")) & set(_cmudict_lines("mane"))
    rm = tmp_path / "mane.rigmap.json"
    rm.write_text(json.dumps(doc))
    assert main(["listen", str(rm), "--vocabulary"]) == 0
    assert "also written (Moonshine): mane -> main" in capsys.readouterr().out
    doc["configurations"][0]["phrase"] = "zorblax arm"
    with pytest.raises(GrammarError, match="'zorblax'.*--dict"):
        build_grammar(doc)
    user = tmp_path / "mine.dict"
    user.write_text("zorblax  Z AO R B L AE K S\n")
    assert build_grammar(doc, str(user)).dictionary["zorblax"] == ["Z AO R B L AE K S"]
    user.write_text("zorblax  Z AO R B L AE K S Q9\n")
    with pytest.raises(GrammarError, match="Q9"):
        build_grammar(doc, str(user))
    doc["configurations"][0]["phrase"] = "next frame"               # clashes with a command: never dropped
    with pytest.raises(GrammarError, match="already the command 'next frame'"):
        build_grammar(doc)
    doc["configurations"][0]["phrase"] = doc["configurations"][1]["phrase"]
    with pytest.raises(GrammarError, match="already configuration"):
        build_grammar(doc)


def test_recognises_every_phrase_of_two_rig_maps_in_noise(rigs, say):
    drone, lamp = (build_grammar(load_rigmap(rigs[k])) for k in ("drone", "lamp"))
    cases = [(drone, p) for p in drone.commands] + [(lamp, c.phrase) for c in lamp.commands.values()
                                                    if c.configuration]
    recs = {id(g): Recognizer(g) for g in (drone, lamp)}
    ok, misses = 0, []
    for i, (voice, (g, phrase)) in enumerate((v, c) for v in VOICES for c in cases):
        x = _noisy([synth.silence(0.4), say(phrase, voice), synth.silence(0.4)], seed=i)
        got = [u for u in recs[id(g)].recognize(chunks_of(x)) if u.accepted]
        if [u.command.phrase for u in got] == [phrase]:
            ok += 1
        else:
            misses.append((voice, phrase, [u.text for u in got]))
    n = len(VOICES) * len(cases)
    assert n == 2 * (len(COMMAND_PHRASES) + 4)
    assert ok / n >= ACCURACY_FLOOR, (ok, n, misses)


def test_out_of_grammar_speech_and_noise_are_refused(rigs, say):
    rec = Recognizer(build_grammar(load_rigmap(rigs["drone"])))
    sentences = ["the weather is nice today", "can you hear me", "what time is it", "good morning",
                 "turn on the lights", "let me think", "coffee", "yesterday"]
    accepted = []
    for i, (voice, text) in enumerate((v, t) for v in VOICES for t in sentences):
        x = _noisy([synth.silence(0.4), say(text, voice), synth.silence(0.4)], seed=100 + i)
        accepted += [(text, u.text) for u in rec.recognize(chunks_of(x)) if u.accepted]
    assert len(accepted) <= 1, accepted                            # bench/speech.py: 1.3 % (tuning), 1.1 % (held-out)
    rng = np.random.default_rng(7)
    noise = synth.with_noise(synth.silence(4.0), 0.0, rng, power=1000.0 ** 2)     # -30 dBFS white noise
    assert [u for u in rec.recognize(chunks_of(noise)) if u.accepted] == []
    assert list(rec.recognize(chunks_of(synth.silence(3.0)))) == []               # silence: no utterance


def test_speech_cut_at_the_end_of_a_stream_and_after_max_utterance(rigs, say):
    from waldo.assist.speech.recognizer import MAX_UTTERANCE_S
    rec = Recognizer(build_grammar(load_rigmap(rigs["drone"])))
    x = _noisy([synth.silence(0.5), say("insert keyframe")], seed=5)    # no silence after the phrase
    assert [u.command.name for u in rec.recognize(chunks_of(x)) if u.accepted] == ["keyframe"]
    talk = _noisy([synth.silence(1.0)] + [say("the weather is nice today and we can all go for a long walk by the "
                                               "river")] * 3, seed=6)
    got = list(rec.recognize(chunks_of(talk)))                       # the room, then 9 s without a pause
    assert all(u.end - u.start <= MAX_UTTERANCE_S + 0.1 for u in got)
    assert any(u.end - u.start >= MAX_UTTERANCE_S - 0.1 for u in got)   # one cut at the limit
    assert got[-1].end >= len(talk) / 16000 - 1.0 and not any(u.accepted for u in got)


#: the plumbing tests' voice per engine: Moonshine misses espeak-ng en-us's "head" (it hears "and") and
#: "lower arm" (it hears "there's only a random"); the engines' accuracy is measured by the accuracy test
#: and by bench/speech.py, these check what happens to what was recognised
PLUMBING_VOICE = {"moonshine": "en-gb", "pocketsphinx": "en-us"}


@pytest.mark.parametrize("engine", sorted(PLUMBING_VOICE))
def test_listen_gives_the_commands_of_a_wav_in_order_with_their_times(rigs, say, tmp_path, capsys, engine):
    doc = load_rigmap(rigs["drone"])
    script = ["head", "insert keyframe", "the weather is nice today", "next frame", "wheel"]
    parts, placed, t = [], [], 1.0
    for text in script:
        parts += [synth.silence(1.0), say(text, PLUMBING_VOICE[engine])]
        placed.append((t, t + len(parts[-1]) / 16000))
        t = placed[-1][1] + 1.0
    x = _noisy(parts + [synth.silence(1.0)], seed=3)
    stereo = np.repeat(x.astype(np.float64), 2)                     # 22.05 kHz stereo: the reader resamples
    from scipy.signal import resample_poly
    wav = tmp_path / "takes.wav"
    _write_wav(wav, np.clip(resample_poly(stereo.reshape(-1, 2), 441, 320, axis=0), -32768, 32767)
               .astype(np.int16).ravel(), rate=22050, channels=2)
    assert main(["listen", str(rigs["drone"]), "--wav", str(wav), "--json", "--engine", engine]) == 0
    got = [json.loads(line) for line in capsys.readouterr().out.splitlines()]
    names = {c["phrase"]: c["name"] for c in doc["configurations"]}
    assert [(u["command"], u["args"]) for u in got] == [("configuration", {"name": names["head"]}), ("keyframe", {}),
                                                          ("step_frame", {"n": 1}),
                                                          ("configuration", {"name": names["wheel"]})]
    for u, (t0, t1) in zip(got, [placed[i] for i in (0, 1, 3, 4)]):   # the sentence was refused
        assert t0 - 0.3 <= u["start"] < u["end"] <= t1 + 0.3, (u, t0, t1)
    assert main(["listen", str(rigs["drone"]), "--wav", str(wav), "--all", "--engine", engine]) == 0
    out = capsys.readouterr().out
    assert f"-> configuration {names['head']!r}" in out and "refused" in out
    assert "4 commands recognised, 1 utterances refused" in out


def test_listen_errors_are_one_line(rigs, tmp_path, capsys, monkeypatch):
    def err(*argv):
        try:
            rc = main(["listen", *argv])
        except SystemExit as e:                                     # argparse's own errors
            rc = e.code
        assert rc == 2
        e = capsys.readouterr().err
        assert e.count("\n") == 1 and e.startswith("waldo: "), e
        return e
    assert "one of the arguments --wav --mic" in err(str(rigs["drone"]))
    assert "no such file" in err(str(rigs["drone"]), "--wav", str(tmp_path / "missing.wav"))
    (tmp_path / "notes.txt").write_text("not audio")
    assert "not an audio file" in err(str(rigs["drone"]), "--wav", str(tmp_path / "notes.txt"))
    assert "no such file" in err(str(tmp_path / "none.json"), "--mic").lower()
    doc = json.loads(rigs["lamp"].read_text())
    doc["configurations"][0]["phrase"] = "zorblax"
    bad = tmp_path / "bad.rigmap.json"
    bad.write_text(json.dumps(doc))
    assert "'zorblax'" in err(str(bad), "--wav", str(tmp_path / "notes.txt"))
    bin_dir = tmp_path / "bin"
    bin_dir.mkdir()
    monkeypatch.setenv("PATH", str(bin_dir))                        # neither arecord nor rec
    assert "no audio capture program" in err(str(rigs["drone"]), "--mic")
    assert main(["live", str(rigs["drone"]), "--token", "t", "--voice"]) == 2   # before any brick or Blender
    assert "no audio capture program" in capsys.readouterr().err
    fake = bin_dir / "arecord"                                      # arecord without a capture device
    fake.write_text("#!/bin/sh\necho 'arecord: main:831: audio open error: No such file or directory' >&2\nexit 1\n")
    fake.chmod(fake.stat().st_mode | stat.S_IEXEC)
    assert "no microphone: arecord says 'arecord: main:831: audio open error" in err(str(rigs["drone"]), "--mic")


def test_wav_reader_resamples_and_mixes_down(tmp_path):
    t = np.arange(44100) / 44100.0
    tone = 8000 * np.sin(2 * np.pi * 1000.0 * t)
    _write_wav(tmp_path / "tone.wav", np.stack([tone, tone], 1).astype(np.int16).ravel(), rate=44100, channels=2)
    x = read_audio(tmp_path / "tone.wav").astype(np.float64)
    assert abs(len(x) - 16000) <= 1
    spectrum = np.abs(np.fft.rfft(x[1000:15000] * np.hanning(14000)))
    assert abs(np.argmax(spectrum) * 16000 / 14000 - 1000.0) < 2.0  # still 1 kHz
    assert abs(np.sqrt(np.mean(x[1000:15000] ** 2)) - 8000 / math.sqrt(2)) < 80


def test_voice_commands_reach_blender_through_waldo_live(rigs, say, monkeypatch, capsys):
    engine = "pocketsphinx"             # the plumbing from the recogniser on is the same for both engines
    from waldo.assist.speech import sources
    from waldo.blender.livelink.server import LiveLinkServer
    from waldo.capture.ev3.sim import FaultPlan, SimBrick, SimServer, StaticScript
    doc = load_rigmap(rigs["lamp"])
    phrases = {c["phrase"]: c["name"] for c in doc["configurations"]}
    lower = next(p for p in phrases if p != doc["configurations"][0]["phrase"])
    parts = []
    for text in (lower, "insert keyframe", "play animation", "next frame", "reset"):
        parts += [synth.silence(0.8), say(text, PLUMBING_VOICE[engine])]
    audio = _noisy(parts + [synth.silence(0.8)], seed=11)

    class FakeMic:                                                  # the microphone, played from memory
        def __init__(self, device=None):
            self.open, self.close = (lambda: self), (lambda: None)

        def __iter__(self):
            return chunks_of(audio)
    monkeypatch.setattr(sources, "MicSource", FakeMic)
    got = []
    server = LiveLinkServer("tok", lambda msg: got.append(msg) if msg["type"] == "command" else None, port=0)
    port = server.start()[1]
    brick = SimBrick({"A": "large", "B": "large", "C": "large", "D": "medium", "4": "touch"},
                     StaticScript({"A": 10, "B": 20, "C": -30, "D": 40, "4": 0}), FaultPlan(latency_s=0.002))
    sim = SimServer(brick, port=0, beacon_port=None).start()
    rc = {}
    argv = ["live", str(rigs["lamp"]), "--token", "tok", "--blender-port", str(port), "--voice",
            "--voice-engine", engine,
            "--brick", f"wifi:127.0.0.1:{sim.port}:{brick.serial}", "--rate", "50", "--duration", "5.0"]
    worker = threading.Thread(target=lambda: rc.setdefault("rc", main(argv)))
    try:
        worker.start()
        while worker.is_alive():
            server.tick()
            time.sleep(0.002)
        for _ in range(20):
            server.tick()
    finally:
        worker.join(5)
        server.stop()
        sim.stop()
    out = capsys.readouterr()
    assert rc.get("rc") == 0, out.err
    cmds = [(m["name"], m["args"]) for m in got]
    assert cmds[0] == ("configuration", {"name": doc["configurations"][0]["name"]})       # the session's start
    assert cmds[1:] == [("configuration", {"name": phrases[lower]}), ("keyframe", {}), ("play", {"on": True}),
                        ("step_frame", {"n": 1}),
                        ("register", {"values": {"large1": 10.0, "large2": 20.0, "large3": -30.0,
                                                 "medium1": 40.0}})], cmds
    assert "5 voice commands" in out.out


class _Client:
    errors, sent = [], None

    def command(self, name, /, wait=True, **args):
        self.sent = (self.sent or []) + [(name, args)]
        return len(self.sent)


def test_session_voice_commands_without_a_link(rigs):
    doc = load_rigmap(rigs["lamp"])
    g, c = build_grammar(doc), _Client()
    s = LiveSession(doc, c, ["large1", "large2", "large3", "medium1", "touch1"])
    with pytest.raises(SessionError, match="no reading"):
        s.on_voice(g.parse("register"))
    second = doc["configurations"][1]
    s.on_voice(g.parse(second["phrase"]))
    s.on_voice(g.parse("begin recording"))
    assert s.config is second and s.recording and c.sent == [("configuration", {"name": second["name"]}),
                                                             ("record", {"on": True})]
    s.on_voice(g.parse("play animation"))
    assert c.sent[-1] == ("play", {"on": True})


@pytest.mark.parametrize("engine", ["moonshine", "pocketsphinx"])
def test_decoding_ahead_changes_nothing_but_when_the_command_is_ready(rigs, say, engine):
    g = build_grammar(load_rigmap(rigs["drone"]))
    phrases = ["insert keyframe", "next frame"]
    parts, spans, t = [synth.silence(0.6)], [], 0.6
    for p in phrases:
        a, b = synth.active_span(say(p))                           # the phrase's active 10 ms frames
        spans.append((t + a / 16000, t + b / 16000))
        parts += [say(p), synth.silence(0.8)]
        t += len(say(p)) / 16000 + 0.8
    x = _noisy(parts, seed=11)
    ahead = list(Recognizer(g, engine).recognize(chunks_of(x)))
    late = list(Recognizer(g, engine, decode_ahead=False).recognize(chunks_of(x)))
    assert [u.command.phrase for u in ahead if u.accepted] == phrases
    assert [(u.start, u.end, u.text, u.score, u.confidence) for u in ahead] == \
        [(u.start, u.end, u.text, u.score, u.confidence) for u in late]          # the same audio was decoded
    for u, v, (t0, t1) in zip(ahead, late, spans):
        assert v.ready == v.emitted + v.decode_s                   # decoded once the end was declared
        assert u.ready < u.emitted + u.decode_s                    # decoded while the hangover ran
        if engine == "pocketsphinx":                               # its words' alignment
            words_s = u.coverage * (u.end - u.start)               # the words' frames, seconds
            assert abs(words_s - (t1 - t0)) < 0.2, (u.text, words_s, t1 - t0)
