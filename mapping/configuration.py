"""Configurations: a solved partition with its name and voice phrase.

Each configuration is switched by a voice command (paper §4.1.5): its phrase is
the spoken form of the partition's root bone (``upper_arm.L`` -> "left upper
arm", :mod:`waldo.mapping.phrases`), made unique within the rig map;
:func:`rename` names configurations by body part instead.
"""
from __future__ import annotations

from dataclasses import dataclass

from .phrases import NAMINGS, body_part, number_words, spoken


@dataclass
class Configuration:
    name: str
    phrase: str
    bones: tuple
    cost: float
    terms: dict
    bone_terms: dict
    bindings: list
    rotation_orders: dict
    prop: list
    controls: str = "rot+loc"       # "rot+loc", "rot" or "loc"



def _roots(arm, bones):
    inside = set(bones)
    return [b for b in bones if arm[b].parent not in inside]


def make_configuration(arm, sol, controls):
    roots = _roots(arm, sol.bones)
    name = roots[0] if len(roots) == 1 else " + ".join(roots[:2]) + (" …" if len(roots) > 2 else "")
    phrase = spoken(roots[0], arm) if len(roots) == 1 else " and ".join(spoken(r, arm) for r in roots[:2])
    if controls == "loc":
        name += " position"
        phrase += " position"
    return Configuration(name, phrase, sol.bones, sol.cost, dict(sol.terms), sol.bone_terms,
                         list(sol.bindings), dict(sol.rotation_orders), sol.prop, controls)


def unique_phrases(configs):
    """Make phrases (and names) unique in place: a repeated phrase gets "two", "three", ... (never one
    that another configuration already says), its name " (2)", " (3)", ..."""
    used = {c.phrase for c in configs}
    names = {c.name for c in configs}
    count = {}
    for c in configs:
        base, bname = c.phrase, c.name
        count[base] = count.get(base, 0) + 1
        if count[base] == 1:
            continue
        k = count[base]
        while f"{base} {number_words(k)}" in used or f"{bname} ({k})" in names:
            k += 1
        count[base] = k
        c.phrase, c.name = f"{base} {number_words(k)}", f"{bname} ({k})"
        used.add(c.phrase)
        names.add(c.name)


def rename(configs, arm, naming="bones"):
    """Name configurations by ``naming`` (:data:`waldo.mapping.phrases.NAMINGS`) in place.

    ``"bones"`` keeps the solver's names (the root bones) and phrases; ``"body"`` names and phrases
    each by its root bone's body part ("left front paw pinky"), numbered where several share one.
    """
    if naming not in NAMINGS:
        raise ValueError(f"naming must be one of {NAMINGS}, not {naming!r}")
    if naming == "bones":
        return configs
    for c in configs:
        roots = _roots(arm, c.bones)
        words = dict.fromkeys(body_part(arm, r) for r in roots)
        phrase = " and ".join(list(words)[:2])
        if c.controls == "loc":
            phrase += " position"
        c.name = c.phrase = phrase
    unique_phrases(configs)
    return configs
