"""LDraw colours: the ``!COLOUR`` table of ``LDConfig.ldr`` and direct colours.

Codes follow the LDraw colour spec: 16 is "the colour of the placement" (inherit),
24 "the edge colour of the placement's colour", ``0x2RRGGBB`` a direct RGB colour.
Inside flattened meshes :data:`EDGE_OF` ``| c`` stands for "the edge colour of c"
(a code-24 line placed in colour c).  RGB values are floats in 0..1.
"""
from __future__ import annotations

import re
from dataclasses import dataclass

MAIN = 16
EDGE = 24
EDGE_OF = 1 << 28          # flag: EDGE_OF | c = the edge colour of colour c
DIRECT = 0x2000000         # 0x2RRGGBB: direct colour

_HEX = re.compile(r"#([0-9a-fA-F]{6})")


@dataclass(frozen=True)
class Colour:
    """One LDConfig colour: ``code``, ``name``, ``rgb`` and ``edge`` (0..1 floats), ``alpha`` (0..1)."""
    code: int
    name: str
    rgb: tuple
    edge: tuple
    alpha: float = 1.0


def _hex_rgb(text):
    m = _HEX.fullmatch(text.strip())
    if not m:
        return None
    v = int(m.group(1), 16)
    return ((v >> 16) / 255.0, ((v >> 8) & 255) / 255.0, (v & 255) / 255.0)


def parse_ldconfig(text):
    """``!COLOUR`` lines of an LDConfig text -> {code: :class:`Colour`}.

    An ``EDGE`` given as a colour code (instead of ``#RRGGBB``) takes that colour's value.
    """
    table, edge_refs = {}, {}
    for line in text.splitlines():
        tok = line.split()
        if len(tok) < 3 or tok[0] != "0" or tok[1] != "!COLOUR":
            continue
        kv = {}
        i = 3
        while i < len(tok) - 1:
            kv[tok[i].upper()] = tok[i + 1]
            i += 1
        try:
            code = int(kv["CODE"])
        except (KeyError, ValueError):
            continue
        rgb = _hex_rgb(kv.get("VALUE", "")) or (0.5, 0.5, 0.5)
        edge = _hex_rgb(kv.get("EDGE", ""))
        if edge is None:
            edge_refs[code] = kv.get("EDGE", "")
            edge = (0.2, 0.2, 0.2)
        alpha = int(kv["ALPHA"]) / 255.0 if kv.get("ALPHA", "").isdigit() else 1.0
        table[code] = Colour(code, tok[2], rgb, edge, alpha)
    for code, ref in edge_refs.items():
        if ref.isdigit() and int(ref) in table:
            c = table[code]
            table[code] = Colour(c.code, c.name, c.rgb, table[int(ref)].rgb, c.alpha)
    return table


def is_direct(code):
    """True for a direct colour ``0x2RRGGBB``."""
    return DIRECT <= code <= 0x2FFFFFF


def direct_rgb(code):
    """RGB (0..1) of a direct colour ``0x2RRGGBB``."""
    v = code & 0xFFFFFF
    return ((v >> 16) / 255.0, ((v >> 8) & 255) / 255.0, (v & 255) / 255.0)


def parse_code(token):
    """A colour token of an LDraw line -> int code (decimal, or ``0x2RRGGBB`` hex); ValueError otherwise."""
    t = token.strip()
    if t.lower().startswith("0x"):
        return int(t, 16)
    return int(t)


def resolve(code, placement, table, unknown=None):
    """The RGB (0..1) of mesh colour ``code`` in a placement of colour ``placement``.

    ``unknown``: an optional set collecting codes not in ``table`` (drawn mid grey).
    """
    if code == MAIN:
        code = placement
        if code in (MAIN, EDGE):
            code = 7 if code == MAIN else 0
    if code == EDGE:
        return _edge(placement, table, unknown)
    if code & EDGE_OF and not is_direct(code):
        return _edge(code & ~EDGE_OF, table, unknown)
    if is_direct(code):
        return direct_rgb(code)
    c = table.get(code)
    if c is None:
        if unknown is not None:
            unknown.add(code)
        return (0.5, 0.5, 0.5)
    return c.rgb


def _edge(code, table, unknown):
    if is_direct(code):
        return (0.2, 0.2, 0.2)
    c = table.get(code)
    if c is None:
        if unknown is not None and code not in (MAIN, EDGE):
            unknown.add(code)
        return (0.2, 0.2, 0.2)
    return c.edge
