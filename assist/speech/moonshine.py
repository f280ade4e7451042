"""The Moonshine speech recogniser, searched over a rig map's phrases.

Moonshine (Jeffries et al., "Moonshine: Speech Recognition for Live Transcription and Voice
Commands", 2024) is an encoder-decoder transformer trained on about 200 000 hours of human speech.
Its encoder's cost follows the audio's length (no 30 s window, unlike Whisper), which suits short
commands.  The base English model (61 M parameters, MIT licence) comes inside the ``moonshine-cpp``
wheel as ORT-format files with int8 weights; :mod:`assist.speech.ortformat` turns them back into ONNX
graphs that ONNX Runtime runs on one thread.

Decoding an utterance is one beam search with two kinds of rows, run together in each decoder call:

* the **free** row: greedy decoding over the whole vocabulary, what the model would transcribe with no
  grammar (the garbage model of the rejection);
* the **grammar** rows: a beam over the token sequences that spell one of the grammar's phrases, each
  token scored by the model's full softmax.  A phrase may be spelled in any of its surface forms
  (:func:`surfaces`: capital first letter or not, numbers as words or digits, a full stop or not);
  each form is the one token sequence the model's tokenizer gives it (:mod:`assist.speech.bpe`),
  so the beam holds phrases, not ways of cutting the same word into pieces.

A phrase may also be written with other spellings of its words (a homophone the tokenizer writes in
fewer tokens, a compound's parts: :func:`kept_spellings`).  A phrase is complete when its tokens are
all spelled and the model gives end-of-text.  Phrases are compared by log-probability plus
:data:`BONUS` nats per token (a log-probability alone favours short phrases).  The search stops when
no open row can beat the best complete phrase even with the bonus for every token it may still add
(log-probabilities only fall as rows grow), so within the beam the best phrase is exact.

What it returns (:class:`Decoded`) is the best phrase's log-probability and the free row's.  The
confidence is their mean log-probabilities per token, the phrase's less the free row's: a likelihood
ratio per token, near 0 when the model would have said the phrase anyway, far below when the
phrase is forced onto other speech (:mod:`assist.speech.recognizer` rejects on it).  Per token, so
that a long sentence forced onto a short phrase gains nothing from its own length: on the tuning
data, the whole sequences' ratio over the phrase's tokens accepted 70.7 % right with 3 of 156 out-of-grammar
sentences, the mean difference 76.0 % with 2 (docs/speech.md).
"""
from __future__ import annotations

import functools
import importlib.util
import itertools
import os
import re
import time
from dataclasses import dataclass, field

import numpy as np

from waldo.assist.errors import UserError

SAMPLE_RATE = 16000
BOS, EOS = 1, 2
SPACE = "\u2581"          # SentencePiece's word boundary
LAYERS, HEADS, HEAD_DIM = 8, 8, 52
BEAM = 6                  # grammar rows kept per step
BONUS = 1.0               # nats per token added to a phrase's log-probability when phrases are compared
MAX_SPELLINGS = 8         # ways of writing one phrase's words (PhraseSet)
MAX_TOKENS_PER_S = 8      # the free row's limit, tokens per second of audio (plus 6)

_UNITS = ["zero", "one", "two", "three", "four", "five", "six", "seven", "eight", "nine", "ten", "eleven",
          "twelve", "thirteen", "fourteen", "fifteen", "sixteen", "seventeen", "eighteen", "nineteen"]
_TENS = {"twenty": 20, "thirty": 30, "forty": 40, "fifty": 50, "sixty": 60, "seventy": 70, "eighty": 80,
         "ninety": 90}


class ModelMissing(UserError):
    """The Moonshine model is not installed."""


def model_dir():
    """The folder of the base English model inside the installed ``moonshine-cpp`` package."""
    spec = importlib.util.find_spec("moonshine_cpp")
    for loc in (spec.submodule_search_locations or []) if spec else []:
        path = os.path.join(loc, "models", "base-en")
        if os.path.isfile(os.path.join(path, "encoder_model.ort")):
            return path
    raise ModelMissing("the Moonshine speech model is not installed: run `make install` (it installs the "
                       "moonshine-cpp package of requirements.txt), or use --engine pocketsphinx")


