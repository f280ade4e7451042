"""The Moonshine engine: the ORT -> ONNX rewrite, the tokenizer, the phrase search against brute force."""
import os
import wave

import numpy as np
import pytest

ort = pytest.importorskip("onnxruntime")
pytest.importorskip("onnx")

from waldo.assist.speech import moonshine, synth  # noqa: E402
from waldo.assist.speech.ortformat import to_onnx  # noqa: E402

try:
    MODEL_DIR = moonshine.model_dir()
    moonshine.tokenizer_json()
except moonshine.ModelMissing as e:                                      # pragma: no cover
    pytest.skip(str(e), allow_module_level=True)

#: Samuel Beckett, Worstward Ho (1983): the words of the human recording moonshine-cpp ships
BECKETT = "ever tried ever failed no matter try again fail again fail better"


@pytest.fixture(scope="module")
def model():
    """The default engine's model, every product in floats: what the search's exactness is checked on
    (integer products quantise each call's activations over the rows and positions it gets, so a
    batched pass and a cached step round differently)."""
    return moonshine.load()


@pytest.fixture(scope="module")
def int8_model():
    """``moonshine-int8``'s model: the decoder's products in integers."""
    return moonshine.load(int8="decoder")


def _words(text):
    return "".join(c if c.isalnum() or c == " " else " " for c in text.lower()).split()


def _beckett():
    path = os.path.join(os.path.dirname(MODEL_DIR), "..", "test-data", "beckett.wav")
    with wave.open(path) as w:
        assert w.getframerate() == 16000 and w.getnchannels() == 1
        return np.frombuffer(w.readframes(w.getnframes()), np.int16)


def _session(data):
    o = ort.SessionOptions()
    o.intra_op_num_threads = 1
    o.log_severity_level = 3
    return ort.InferenceSession(data, o, providers=["CPUExecutionProvider"])


def test_the_onnx_rewrite_computes_what_the_ort_file_computes(model):
    rng = np.random.default_rng(0)
    audio = rng.normal(0, 0.05, (1, 16000)).astype(np.float32)
    with open(os.path.join(MODEL_DIR, "encoder_model.ort"), "rb") as f:
        data = f.read()
    want = _session(data).run(None, {"input_values": audio})[0]           # ONNX Runtime on the file as shipped
    got = _session(to_onnx(data).SerializeToString()).run(None, {"input_values": audio})[0]
    assert got.shape == want.shape and got.shape[2] == 416
    assert np.max(np.abs(got - want)) <= 1e-4 * max(1.0, np.max(np.abs(want)))
    with open(os.path.join(MODEL_DIR, "decoder_model_merged.ort"), "rb") as f:
        data = f.read()
    feed = {"input_ids": np.array([[1, 450, 29871]], np.int64), "encoder_hidden_states": want,
            "use_cache_branch": np.array([False])}
    for layer in range(moonshine.LAYERS):
        for kind in ("decoder.key", "decoder.value", "encoder.key", "encoder.value"):
            feed[f"past_key_values.{layer}.{kind}"] = np.zeros((1, 8, 0, 52), np.float32)
    want = _session(data).run(["logits"], feed)[0]
    got = _session(to_onnx(data).SerializeToString()).run(["logits"], feed)[0]
    assert np.max(np.abs(got - want)) <= 1e-3 * max(1.0, np.max(np.abs(want)))


def test_the_rewrite_refuses_what_is_not_an_ort_file():
    with pytest.raises(ValueError, match="ORT-format"):
        to_onnx(b"\x08\x07\x12\x00 not a flatbuffer")


@pytest.mark.parametrize("which", ["model", "int8_model"])
def test_a_human_recording_is_transcribed_and_tokenized_as_the_model_does(which, request):
    """The float model and the one with integer products in the decoder both write Beckett's words."""
    model = request.getfixturevalue(which)
    ps = moonshine.phrase_set([BECKETT, "try again fail better", "insert keyframe"], model)
    d = model.decode(_beckett(), ps)
    assert _words(d.free_text) == BECKETT.split()
    assert model.bpe.encode(d.free_text) == d.free_ids          # the model's own tokens = the BPE of its text
    assert d.phrase == BECKETT and d.ratio > -10.0              # the phrase that was said, near the free row


