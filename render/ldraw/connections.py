"""Connection points of a part, from the LDraw library's own hole, pin and axle primitives.

A part's file places primitives (directly or through sub-parts and ``s\\`` files) such as
``beamhole.dat``, ``peghole.dat``, ``connhole.dat``, ``npeghol*.dat`` (pin holes),
``axlehole.dat``, ``axlehol*.dat``, ``axl*hol*.dat``, ``axle.dat`` (axle-shaped surfaces)
and ``connect*.dat``, ``confric*.dat`` (pins).  Every LDraw cylinder-like primitive runs
along its own y axis; its extent along y is read from its own geometry, so a scaled
``axle.dat`` (an axle 6 is ``axle.dat`` scaled 120 along y) gives its true length.

Axle-shaped primitives draw both axles (outside surface: normals point away from the
axis) and axle holes (inside surface: normals point at the axis, by ``BFC INVERTNEXT``);
the kind is told from the BFC-oriented normals of the primitive as placed.

A plain ``4-4cyli.dat`` facing its axis with the pin radius (6 LDU) and 8 to 20 LDU long is
a pin hole too: some parts (the EV3 large motor's drive hub, 54725.dat) draw their pin holes
with bare cylinders.  Studs (``stud*.dat``) are not looked inside (a tube's inside is such a
cylinder but no pin hole).

Coaxial pieces of the same kind are merged into one segment when their gap along the
axis is at most :data:`MERGE_GAP` LDU: a pin hole is often drawn as two ``peghole.dat``
end rings (2 LDU each) at its two faces, and a pin as two ``confric`` halves.
"""
from __future__ import annotations

import re
from dataclasses import dataclass

import numpy as np

KINDS = ("pinhole", "axlehole", "pin", "axle")
MERGE_GAP = 16.5          # LDU: the inside of a 20-LDU hole between its two 2-LDU end rings is 16
COAXIAL_DIST = 0.5        # LDU
COAXIAL_SIN = np.sin(np.radians(1.0))

_PINHOLE = re.compile(r"^(peghole\d*|connhol(e|\d+)|beamhol(e|\d+)|wpinhol(e|\d+))$")
HOLE_DEPTH = 20.0         # LDU: a peg-hole end ring met alone marks a hole one stud deep
_RING = 4.0               # LDU: a pin-hole primitive shorter than this is an end ring
_AXLE = re.compile(r"^(axle|axlehole|axlehol\d+|axleho\d+|axl\dhol(e|\d+)|axl\dho\d+)$")
_PIN = re.compile(r"^(connect\d*|confric\d*)$")
_CYLINDER = re.compile(r"^4-4cyli$")
_OPAQUE = re.compile(r"^stud\w*$")           # studs and tubes: never holes, not looked inside
PIN_RADIUS = 6.0          # LDU: a Technic pin hole's radius (an r = 8 LDU counterbore at its ends)
RADIUS_TOL = 0.3          # LDU
MIN_CYLINDER_HOLE = 8.0   # LDU: a plain cylinder shorter than this is not taken for a pin hole,
MAX_CYLINDER_HOLE = 20.0  # nor one longer than a stud (the colour sensor's 22-LDU lens bore)


def family(name):
    """The connection family of a referenced file name: 'pinhole', 'pin', 'axle' (axle-shaped:
    axle or axle hole), 'cylinder' (a plain full cylinder: a pin hole when it faces its axis, has
    the pin radius and is long enough), 'opaque' (studs: no connection, not looked inside) or None."""
    base = name.replace("\\", "/").lower().rsplit("/", 1)[-1]
    if base.endswith(".dat"):
        base = base[:-4]
    if "/" in name.replace("\\", "/") and not name.replace("\\", "/").lower().startswith(("48/", "8/")):
        return None       # a sub-part path (s/...) is a part's own piece, not a primitive
    if _PINHOLE.match(base):
        return "pinhole"
    if _PIN.match(base):
        return "pin"
    if _AXLE.match(base):
        return "axle"
    if _CYLINDER.match(base):
        return "cylinder"
    if _OPAQUE.match(base):
        return "opaque"
    return None