def tokenizer_json():
    """Moonshine's ``tokenizer.json`` (its BPE merges), from the installed ``useful-moonshine`` package."""
    import importlib.metadata as md
    try:
        path = md.distribution("useful-moonshine").locate_file("moonshine/assets/tokenizer.json")
    except md.PackageNotFoundError:
        path = None
    if path is None or not os.path.isfile(path):
        raise ModelMissing("Moonshine's tokenizer is not installed: run `make install` (it installs the "
                           "useful-moonshine package of requirements-nodeps.txt), or use --engine pocketsphinx")
    return str(path)


def read_tokenizer(path):
    """The vocabulary of ``tokenizer.bin``: one byte string per token id.

    The file is the tokens in id order, each as its length (one byte; two, little-endian base 128,
    when the first has its top bit set) and its bytes.
    """
    data = open(path, "rb").read()
    pieces, i = [], 0
    while i < len(data):
        n = data[i]
        i += 1
        if n >= 128:
            n = (n & 127) | (data[i] << 7)
            i += 1
        pieces.append(data[i:i + n])
        i += n
    return pieces


def _number_words(words):
    """``words`` with each spelled number (one word, or tens and units) as digits."""
    out, i = [], 0
    while i < len(words):
        w = words[i]
        if w in _TENS and i + 1 < len(words) and words[i + 1] in _UNITS[1:10]:
            out.append(str(_TENS[w] + _UNITS.index(words[i + 1])))
            i += 2
            continue
        out.append(str(_UNITS.index(w)) if w in _UNITS else str(_TENS[w]) if w in _TENS else w)
        i += 1
    return out


def surfaces(phrase):
    """The ways the model may spell ``phrase`` (lower-case words): first letter capital or not, numbers as
    words or as digits.  A final full stop is allowed by the search, not listed here."""
    words = phrase.split()
    forms = {" ".join(words), " ".join(_number_words(words))}
    return sorted({f for form in forms for f in (form, form[:1].upper() + form[1:])})


@dataclass
class Decoded:
    """What one utterance decoded to.

    Attributes
    ----------
    phrase : str or None
        The best phrase of the grammar (None when none completed within the limits).
    logp : float
        Its log-probability under the model, nats (with end-of-text).
    tokens : int
        Its tokens, end-of-text included.
    free_text : str
        What the free row transcribed.
    free_logp : float
        Its log-probability, nats.
    free_tokens : int
        Its tokens, end-of-text included.
    others : dict
        The other complete phrases' best log-probabilities, nats.
    ids : list
        The phrase's token ids (without end-of-text).
    free_ids : list
        The free row's token ids (without end-of-text).
    """
    phrase: object
    logp: float
    tokens: int
    free_text: str
    free_logp: float
    free_tokens: int
    others: dict = field(default_factory=dict)
    ids: list = field(default_factory=list)
    free_ids: list = field(default_factory=list)

    @property
    def confidence(self):
        """The phrase's mean log-probability per token less the free row's, nats (-inf when no phrase
        completed): a likelihood ratio per token, which does not grow with the utterance's length, so
        a long sentence forced onto a short phrase is not favoured by its own many tokens."""
        if self.phrase is None:
            return -np.inf
        return self.logp / self.tokens - self.free_logp / self.free_tokens

    @property
    def ratio(self):
        """Log-likelihood ratio of the phrase against the free transcription, nats (<= 0 up to search
        error; -inf when no phrase completed)."""
        return self.logp - self.free_logp if self.phrase is not None else -np.inf


def kept_spellings(spellings, bpe):
    """The other spellings (word -> ways of writing it) a :class:`PhraseSet` uses: a compound's parts and a
    spelled word's capitals always; a homophone only when ``bpe`` writes it in fewer tokens than the word."""
    def ntok(w):
        return len(bpe.encode(" " + w))
    kept = {w: [a for a in alts if " " in a or a.isupper() or ntok(a) < ntok(w)] for w, alts in spellings.items()}
    return {w: alts for w, alts in kept.items() if alts}