def test_surfaces_spell_numbers_both_ways():
    s = moonshine.surfaces("forward twenty four frames")
    assert {"forward twenty four frames", "Forward twenty four frames", "forward 24 frames",
            "Forward 24 frames"} == set(s)
    assert moonshine.surfaces("arm two") == sorted({"arm two", "Arm two", "arm 2", "Arm 2"})


def _forced(model, states, seqs):
    """log P(seq + end-of-text) of each token list, by one batched pass without the KV cache."""
    n, length = len(seqs), max(len(s) for s in seqs) + 1
    ids = np.full((n, length), moonshine.EOS, np.int64)
    ids[:, 0] = moonshine.BOS
    for k, s in enumerate(seqs):
        ids[k, 1:1 + len(s)] = s
    feed = {"input_ids": ids, "encoder_hidden_states": np.repeat(states, n, 0), "use_cache_branch": np.array([False])}
    for layer in range(moonshine.LAYERS):
        for kind in ("decoder.key", "decoder.value", "encoder.key", "encoder.value"):
            feed[f"past_key_values.{layer}.{kind}"] = np.zeros((n, 8, 0, 52), np.float32)
    logits = model.decoder.run(["logits"], feed)[0].astype(np.float64)
    logits[:, 0, moonshine.EOS] = -np.inf                       # speech was heard: not empty
    m = logits.max(-1, keepdims=True)
    lsm = logits - m - np.log(np.exp(logits - m).sum(-1, keepdims=True))
    return [float(sum(lsm[k, j, t] for j, t in enumerate(list(s) + [moonshine.EOS]))) for k, s in enumerate(seqs)]


@pytest.mark.skipif(synth.available() is not None, reason="espeak-ng is not installed")
def test_the_phrase_search_finds_the_brute_force_best(model):
    phrases = ["insert keyframe", "next frame", "last frame", "forward two frames", "head", "wheel", "reset",
               "upper mane two"]
    ps = moonshine.phrase_set(phrases, model, {"mane": ["main", "maine"]})
    seqs = [list(ids) + extra for ids in ps.owner for extra in ([], [ps.stop])]
    rng = np.random.default_rng(4)
    for said in ("next frame", "forward two frames", "the weather is nice today", "upper mane two"):
        x = synth.synthesize(said, "en-gb")
        audio = np.concatenate([np.zeros(4800, np.int16), x, np.zeros(3200, np.int16)])
        audio = np.clip(audio + rng.normal(0, 200, audio.shape), -32768, 32767).astype(np.int16)
        states = model.encode(audio)
        brute = np.array(_forced(model, states, seqs))
        for bonus in (0.0, moonshine.BONUS, 3.0):
            # the best by log-probability plus the bonus for each token, end-of-text included
            k = int(np.argmax(brute + bonus * np.array([len(q) + 1 for q in seqs])))
            d = model.decode(audio, ps, beam=len(seqs), bonus=bonus)     # a beam as wide as the phrase set: exact
            assert d.phrase == ps.owner[tuple(t for t in seqs[k] if t != ps.stop)]
            assert abs(d.logp - brute[k]) < 1e-3 and d.tokens == len(seqs[k]) + 1
            assert abs(_forced(model, states, [d.ids])[0] - d.logp) < 1e-3      # the cached path = the uncached
            narrow = model.decode(audio, ps, bonus=bonus)                        # the default beam
            assert narrow.logp + bonus * narrow.tokens <= d.logp + bonus * d.tokens + 1e-6
            if said in phrases:
                assert d.phrase == said and narrow.phrase == said


