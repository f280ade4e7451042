"""``prop.mpd``: the prop as an LDraw multi-part document (LDraw 1.0.2 spec, MPD extension).

The main model places one sub-model per block (``0 FILE block_<element>.ldr``),
with a ``0 STEP`` after each, so LeoCAD / LDCad / Stud.io show one block per
main step; inside a block, the housing and its pins come first, then the
output (axle, liftarm, the child's beam and its pin), each a ``0 STEP``.  The
parts of a block are written in the prop's LDraw world frame and the block is
referenced with the identity, so every part's placement in the file is the
one :func:`design.to_ldraw` gives.
"""
from __future__ import annotations

import numpy as np

from .design import LegoProp, to_ldraw

OUTPUT_ROLES = ("liftarm", "beam", "axle")


def _num(x: float) -> str:
    x = float(np.round(x, 6))
    if x == int(x):
        return str(int(x))
    return f"{x:.6f}".rstrip("0").rstrip(".")


def part_line(colour: int, T_ldraw: np.ndarray, part: str) -> str:
    """A type-1 line: ``1 colour x y z a b c d e f g h i part.dat``."""
    t = T_ldraw[:3, 3]
    R = T_ldraw[:3, :3]
    vals = [*t, *R.reshape(-1)]
    return f"1 {colour} " + " ".join(_num(v) for v in vals) + f" {part}.dat"


def _block_steps(prop: LegoProp, block) -> list[list[int]]:
    first = [i for i in block.pieces if prop.pieces[i].role not in OUTPUT_ROLES
             and not (prop.pieces[i].role == "pin" and prop.pieces[i].link == block.child)]
    rest = [i for i in block.pieces if i not in first]
    return [s for s in (first, rest) if s]


def write_mpd(prop: LegoProp, name: str = "prop") -> str:
    """The text of ``prop.mpd`` for ``prop``."""
    main = "prop.ldr"        # sub-models are block_*.ldr: no name a configuration has can clash
    out = [f"0 FILE {main}", f"0 Waldo prop: {name}", f"0 Name: {main}", "0 Author: Waldo (generated)",
           "0 !LDRAW_ORG Unofficial_Model", ""]
    ident = np.eye(4)
    for blk in prop.blocks:
        out.append(f"0 // step: {blk.title}")
        out.append(part_line(16, ident, blk.id[:-4] if blk.id.endswith(".dat") else blk.id).replace(".dat", ".ldr"))
        out.append("0 STEP")
    out.append("0 NOFILE")
    for blk in prop.blocks:
        out += ["", f"0 FILE {blk.id}.ldr", f"0 {blk.title}", f"0 Name: {blk.id}.ldr",
                "0 Author: Waldo (generated)", "0 !LDRAW_ORG Unofficial_Model", ""]
        for k, step in enumerate(_block_steps(prop, blk)):
            if k:
                out.append("0 STEP")
            for i in step:
                p = prop.pieces[i]
                out.append(part_line(p.colour, to_ldraw(p.T), p.part))
        out.append("0 STEP")
        out.append("0 NOFILE")
    return "\n".join(out) + "\n"