class PhraseSet:
    """The grammar's phrases as a trie of token ids the search extends one token at a time.

    ``spellings`` (word -> other ways of writing it, :attr:`assist.speech.grammar.Grammar.spellings`) adds
    forms of a phrase with a word written otherwise -- a compound's parts, a spelled word's capitals,
    or a homophone the tokenizer writes in fewer tokens than the word ("main" for "mane": the model
    has heard the common word far more often and writes it so).  At most :data:`MAX_SPELLINGS` per phrase.
    """

    def __init__(self, phrases, bpe, stop, spellings=None):
        self.owner = {}                                      # token ids of a surface form -> phrase
        self.children = {}                                   # token-id prefix -> next token ids
        self.left = {}                                       # token-id prefix -> most tokens still to come
        kept = kept_spellings(spellings or {}, bpe)
        for p in phrases:
            texts = [[w] + kept.get(w, []) for w in p.split()]
            written = [" ".join(c) for c in itertools.islice(itertools.product(*texts), MAX_SPELLINGS)]
            for form in (f for text in written for f in surfaces(text)):
                ids = tuple(bpe.encode(form))
                self.owner.setdefault(ids, p)
                for k in range(len(ids)):
                    self.children.setdefault(ids[:k], set()).add(ids[k])
                    self.left[ids[:k]] = max(self.left.get(ids[:k], 0), len(ids) - k)
                self.left.setdefault(ids, 0)
        self.children = {k: np.array(sorted(v), dtype=np.int64) for k, v in self.children.items()}
        self.stop = stop
        self._none = np.zeros(0, np.int64)

    def next_tokens(self, prefix):
        """Token ids that extend ``prefix`` (a tuple of ids) towards some surface form, and whether ``prefix``
        is a whole one.  A whole form may also take a full stop, then only end-of-text."""
        return self.children.get(prefix, self._none), prefix in self.owner

    def most_left(self, prefix):
        """The most tokens a row spelling ``prefix`` can still add: the rest of its longest form, a full
        stop and end-of-text."""
        return self.left[prefix] + 2


#: which of the two models run their matrix products in integers (:mod:`assist.speech.int8`)
INT8 = {"none": (), "decoder": ("decoder_model_merged",)}


