"""LDraw file text -> commands (line types 0-5), MPD documents split into their sub-files.

Only syntax lives here; resolving names and flattening geometry is :mod:`.mesh`'s.
Coordinates are LDU (1 stud = 20 LDU, 1 plate = 8 LDU, 1 brick = 24 LDU; LDraw's
frame: -y is up).  A type-1 line's 12 numbers ``x y z a b c d e f g h i`` give the
matrix [[a b c x] [d e f y] [g h i z] [0 0 0 1]] from the sub-file's frame to this one.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from .colours import parse_code


def norm_name(name):
    """An LDraw file reference -> the lookup key: lower case, ``/`` separators, no surrounding blanks."""
    return name.strip().replace("\\", "/").lower()


@dataclass
class Ref:
    """A type-1 line: sub-file ``name`` in ``colour``, placed by ``matrix`` (4x4, LDU)."""
    colour: int
    matrix: np.ndarray
    name: str
    invert: bool          # BFC INVERTNEXT preceded it
    step: int             # 0-based build step (``0 STEP`` lines before it)
    line: int


@dataclass
class LDrawFile:
    """One parsed LDraw file (or one sub-file of an MPD document).

    ``tris``/``tri_colour``/``tri_cert``: own triangles (quads split), with their winding
    already made counter-clockwise where ``tri_cert`` (BFC certified and CLIP on);
    ``lines``/``line_colour``: own type-2 edge lines; ``refs``: type-1 references.
    ``bad_lines`` counts malformed lines (skipped).
    """
    name: str
    title: str = ""
    part_type: str = ""          # from ``0 !LDRAW_ORG`` (Part, Subpart, Primitive, Model, ...), lower case
    certified: bool = False
    tris: list = field(default_factory=list)
    tri_colour: list = field(default_factory=list)
    tri_cert: list = field(default_factory=list)
    lines: list = field(default_factory=list)
    line_colour: list = field(default_factory=list)
    refs: list = field(default_factory=list)
    steps: int = 1            # build steps holding a line (a trailing ``0 STEP`` opens none)
    bad_lines: int = 0


def _floats(tok, n):
    return [float(t) for t in tok[:n]]


def parse_file(text, name=""):
    """Parse one LDraw file's text (no ``0 FILE`` splitting) into an :class:`LDrawFile`."""
    f = LDrawFile(name=norm_name(name))
    winding_cw = False
    clip = True
    invert_next = False
    step = last_step = 0
    first_comment = True
    for ln, raw in enumerate(text.splitlines(), 1):
        tok = raw.split()
        if not tok:
            continue
        kind = tok[0]
        try:
            if kind == "0":
                if len(tok) > 1 and first_comment and tok[1] not in ("BFC", "FILE", "STEP", "!LDRAW_ORG"):
                    f.title = raw.strip()[1:].strip()
                first_comment = False
                if len(tok) < 2:
                    continue
                cmd = tok[1].upper()
                if cmd == "BFC":
                    words = [t.upper() for t in tok[2:]]
                    if "CERTIFY" in words:
                        f.certified = True
                        winding_cw = "CW" in words
                    elif "NOCERTIFY" in words:
                        f.certified = False
                    if "INVERTNEXT" in words:
                        invert_next = True
                    if "NOCLIP" in words:
                        clip = False
                    elif "CLIP" in words:
                        clip = True
                    if "CW" in words and "CERTIFY" not in words:
                        winding_cw = True
                    elif "CCW" in words and "CERTIFY" not in words:
                        winding_cw = False
                elif cmd == "STEP":
                    step += 1
                elif cmd in ("!LDRAW_ORG", "LDRAW_ORG") and len(tok) > 2:
                    f.part_type = tok[2].lower()
                elif cmd == "UNOFFICIAL" and len(tok) > 2 and not f.part_type:
                    f.part_type = tok[2].lower()
                continue
            first_comment = False
            last_step = step
            if kind == "1":
                if len(tok) < 15:
                    raise ValueError("short type-1 line")
                c = parse_code(tok[1])
                x, y, z, a, b, cc, d, e, ff, g, h, i = _floats(tok[2:14], 12)
                m = np.array([[a, b, cc, x], [d, e, ff, y], [g, h, i, z], [0, 0, 0, 1]])
                sub = " ".join(raw.split(None, 14)[14:]).strip()
                f.refs.append(Ref(c, m, sub, invert_next, step, ln))
                invert_next = False
            elif kind == "2":
                c = parse_code(tok[1])
                p = _floats(tok[2:8], 6)
                if len(p) < 6:
                    raise ValueError("short line")
                f.lines.append((p[0:3], p[3:6]))
                f.line_colour.append(c)
            elif kind in ("3", "4"):
                n = int(kind)
                c = parse_code(tok[1])
                p = _floats(tok[2:2 + 3 * n], 3 * n)
                if len(p) < 3 * n:
                    raise ValueError("short polygon")
                v = [p[0:3], p[3:6], p[6:9]] + ([p[9:12]] if n == 4 else [])
                cert = f.certified and clip
                if winding_cw:
                    v = v[::-1]
                polys = [(v[0], v[1], v[2])] if n == 3 else [(v[0], v[1], v[2]), (v[0], v[2], v[3])]
                for t in polys:
                    f.tris.append(t)
                    f.tri_colour.append(c)
                    f.tri_cert.append(cert)
            elif kind == "5":
                continue           # optional (conditional) lines: not drawn
            else:
                f.bad_lines += 1
        except (ValueError, IndexError):
            f.bad_lines += 1
    f.steps = last_step + 1
    return f


def split_mpd(text):
    """Split an MPD document into [(sub-file name, text)], in file order.

    Text before the first ``0 FILE`` (or a document with none) is one unnamed file.
    ``0 NOFILE`` ends a sub-file; text after it up to the next ``0 FILE`` is dropped.
    """
    files, name, buf, dropped = [], None, [], False
    for raw in text.splitlines():
        tok = raw.split(None, 2)
        if len(tok) >= 2 and tok[0] == "0" and tok[1].upper() == "FILE":
            if buf and (name is not None or any(s.strip() for s in buf)):
                files.append((name or "", "\n".join(buf)))
            name, buf, dropped = (tok[2].strip() if len(tok) > 2 else ""), [], False
            continue
        if len(tok) >= 2 and tok[0] == "0" and tok[1].upper() == "NOFILE":
            files.append((name or "", "\n".join(buf)))
            name, buf, dropped = None, [], True
            continue
        if not dropped:
            buf.append(raw)
    if buf and (name is not None or any(s.strip() for s in buf)):
        files.append((name or "", "\n".join(buf)))
    return files