@dataclass
class Raw:
    """One connection primitive as met while flattening: ``T`` (4x4) from its frame to the
    current one, its extent ``lo``..``hi`` along its own y axis (LDU), ``sign`` +1 when its
    surface faces away from the axis (male), -1 when towards it (a hole), 0 unknown."""
    family: str
    name: str
    T: np.ndarray
    lo: float
    hi: float
    sign: float

    def placed(self, matrix, invert=False):
        """This record in the parent's frame (a reference by ``matrix``; INVERTNEXT turns it inside out)."""
        return Raw(self.family, self.name, matrix @ self.T, self.lo, self.hi,
                   -self.sign if invert else self.sign)

    @property
    def kind(self):
        if self.family == "pinhole":
            return "pinhole"
        if self.family == "pin":
            return "pin"
        if self.family == "cylinder":
            return "pinhole" if self.is_pin_hole() else None
        return "axle" if self.sign > 0 else "axlehole"

    def is_pin_hole(self):
        """For a plain cylinder: faces its axis, has the pin hole radius and a length from
        :data:`MIN_CYLINDER_HOLE` to :data:`MAX_CYLINDER_HOLE`."""
        rx, ry, rz = (np.linalg.norm(self.T[:3, i]) for i in range(3))
        return (self.sign < 0 and abs(rx - PIN_RADIUS) < RADIUS_TOL and abs(rz - PIN_RADIUS) < RADIUS_TOL
                and MIN_CYLINDER_HOLE <= ry * (self.hi - self.lo) <= MAX_CYLINDER_HOLE)


def raw_from_primitive(fam, name, geom, matrix, invert):
    """The :class:`Raw` of primitive ``name`` (flattened ``geom``, its own frame) placed by ``matrix``."""
    pts = np.concatenate([geom.tris.reshape(-1, 3), geom.lines.reshape(-1, 3)])
    lo, hi = (float(pts[:, 1].min()), float(pts[:, 1].max())) if len(pts) else (0.0, 0.0)
    sign = 0.0
    t = geom.tris[geom.cert]
    if len(t):
        n = np.cross(t[:, 1] - t[:, 0], t[:, 2] - t[:, 0])           # area-weighted, BFC-oriented
        c = t.mean(axis=1)
        r = c.copy()
        r[:, 1] = 0
        rl = np.linalg.norm(r, axis=1)
        ok = rl > 1e-9
        d = np.einsum("ij,ij->i", n[ok], r[ok] / rl[ok, None])
        tot = np.abs(d).sum()
        sign = float(np.sign(d.sum())) if tot > 0 and abs(d.sum()) > 0.2 * tot else 0.0
    if fam == "pinhole" and hi - lo < _RING:
        hi = lo + HOLE_DEPTH      # the end ring's own +y points into the hole
    raw = Raw(fam, name, np.eye(4), lo, hi, sign)
    return raw.placed(matrix, invert)


@dataclass(frozen=True)
class Connection:
    """One connection point of a part (part frame, LDU).

    ``kind``: 'pinhole', 'axlehole', 'pin' or 'axle'; ``axis``: unit vector (sign made canonical:
    its first non-zero component is positive); ``start``/``end``: the segment's two ends
    (``end - start`` is along ``axis``); ``position``: its centre; ``length`` in LDU;
    ``primitives``: the names of the library primitives it was found from.
    """
    kind: str
    position: tuple
    axis: tuple
    start: tuple
    end: tuple
    length: float
    primitives: tuple

    def moved(self, matrix):
        """This connection in the frame a placement ``matrix`` (4x4, part -> world, LDU) puts it in."""
        M = np.asarray(matrix, float)
        s = M[:3, :3] @ np.asarray(self.start) + M[:3, 3]
        e = M[:3, :3] @ np.asarray(self.end) + M[:3, 3]
        a = _canonical(M[:3, :3] @ np.asarray(self.axis))
        if np.dot(e - s, a) < 0:
            s, e = e, s
        r = lambda v: tuple(round(float(x), 4) + 0.0 for x in v)   # noqa: E731
        return Connection(self.kind, r((s + e) / 2), r(a), r(s), r(e), self.length, self.primitives)

    def as_dict(self):
        return {"kind": self.kind, "position": list(self.position), "axis": list(self.axis),
                "start": list(self.start), "end": list(self.end), "length": self.length}