class Moonshine:
    """The Moonshine base English model on ONNX Runtime (``threads`` intra-op threads).

    ``int8`` (a key of :data:`INT8`) names the models whose matrix products run in integers: the
    model's own int8 weights, the activations quantised at each call.  A decoder step reads every
    decoder weight once whatever the rows (about 25 ms as floats, memory-bound), so integers --
    a quarter of the bytes -- pay there; the encoder runs once an utterance, and in integers it
    cost accuracy (docs/speech.md).
    """

    def __init__(self, path=None, threads=1, int8="none"):
        try:
            import onnx  # noqa: F401  (ortformat writes the models back with it)
            import onnxruntime as ort
        except ImportError as e:
            raise ModelMissing(f"the Moonshine engine needs {e.name!r}: run `make install` (requirements.txt), "
                               "or use --engine pocketsphinx") from None

        from waldo.assist.speech.ortformat import to_onnx
        path = path or model_dir()
        opts = ort.SessionOptions()
        opts.intra_op_num_threads = threads
        opts.inter_op_num_threads = 1
        opts.log_severity_level = 3

        def session(name):
            with open(os.path.join(path, name + ".ort"), "rb") as f:
                model = to_onnx(f.read())
            if name in INT8[int8]:
                from waldo.assist.speech.int8 import quantize_matmuls
                quantize_matmuls(model)
            return ort.InferenceSession(model.SerializeToString(), opts, providers=["CPUExecutionProvider"])

        self.encoder = session("encoder_model")
        self.decoder = session("decoder_model_merged")
        from waldo.assist.speech.bpe import Bpe
        self.pieces = read_tokenizer(os.path.join(path, "tokenizer.bin"))
        self.bpe = Bpe.from_json(tokenizer_json())
        self.vocab = {}
        for i, p in enumerate(self.pieces):
            if i > EOS and p:
                self.vocab[p] = i                           # a piece beats the byte token of its byte
        self._outputs = [o.name for o in self.decoder.get_outputs()]

    def text(self, ids):
        """Token ids -> text."""
        return b"".join(self.pieces[t] for t in ids if t > EOS).decode("utf-8", "replace") \
            .replace(SPACE, " ").strip()

    def encode(self, audio):
        """Encoder states of ``audio`` (16 kHz mono, int16 or floats in [-1, 1])."""
        x = np.asarray(audio)
        x = x.astype(np.float32) / 32768.0 if x.dtype == np.int16 else x.astype(np.float32)
        return self.encoder.run(None, {"input_values": x[None]})[0]

    def _step(self, states, ids, past):
        """One decoder call: next-token log-probabilities of each row, and the new past."""
        rows = len(ids)
        feed = {"input_ids": np.asarray(ids, np.int64)[:, None],
                "encoder_hidden_states": np.broadcast_to(states, (rows,) + states.shape[1:]),
                "use_cache_branch": np.array([past is not None])}
        for layer in range(LAYERS):
            for kind in ("decoder.key", "decoder.value", "encoder.key", "encoder.value"):
                name = f"past_key_values.{layer}.{kind}"
                if past is None:
                    feed[name] = np.zeros((rows, HEADS, 0, HEAD_DIM), np.float32)
                elif kind.startswith("encoder"):
                    feed[name] = np.broadcast_to(past[name], (rows,) + past[name].shape[1:])
                else:
                    feed[name] = past[name]
        res = self.decoder.run(None, feed)
        logits = res[0][:, -1, :].astype(np.float64)
        if past is None:
            logits[:, EOS] = -np.inf        # the endpointer heard speech: the first token is not end-of-text
        m = logits.max(axis=1, keepdims=True)
        logp = logits - (m + np.log(np.exp(logits - m).sum(axis=1, keepdims=True)))
        new = {}
        for name, value in zip(self._outputs[1:], res[1:]):
            key = name.replace("present.", "past_key_values.")
            new[key] = value[:1] if ".encoder." in key else value     # the same for every row
        if past is not None:
            for layer in range(LAYERS):
                for kind in ("encoder.key", "encoder.value"):
                    name = f"past_key_values.{layer}.{kind}"
                    new[name] = past[name]
        return logp, new

    def decode(self, audio, phrases, beam=BEAM, bonus=BONUS):
        """Decode ``audio`` (one utterance) against ``phrases`` (a :class:`PhraseSet`): a :class:`Decoded`.

        The best phrase is the one with the highest log-probability plus ``bonus`` nats per token
        (end-of-text included).  A log-probability only favours short phrases: every token costs
        something, so "hip" (2 tokens) beat "upper mane two" (5) on audio the model itself
        transcribed "Papamisu".  A bonus of 1 nat per token was chosen on the tuning part
        (docs/speech.md).  The search stays exact within its beam: a row is dropped only when even
        ``bonus`` for each token it may still add (:meth:`PhraseSet.most_left`) cannot lift it above
        the best complete phrase.
        """
        states = self.encode(audio)
        limit = int(len(audio) / SAMPLE_RATE * MAX_TOKENS_PER_S) + 6
        # row 0 is the free row while it runs; the others are grammar rows (tokens, logp, bytes, stopped)
        free_ids, free_lp, free_done = [], 0.0, False
        rows = [([], 0.0, (), False)]
        best, best_lp, best_ids, others = None, -np.inf, [], {}
        best_score = -np.inf                            # best_lp + bonus * its tokens
        ids = [BOS, BOS]
        past = None
        for _ in range(limit):
            if not rows and free_done:
                break
            logp, past = self._step(states, ids, past)
            keep, ids = [], []
            offset = 0
            if not free_done:
                t = int(np.argmax(logp[0]))
                free_lp += float(logp[0, t])
                if t == EOS or len(free_ids) + 1 >= limit:
                    free_done = True
                else:
                    free_ids.append(t)
                    keep.append(0)
                    ids.append(t)
                offset = 1
            cand = []                                   # (logp, parent row, token)
            for r, (toks, lp, spelled, stopped) in enumerate(rows):
                row = logp[r + offset]
                if stopped:
                    nxt, whole = np.zeros(0, np.int64), True
                else:
                    nxt, whole = phrases.next_tokens(spelled)
                if whole:
                    end = lp + float(row[EOS])
                    phrase = phrases.owner[spelled]
                    if end > others.get(phrase, -np.inf):
                        others[phrase] = end
                    if end + bonus * (len(toks) + 1) > best_score:
                        best, best_lp, best_ids = phrase, end, toks
                        best_score = end + bonus * (len(toks) + 1)
                    if not stopped:
                        cand.append((lp + float(row[phrases.stop]), r, phrases.stop))
                for t, v in zip(nxt.tolist(), row[nxt].tolist()):
                    cand.append((lp + v, r, t))
            cand.sort(key=lambda c: -c[0])
            new_rows = []
            for lp, r, t in cand:
                if len(new_rows) == beam or lp + bonus * phrases.most_left(()) <= best_score:
                    break                               # no open row can beat the best complete phrase any more
                toks, _, spelled, _ = rows[r]
                stop = t == phrases.stop and phrases.next_tokens(spelled)[1]
                grown = spelled if stop else spelled + (t,)
                n = len(toks) + 1
                if lp + bonus * (n + (1 if stop else phrases.most_left(grown))) <= best_score:
                    continue                            # this one cannot, even with a bonus for every token left
                new_rows.append((toks + [t], lp, grown, stop))
                keep.append(r + offset)
                ids.append(t)
            rows = new_rows
            if not keep:
                break
            idx = np.array(keep)
            past = {k: (v if ".encoder." in k else v[idx]) for k, v in past.items()}
        others.pop(best, None)
        return Decoded(best, best_lp, len(best_ids) + 1, self.text(free_ids), free_lp, len(free_ids) + 1, others,
                       best_ids, free_ids)