def test_other_spellings_of_a_phrase_are_that_phrase(model):
    """A homophone the tokenizer writes in fewer tokens is added ("main" for "mane"); one in as many or
    more is not (the model writes the word as it is); a compound's parts and capitals always are."""
    ps = moonshine.phrase_set(["upper mane two", "toebone", "bk"], model,
                              {"mane": ["main", "mayne"], "toebone": ["toe bone"], "bk": ["BK"]})
    written = {model.text(ids): p for ids, p in ps.owner.items()}
    assert written["upper main two"] == written["Upper main 2"] == "upper mane two"
    assert written["toe bone"] == "toebone" and written["BK"] == "bk"
    n = lambda w: len(model.bpe.encode(" " + w))                               # noqa: E731
    assert n("main") < n("mane") and ("upper mayne two" in written) == (n("mayne") < n("mane"))
    from waldo.assist.speech.grammar import homophones, spellings
    assert "main" in homophones("mane") and "mane" not in homophones("mane")
    assert spellings("toebone", ("T OW B OW N", "compound toe + bone")) == ["toe bone"]
    assert spellings("bk", ("B IY K EY", "spelled B-K")) == ["BK"]


def test_integer_matmuls_keep_the_model_weights_exactly():
    from onnx import TensorProto, helper, numpy_helper

    from waldo.assist.speech.int8 import quantize_matmuls
    rng = np.random.default_rng(2)
    q = rng.integers(-128, 128, (16, 8)).astype(np.int8)
    s, k = 0.01, 5                                                     # W = (q + k) * s, as the wheel stores it
    inits = [numpy_helper.from_array(q, "q"), numpy_helper.from_array(np.array([s], np.float32), "s"),
             numpy_helper.from_array(np.array([k * s], np.float32), "b")]
    nodes = [helper.make_node("Cast", ["q"], ["qf"], to=TensorProto.FLOAT), helper.make_node("Mul", ["qf", "s"], ["m"]),
             helper.make_node("Add", ["m", "b"], ["W"]), helper.make_node("MatMul", ["x", "W"], ["y"]),
             helper.make_node("Transpose", ["W"], ["Wt"], perm=[1, 0]), helper.make_node("MatMul", ["z", "Wt"], ["u"])]
    g = helper.make_graph(nodes, "g", [helper.make_tensor_value_info("x", TensorProto.FLOAT, [3, 16]),
                                       helper.make_tensor_value_info("z", TensorProto.FLOAT, [3, 8])],
                          [helper.make_tensor_value_info("y", TensorProto.FLOAT, None),
                           helper.make_tensor_value_info("u", TensorProto.FLOAT, None)], initializer=inits)
    model = helper.make_model(g, opset_imports=[helper.make_opsetid("", 14), helper.make_opsetid("com.microsoft", 1)])
    x = rng.normal(0, 1, (3, 16)).astype(np.float32)
    z = rng.normal(0, 1, (3, 8)).astype(np.float32)
    W = (q.astype(np.float64) + k) * s
    assert quantize_matmuls(model) == 2
    ops = {n.op_type for n in model.graph.node}
    assert "MatMul" not in ops and "DynamicQuantizeMatMul" in ops
    got = {t.name: numpy_helper.to_array(t) for t in model.graph.initializer}
    wq, zp = got["q_dq_q"].astype(np.int64), int(got["q_dq_zp"])
    assert np.array_equal((wq - zp) * s, W)                                  # exactly the model's weights
    assert np.array_equal(got["q_T_dq_q"], got["q_dq_q"].T)
    y, u = _session(model.SerializeToString()).run(None, {"x": x, "z": z})
    # only the activations are quantised (uint8 over their range): within a few of their steps
    for out, ref, a in ((y, x @ W, x), (u, z @ W.T, z)):
        step = (max(0.0, a.max()) - min(0.0, a.min())) / 255
        bound = 0.5 * step * np.abs(W).sum(axis=0 if out is y else 1).max()     # half a step per activation
        assert np.max(np.abs(out - ref)) <= bound
        assert np.max(np.abs(out - ref)) > 0                                   # it did run in integers
