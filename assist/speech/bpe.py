"""Byte-pair encoding (Sennrich et al., "Neural Machine Translation of Rare Words with Subword Units",
ACL 2016) with a Hugging Face ``tokenizer.json``: text -> the token ids a model was trained on.

Moonshine's tokenizer (:mod:`assist.speech.moonshine`) is SentencePiece-style BPE: the text gets a
word-boundary mark ``▁`` in front and in place of every space, is split into characters, and the
adjacent pair that comes first in the merge list is joined until no listed pair is left; a piece
not in the vocabulary falls back to its UTF-8 bytes (``<0xXX>`` tokens).
"""
from __future__ import annotations

import json

SPACE = "\u2581"


class Bpe:
    """A BPE model: ``vocab`` (piece -> id) and ``ranks`` ((left, right) -> merge rank, lower first)."""

    def __init__(self, vocab, merges):
        self.vocab = vocab
        self.ranks = {}
        for r, m in enumerate(merges):
            pair = tuple(m.split(" ", 1)) if isinstance(m, str) else tuple(m)
            self.ranks.setdefault(pair, r)

    @classmethod
    def from_json(cls, path):
        """The BPE model of a Hugging Face ``tokenizer.json`` (``model.type`` ``BPE``)."""
        with open(path, encoding="utf-8") as f:
            doc = json.load(f)
        model = doc.get("model") or {}
        if model.get("type") != "BPE":
            raise ValueError(f"{path}: not a BPE tokenizer")
        return cls(model["vocab"], model["merges"])

    def pieces(self, text):
        """The pieces of ``text`` (strings, before the byte fallback)."""
        parts = list(SPACE + text.replace(" ", SPACE))
        while len(parts) > 1:
            best, at = None, -1
            for i in range(len(parts) - 1):
                r = self.ranks.get((parts[i], parts[i + 1]))
                if r is not None and (best is None or r < best):
                    best, at = r, i
            if best is None:
                break
            parts[at:at + 2] = [parts[at] + parts[at + 1]]
        return parts

    def encode(self, text):
        """Token ids of ``text``."""
        ids = []
        for p in self.pieces(text):
            if p in self.vocab:
                ids.append(self.vocab[p])
            else:
                ids.extend(self.vocab[f"<0x{b:02X}>"] for b in p.encode("utf-8"))
        return ids