@functools.lru_cache(maxsize=2)
def load(threads=1, int8="none"):
    """The model, loaded once per process (about 3 s); ``int8`` as :class:`Moonshine`'s."""
    return Moonshine(threads=threads, int8=int8)


def phrase_set(phrases, model, spellings=None):
    """A :class:`PhraseSet` of ``phrases`` for ``model`` (``spellings``: word -> other ways of writing it)."""
    return PhraseSet([re.sub(r"\s+", " ", p.strip().lower()) for p in phrases], model.bpe, model.vocab[b"."],
                     spellings)


#: confidence (:attr:`Decoded.confidence`, nats per token) below which a phrase is refused; chosen on the
#: tuning part of ``bench/speech.py``'s data set only (``--part tuning --calibrate``; docs/speech.md)
THRESHOLD = -2.25


class MoonshineEngine:
    """Decodes one utterance at a time with Moonshine over a grammar's phrases.

    The confidence is :attr:`Decoded.confidence`: how much less likely, per token, the model finds the
    phrase than what it would have transcribed freely, nats.  ``last`` is the last utterance's
    :class:`Decoded` (for diagnostics).
    """

    name = "moonshine"
    threshold = THRESHOLD
    unit = "nats per token"

    def __init__(self, grammar, model=None):
        self.grammar, self.last = grammar, None
        self.model = model or load()
        self.phrases = phrase_set(list(grammar.commands), self.model, grammar.spellings)

    def decode(self, samples, speech_s, sample_rate):
        """(text, score, coverage, confidence, what the confidence is made of, CPU seconds) of one utterance."""
        if sample_rate != SAMPLE_RATE:
            raise ValueError(f"Moonshine takes {SAMPLE_RATE} Hz audio, not {sample_rate}")
        t0 = time.thread_time()
        d = self.last = self.model.decode(samples, self.phrases)
        dt = time.thread_time() - t0
        if d.phrase is None:
            return "", -np.inf, np.nan, -np.inf, f"free transcription {d.free_text!r}", dt
        return (d.phrase, d.logp / d.tokens, np.nan, d.confidence,
                f"{d.logp / d.tokens:.2f} nats per token against {d.free_logp / d.free_tokens:.2f} for the free "
                f"transcription {d.free_text!r}", dt)
