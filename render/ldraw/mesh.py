"""Flattening: an LDraw file and everything it references -> one triangle soup in its own frame (LDU).

BFC: a file's own polygons come out counter-clockwise where certified (see :mod:`.parse`);
a sub-file placed by a matrix of negative determinant, or after ``0 BFC INVERTNEXT``, has
its winding reversed (both together cancel).  A sub-file of an uncertified file is itself
treated as uncertified.  Colours: a sub-file's code 16 becomes the reference's colour and
its code 24 "the edge colour of" that colour (:data:`.colours.EDGE_OF`); a part flattened
on its own keeps 16 (= the colour its placement gives it).

Connection primitives (:mod:`.connections`) met on the way are recorded as raw
connections (their frame, their extent along their own y axis) and not looked inside.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from .colours import EDGE, EDGE_OF, MAIN
from . import connections as _conn


@dataclass
class Geometry:
    """Flattened geometry of one file in its own frame (LDU).

    ``tris`` (N,3,3) float64, ``colour`` (N,) int64 codes, ``cert`` (N,) bool (winding known),
    ``lines`` (M,2,3), ``line_colour`` (M,), ``conns``: list of :class:`.connections.Raw`,
    ``missing``: names of files that could not be resolved (anywhere below).
    """
    tris: np.ndarray
    colour: np.ndarray
    cert: np.ndarray
    lines: np.ndarray
    line_colour: np.ndarray
    conns: list = field(default_factory=list)
    missing: frozenset = frozenset()


def empty():
    """A geometry with nothing in it."""
    return Geometry(np.zeros((0, 3, 3)), np.zeros(0, np.int64), np.zeros(0, bool),
                    np.zeros((0, 2, 3)), np.zeros(0, np.int64))


def _recolour(codes, colour):
    if colour == MAIN or len(codes) == 0:
        return codes
    out = codes.copy()
    out[codes == MAIN] = colour
    out[codes == EDGE] = EDGE_OF | colour if colour != EDGE else EDGE
    return out


def place(g, matrix, colour, invert, parent_cert=True):
    """``g`` placed by ``matrix`` (4x4) in ``colour``: a new :class:`Geometry` in the parent's frame."""
    A, t = matrix[:3, :3], matrix[:3, 3]
    flip = (np.linalg.det(A) < 0) != bool(invert)
    tris = g.tris @ A.T + t
    if flip and len(tris):
        tris = tris[:, [0, 2, 1]]
    lines = g.lines @ A.T + t
    cert = g.cert if parent_cert else np.zeros_like(g.cert)
    conns = [c.placed(matrix, invert) for c in g.conns]
    return Geometry(tris, _recolour(g.colour, colour), cert, lines, _recolour(g.line_colour, colour),
                    conns, g.missing)


def concat(parts, conns=(), missing=frozenset()):
    """Concatenate geometries (same frame) plus extra raw connections and missing names."""
    parts = list(parts)
    if not parts:
        g = empty()
        g.conns, g.missing = list(conns), frozenset(missing)
        return g
    allc = [c for p in parts for c in p.conns] + list(conns)
    miss = frozenset(missing).union(*[p.missing for p in parts])
    return Geometry(np.concatenate([p.tris for p in parts]).reshape(-1, 3, 3),
                    np.concatenate([p.colour for p in parts]),
                    np.concatenate([p.cert for p in parts]),
                    np.concatenate([p.lines for p in parts]).reshape(-1, 2, 3),
                    np.concatenate([p.line_colour for p in parts]), allc, miss)


def own_geometry(f):
    """The polygons and lines of a parsed file itself (no references)."""
    return Geometry(np.asarray(f.tris, float).reshape(-1, 3, 3), np.asarray(f.tri_colour, np.int64),
                    np.asarray(f.tri_cert, bool), np.asarray(f.lines, float).reshape(-1, 2, 3),
                    np.asarray(f.line_colour, np.int64))


def flatten(f, load):
    """Flatten parsed file ``f``; ``load(name) -> Geometry or None`` gives each referenced file's
    flattened geometry (memoised by the caller), None when it cannot be resolved."""
    pieces = [own_geometry(f)]
    extra, missing = [], set()
    for r in f.refs:
        sub = load(r.name)
        if sub is None:
            missing.add(r.name)
            continue
        family = _conn.family(r.name)
        if family is not None:
            if family != "opaque":
                extra.append(_conn.raw_from_primitive(family, r.name, sub, r.matrix, r.invert))
            sub = Geometry(sub.tris, sub.colour, sub.cert, sub.lines, sub.line_colour, [], sub.missing)
        pieces.append(place(sub, r.matrix, r.colour, r.invert, f.certified))
    return concat(pieces, extra, missing)


def normals(tris):
    """Unit normals (N,3) of triangles (N,3,3): (b-a)x(c-a) normalised (0 for degenerate ones)."""
    n = np.cross(tris[:, 1] - tris[:, 0], tris[:, 2] - tris[:, 0])
    ln = np.linalg.norm(n, axis=1, keepdims=True)
    return np.divide(n, ln, out=np.zeros_like(n), where=ln > 1e-12)