def _canonical(v):
    v = v / np.linalg.norm(v)
    for x in v:
        if abs(x) > 1e-6:
            return v if x > 0 else -v
    return v


def _segment(r):
    A, o = r.T[:3, :3], r.T[:3, 3]
    return A @ np.array([0, r.lo, 0]) + o, A @ np.array([0, r.hi, 0]) + o, A[:, 1]


def _overlaps(r, q):
    """True when raw records ``r`` and ``q`` are coaxial and their segments overlap or nearly touch."""
    a0, a1, aa = _segment(r)
    b0, b1, ba = _segment(q)
    if np.linalg.norm(aa) < 1e-9 or np.linalg.norm(ba) < 1e-9:
        return False
    ax, bx = aa / np.linalg.norm(aa), ba / np.linalg.norm(ba)
    if np.linalg.norm(np.cross(ax, bx)) > COAXIAL_SIN:
        return False
    d = b0 - a0
    if np.linalg.norm(d - np.dot(d, ax) * ax) > COAXIAL_DIST:
        return False
    s0, s1 = sorted((0.0, float(np.dot(a1 - a0, ax))))
    t0, t1 = sorted((float(np.dot(b0 - a0, ax)), float(np.dot(b1 - a0, ax))))
    return t0 - s1 <= MERGE_GAP and s0 - t1 <= MERGE_GAP


def _settle_signs(raws):
    """Axle-shaped records whose side cannot be told from their own faces (edge lines only, flat
    rings) take the side of a coaxial overlapping record that can; with none they count as holes."""
    known = [r for r in raws if r.family == "axle" and r.sign != 0]
    out = []
    for r in raws:
        if r.family == "axle" and r.sign == 0:
            mate = next((q for q in known if _overlaps(r, q)), None)
            r = Raw(r.family, r.name, r.T, r.lo, r.hi, mate.sign if mate is not None else -1.0)
        out.append(r)
    return out


def merge(raws):
    """Raw records (part frame) -> merged :class:`Connection` list, sorted by kind then position."""
    raws = _settle_signs(raws)
    lines = []          # [kind, origin, axis, [(t0, t1, names)]]
    for r in raws:
        A, o = r.T[:3, :3], r.T[:3, 3]
        a = A[:, 1]
        if np.linalg.norm(a) < 1e-9:
            continue
        p0, p1 = A @ np.array([0, r.lo, 0]) + o, A @ np.array([0, r.hi, 0]) + o
        axis = _canonical(a)
        kind = r.kind
        if kind is None:
            continue
        for ln in lines:
            if ln[0] != kind or np.linalg.norm(np.cross(ln[2], axis)) > COAXIAL_SIN:
                continue
            d = p0 - ln[1]
            if np.linalg.norm(d - np.dot(d, ln[2]) * ln[2]) < COAXIAL_DIST:
                break
        else:
            ln = [kind, p0.copy(), axis, []]
            lines.append(ln)
        t0, t1 = sorted((float(np.dot(p0 - ln[1], ln[2])), float(np.dot(p1 - ln[1], ln[2]))))
        ln[3].append((t0, t1, r.name))
    out = []
    for kind, origin, axis, segs in lines:
        segs.sort()
        cur = None
        for t0, t1, name in segs:
            if cur is not None and t0 - cur[1] <= MERGE_GAP:
                cur = [cur[0], max(cur[1], t1), cur[2] | {name}]
            else:
                if cur is not None:
                    out.append(_make(kind, origin, axis, cur))
                cur = [t0, t1, {name}]
        out.append(_make(kind, origin, axis, cur))
    out.sort(key=lambda c: (KINDS.index(c.kind), c.position))
    return out


def _make(kind, origin, axis, seg):
    s = origin + seg[0] * axis
    e = origin + seg[1] * axis
    r = lambda v: tuple(round(float(x), 4) + 0.0 for x in v)   # noqa: E731
    return Connection(kind, r((s + e) / 2), r(axis), r(s), r(e), round(seg[1] - seg[0], 4),
                      tuple(sorted(n.replace("\\", "/").lower() for n in seg[2])))
