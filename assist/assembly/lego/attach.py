"""Pinning an extra part (a tag panel, a sensor) to a beam of a link: try a place, keep it if clear.

:func:`try_attach` adds the pieces and their pins as a block of their own, grows the beam to the holes
used, and asks the ``checker`` (:func:`.clearance.block_checker`); if the block clashes, everything is
put back as it was.
"""
from __future__ import annotations

import copy

from .design import Block, Join, LegoProp, size_beam


def try_attach(prop: LegoProp, c, pieces, pin_at: list, holes: set, block_id: str, title: str, info: dict,
               checker=None) -> Block | None:
    """Add ``pieces`` to carrier ``c``'s link (``pin_at``: indices into ``pieces`` of the pins, each
    joining ``pieces[0]`` to the beam; ``holes``: the beam holes they take).  Returns the block, or None
    (nothing changed) when the checker finds a clash."""
    base = len(prop.pieces)
    saved = (list(prop.pieces), list(prop.joins), list(prop.blocks))
    old = (c.lo, c.hi, set(c.used), copy.deepcopy(prop.pieces[c.piece]))
    blk = Block(block_id, info.get("element"), title, c.link, None, info=dict(info, carrier=c.piece))
    for k, p in enumerate(pieces):
        p.block = blk.id
        p.link = c.link
        prop.pieces.append(p)
        blk.pieces.append(base + k)
    for k in pin_at:
        prop.joins.append(Join(base + k, (base, c.piece), "pin"))
    prop.blocks.append(blk)
    c.lo, c.hi = min(c.lo, min(holes)), max(c.hi, max(holes))
    c.used |= set(holes)
    size_beam(prop.pieces[c.piece], c)
    if checker is None or checker(prop, blk):
        return blk
    prop.pieces[:], prop.joins[:], prop.blocks[:] = saved
    c.lo, c.hi, c.used = old[0], old[1], old[2]
    prop.pieces[c.piece] = old[3]
    return None


def fits(c, holes: set) -> bool:
    """The holes are free and the beam stays within 15 holes (on the base: within its own holes)."""
    if holes & c.used or holes & c.reserved:
        return False
    if c.link == "base":
        return c.lo <= min(holes) and max(holes) <= c.hi
    return max(c.hi, max(holes)) - min(c.lo, min(holes)) <= 14
