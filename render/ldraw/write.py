"""Writing LDraw models: type-1 lines, ``0 STEP``, MPD documents with sub-models.

Numbers are written with up to 6 decimals (LDU), trailing zeros dropped, as LDraw tools do.
"""
from __future__ import annotations

import numpy as np


def _num(x):
    s = f"{float(x):.6f}".rstrip("0").rstrip(".")
    return "0" if s in ("-0", "") else s


def ref_line(name, colour, matrix):
    """The type-1 line placing file ``name`` in ``colour`` by ``matrix`` (4x4, LDU)."""
    M = np.asarray(matrix, float)
    nums = [M[0, 3], M[1, 3], M[2, 3]] + list(M[:3, :3].ravel())
    code = f"0x{colour:07X}" if colour >= 0x2000000 else str(int(colour))
    return "1 " + code + " " + " ".join(_num(v) for v in nums) + " " + name


def model_text(name, steps, title=None):
    """An LDraw (sub-)model: ``steps`` is a list of steps, each a list of ``(file name, colour,
    matrix)``; a ``0 STEP`` ends every step.  Starts with ``0 FILE name`` (for an MPD)."""
    out = [f"0 FILE {name}", f"0 {title or name}", f"0 Name: {name}", "0 Author: Waldo", ""]
    for step in steps:
        out += [ref_line(n, c, m) for n, c, m in step]
        out.append("0 STEP")
    return "\n".join(out) + "\n0 NOFILE\n"


def mpd_text(models):
    """An MPD document from ``[(name, steps, title)]``; the first model is the main one."""
    return "".join(model_text(n, s, t) for n, s, t in models)
