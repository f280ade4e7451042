"""Spoken names for bones: what a person says to pick a configuration (paper §4.1.5).

Two namings, both made only of plain English words (every one in cmudict, so the recogniser
needs no made-up pronunciation):

``"bones"`` (the default)
    the bone's own name said aloud: the side first, Rigify's letter codes as words and numbers
    as number words: ``upper_arm.L`` -> "left upper arm", ``lip.T.L.001`` -> "left upper lip
    one", the wolf's ``f_palm.04.R`` -> "right front palm four" (the human's ``f_index.01.L`` ->
    "left index one"), ``spine.010`` -> "spine ten".
``"body"``
    the body part: the side, the limb the bone belongs to (found from its name, else from its
    parents': a quadruped's ``f_``/``r_`` toes are its front and hind paws) and, on a hand or paw,
    the finger: ``f_pinky.02.R`` -> "right front paw pinky", ``r_palm.01.L`` -> "left hind paw
    palm", ``front_shin.L`` -> "left front leg".  Several configurations on one part are then
    told apart by a number (:func:`waldo.mapping.configuration.unique_phrases`).
"""
from __future__ import annotations

import re

from .symmetry import side, strip_side

NAMINGS = ("bones", "body")

_ONES = "zero one two three four five six seven eight nine ten eleven twelve thirteen fourteen fifteen " \
        "sixteen seventeen eighteen nineteen".split()
_TENS = "_ _ twenty thirty forty fifty sixty seventy eighty ninety".split()
_CODES = {"t": "upper", "b": "lower", "top": "upper", "bot": "lower", "mid": "middle", "fk": "", "ik": "",
          "def": "", "org": "", "mch": "", "ctrl": ""}
_PREFIXES = ("f", "r")                  # Rigify: f_palm / r_palm (quadruped front / rear), f_index (finger)
_MODIFIERS = {"upper", "lower", "front", "rear", "hind"}
_FINGERS = ("thumb", "index", "middle", "ring", "pinky", "palm")
_REGIONS = [                                                    # first token that matches, bone then parents
    (("palm", "thumb", "index", "ring", "pinky", "finger", "fingers", "hand"), "hand"),
    (("foot", "toe", "heel", "ankle"), "foot"),
    (("thigh", "shin", "calf", "knee", "leg"), "leg"),
    (("forearm", "arm", "elbow", "upperarm"), "arm"),
    (("shoulder", "clavicle"), "shoulder"),
    (("tail",), "tail"),
    (("wing", "feather"), "wing"),
    (("fin",), "fin"),
    (("neck",), "neck"),
    (("face", "nose", "lip", "jaw", "chin", "ear", "brow", "lid", "eye", "forehead", "temple", "cheek",
      "teeth", "tongue", "head", "skull"), "face"),
]


def number_words(n):
    """0..99 as words (``14`` -> "fourteen", ``42`` -> "forty two"); bigger numbers digit by digit."""
    if n < 20:
        return _ONES[n]
    if n < 100:
        return _TENS[n // 10] + ("" if n % 10 == 0 else " " + _ONES[n % 10])
    return " ".join(_ONES[int(d)] for d in str(n))


def _tokens(stem):
    stem = re.sub(r"(?<=[a-z])(?=[A-Z])", " ", stem)
    return [t for t in re.split(r"[^A-Za-z0-9]+", stem) if t]


def _side_word(name):
    s = side(name)
    return {"L": "left", "R": "right"}.get(s, "")


def _ancestor_words(arm, name):
    words = set()
    b = arm[name].parent if arm is not None and name in arm else None
    while b is not None:
        words.update(t.lower() for t in _tokens(b))
        b = arm[b].parent
    return words


def bone_words(name, arm=None):
    """``(side, modifiers, nouns, number)`` of a bone name, each a list of lower-case words.

    A one-letter ``f_``/``r_`` prefix is a quadruped's front/rear limb when ``arm`` shows the bone
    below a ``front_...`` bone (front) or on a side with no ``front_`` above it (rear); else ``f_`` is a
    finger (``f_index`` in the human metarig: dropped) and ``r_``/``l_`` a side.
    """
    sw = _side_word(name)
    toks = _tokens(strip_side(name) if sw else name)
    mods, nouns, number = [], [], []
    above = _ancestor_words(arm, name) if toks and toks[0].lower() in _PREFIXES else set()
    for k, t in enumerate(toks):
        low = t.lower()
        if t.isdigit():
            number += number_words(int(t)).split()
        elif k == 0 and len(toks) > 1 and low == "f":
            if "front" in above:
                mods.append("front")
        elif k == 0 and len(toks) > 1 and low == "r" and sw and arm is not None and "front" not in above:
            mods.append("rear")
        elif k == 0 and len(toks) > 1 and not sw and low in ("l", "r"):
            sw = "left" if low == "l" else "right"
        elif low in _CODES:
            if _CODES[low]:
                mods.append(_CODES[low])
        elif low in _MODIFIERS:
            mods.append(low)
        else:
            nouns.append(low)
    return ([sw] if sw else []), mods, nouns, number


def spoken(name, arm=None):
    """The default spoken phrase of a bone name (the module's ``"bones"`` naming; ``arm`` tells a
    quadruped's ``f_`` front limb from a finger)."""
    sw, mods, nouns, number = bone_words(name, arm)
    words = sw + [m for m in mods if m not in nouns] + nouns + number
    return " ".join(words) or "part"


def _region(arm, name):
    """(region, limb modifiers) of a bone, from its name, else its parents' (None when none matches)."""
    b = name
    while b is not None:
        _s, m, ns, _n = bone_words(b, arm)
        for words, reg in _REGIONS:
            if any(n in words for n in ns):
                limb = ["hind" if x == "rear" else x for x in m if x in ("front", "rear", "hind")]
                if reg == "hand" and limb:             # a quadruped's hand is a paw
                    reg = "paw"
                return reg, limb
        b = arm[b].parent if b in arm else None
    return None, []


def region(arm, name):
    """The body region of a bone for grouping: "left front paw", "face", "spine" (the stem) ..."""
    reg, limb = _region(arm, name)
    sw, _m, nouns, _n = bone_words(name, arm)
    if reg is None:
        return " ".join(nouns) or spoken(name, arm)
    if reg == "face":
        return "face"
    return " ".join(sw + limb + [reg])


def body_part(arm, name):
    """The body-part phrase of a bone (the module's ``"body"`` naming)."""
    sw, mods, nouns, _ = bone_words(name, arm)
    reg, limb = _region(arm, name)
    if reg is None:
        return spoken(name, arm)
    if reg == "face":                             # a face part is named for itself: "left upper lip"
        return " ".join(sw + [m for m in mods if m not in nouns] + nouns) or "face"
    finger = next((n for n in nouns if n in _FINGERS), None) if reg in ("hand", "paw") else None
    return " ".join(sw + limb + [reg] + ([finger] if finger else []))
