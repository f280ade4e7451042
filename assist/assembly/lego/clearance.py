"""Does the prop keep clear of itself?  At rest and as each joint turns a quarter turn either way.

Pairs of parts that are joined by design (a pin or axle and a part it sits in) are not compared: they
touch by construction and :mod:`.solid` counts only real interpenetration anyway.  Turning a joint turns
its whole subtree (every link below it) about the hub's axis; the subtree is compared with the rest.
"""
from __future__ import annotations

import numpy as np
from scipy.spatial.transform import Rotation

from .design import LegoProp
from .solid import Solids, collisions

SWEEP_DEG = tuple(float(a) for a in range(-90, 91, 10) if a)     # a quarter turn each way, 10° apart


def joined_pairs(prop: LegoProp) -> set:
    return {frozenset((j.piece, h)) for j in prop.joins for h in j.holds}


def subtree(prop: LegoProp, link: str) -> set:
    out = {link}
    todo = [link]
    while todo:
        cur = todo.pop()
        for k, v in prop.links.items():
            if v.parent == cur and k not in out:
                out.add(k)
                todo.append(k)
    return out


def turned(prop: LegoProp, link: str, deg: float) -> list:
    """Every piece's pose with ``link``'s joint turned by ``deg`` (its subtree moves)."""
    lk = prop.links[link]
    R = Rotation.from_rotvec(np.radians(deg) * np.asarray(lk.axis)).as_matrix()
    M = np.eye(4)
    M[:3, :3] = R
    M[:3, 3] = lk.pivot - R @ lk.pivot
    moving = subtree(prop, link)
    return [M @ p.T if p.link in moving else p.T for p in prop.pieces]


def clashes(prop: LegoProp, solids: Solids, only=None, sweep=SWEEP_DEG) -> list:
    """``[(joint link or None for rest, degrees, i, j, n)]``: the pairs of pieces that interpenetrate.

    ``only``: piece indices; when given, only pairs with one of them are compared.
    """
    skip = joined_pairs(prop)
    n = len(prop.pieces)
    only = set(range(n)) if only is None else set(only)
    out = []
    pairs = [(i, k) for i in range(n) for k in range(i + 1, n)
             if (i in only or k in only) and frozenset((i, k)) not in skip]
    out += [(None, 0.0, i, k, m) for i, k, m in collisions(solids, prop.pieces, [p.T for p in prop.pieces], pairs)]
    for lid, lk in prop.links.items():
        if lk.element is None:
            continue
        moving = subtree(prop, lid)
        mv = [i for i, p in enumerate(prop.pieces) if p.link in moving]
        st = [i for i, p in enumerate(prop.pieces) if p.link not in moving]
        prs = [(i, k) for i in mv for k in st if (i in only or k in only) and frozenset((i, k)) not in skip]
        if not prs:
            continue
        for deg in sweep:
            out += [(lid, deg, i, k, m) for i, k, m in collisions(solids, prop.pieces, turned(prop, lid, deg), prs)]
    return out


def block_checker(solids: Solids):
    """A ``checker`` for :func:`.design.design_prop`: the newest block's parts clash with nothing."""
    def check(prop: LegoProp, block) -> bool:
        grown = [i for i in prop.link_pieces(block.link) if prop.pieces[i].role == "beam"]   # resized beams
        return not clashes(prop, solids, only=list(block.pieces) + grown)
    return check
