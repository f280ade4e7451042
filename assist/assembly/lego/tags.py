"""Tags on the LEGO prop: a Technic panel 5 x 11 (64782) pinned to every link carries one AprilTag.

The panel's big face (220 x 100 LDU, 88 x 40 mm) takes a tag36h11 whose black square is ``TAG_M``
(32 mm) with its white border; it is pinned flat to a beam of the link through the panel's face holes at
(±80, 0, 40) (its part frame) and two beam holes eight apart.  Panels go where :mod:`.clearance` finds
them clear of every other part at rest and over each joint's quarter turn (tried in turn: both sides of
each beam of the link, hanging either way across it, from the beam's first free holes on).

The tag layout (``waldo-tag-layout`` v1, docs/scenes.md) and prop model (``waldo-prop`` v1,
docs/registration.md) written from this are what ``waldo register`` reads.  A link's *brick* id is the
element that turns it (``large2``), the base is ``base``; a brick's frame has the prop's axes
(x right, y back, z up; metres) with its origin on the joint's pivot (the base: the prop origin).
"""
from __future__ import annotations

import numpy as np

from . import parts as P
from .attach import fits, try_attach
from .design import LegoProp, Piece, _T, _frame, _perp

PANEL = "64782"
TAG_M = 0.032
STICKER_LDU = 0.25              # a printed sticker's thickness


def brick_id(prop: LegoProp, link: str) -> str:
    lk = prop.links[link]
    return "base" if lk.element is None else lk.element


VIEW = np.array([0.0, -0.7, 0.7]) / np.hypot(0.7, 0.7)     # towards a camera in front of and above the prop


def _panel_candidates(c):
    """(hole index, side, hang) for a panel on carrier ``c`` (pins at holes i and i + 8), tags that face
    the front and the top first."""
    lo = min(c.lo, -6) if c.link != "base" else c.lo
    holes = [i for i in range(lo, c.hi + 1) if not {i, i + 8} & c.used]
    out = [(i, side, hang) for i in holes for side in (1.0, -1.0) for hang in (1.0, -1.0)]
    return sorted(out, key=lambda x: -(x[1] * c.h) @ VIEW)


def _add_panel(prop: LegoProp, c, i, side, hang, tag_id):
    """Pieces and joins of a panel on carrier ``c`` (beam holes i, i + 8); returns (pieces, joins, T_tag)."""
    h, d = c.h, c.d
    n = side * h                                    # the panel's face normal, away from the beam
    w = hang * _perp(np.cross(h, d), np.cross(h, d))   # across the beam: the panel hangs this way
    # panel frame: x along the beam, y = face normal (its hole axis), z = -w (its holes row at z = +40)
    R = _frame([(1, 0, 0), (0, 1, 0)], [d, n])
    z_axis = R[:, 2]
    if z_axis @ w > 0:                               # flip so that the panel hangs towards w
        R = _frame([(-1, 0, 0), (0, 1, 0)], [d, n])
    row = c.hole(i + 4) + 20.0 * n                   # the panel's layer: 10..30 LDU out from the beam centre
    T = _T(R, row - R @ np.array([0.0, 0.0, 40.0]))
    pieces = [Piece(PANEL, P.WHITE, T, c.link, "", "tag panel")]
    joins = []
    for k in (0, 8):
        centre = c.hole(i + k) + 10.0 * n
        Rp = _frame([(1, 0, 0), (0, 1, 0)], [n, _perp(n, d)])
        pieces.append(Piece("2780", P.BLACK, _T(Rp, centre), c.link, "", "pin"))
        joins.append((len(pieces) - 1, k))
    # the tag: on the panel's outer face (y = +10 in its frame), centred on the face, tag x along the beam
    face_c = T[:3, :3] @ np.array([0.0, 10.0 + STICKER_LDU, 0.0]) + T[:3, 3]
    tx = d
    ty = np.cross(n, tx)
    T_tag = _T(np.column_stack([tx, ty, n]), face_c)
    return pieces, joins, T_tag


def add_tags(prop: LegoProp, carriers: dict, checker=None, first_id=0) -> dict:
    """Pin one tag panel on every link; returns {link: {"id", "T_prop_tag" (4x4, LDU), "block"}}.

    ``carriers``: the builder's {link: [Carrier]}; ``checker(prop, block) -> bool`` as for the blocks.
    """
    out = {}
    tag = first_id
    for link in list(prop.links):
        blk = None
        for c in carriers.get(link, []):
            if c.reserved >= set(range(c.lo, c.hi + 1)):
                continue                 # under the brick: no camera sees it
            for i, side, hang in _panel_candidates(c):
                if not fits(c, {i, i + 8}):
                    continue
                pieces, joins, T_tag = _add_panel(prop, c, i, side, hang, tag)
                bid = brick_id(prop, link)
                blk = try_attach(prop, c, pieces, [k for k, _ in joins], {i, i + 8}, f"tags_{bid}",
                                 f"the tag panel of {bid}", {"tag": tag}, checker)
                if blk is not None:
                    out[link] = {"id": tag, "T_prop_tag": T_tag, "block": blk.id}
                    tag += 1
                    break
            if blk is not None:
                break
        if blk is None:
            prop.notes.append(f"no clear place for a tag panel on {brick_id(prop, link)}: stick its tag by hand")
    return out


def brick_frames(prop: LegoProp) -> dict:
    """{link: T_prop_brick (4x4, metres)}: prop axes, origin on the joint's pivot."""
    out = {}
    for lid, lk in prop.links.items():
        T = np.eye(4)
        if lk.pivot is not None:
            T[:3, 3] = np.asarray(lk.pivot) * P.LDU_M
        out[lid] = T
    return out


def _box_mesh(prop: LegoProp, link, lib, T_brick_prop):
    """Per piece of ``link`` its oriented bounding box (12 triangles), brick frame, metres."""
    V, F = [], []
    for i in prop.link_pieces(link):
        p = prop.pieces[i]
        lo, hi = lib.part(p.part).bbox if lib is not None else (np.full(3, -10.0), np.full(3, 10.0))
        c = np.array([[x, y, z] for x in (lo[0], hi[0]) for y in (lo[1], hi[1]) for z in (lo[2], hi[2])])
        w = (c @ p.T[:3, :3].T + p.T[:3, 3]) * P.LDU_M
        w = w @ T_brick_prop[:3, :3].T + T_brick_prop[:3, 3]
        b = len(V)
        V += w.tolist()
        for f in ((0, 1, 3), (0, 3, 2), (4, 6, 7), (4, 7, 5), (0, 4, 5), (0, 5, 1),
                  (2, 3, 7), (2, 7, 6), (0, 2, 6), (0, 6, 4), (1, 5, 7), (1, 7, 3)):
            F.append([b + f[0], b + f[1], b + f[2]])
    return {"vertices": V, "faces": F}


def layout_document(prop: LegoProp, tags: dict, lib=None) -> dict:
    """The ``waldo-tag-layout`` v1 document of the LEGO prop (metres, brick frames of :func:`brick_frames`)."""
    frames = brick_frames(prop)
    s = TAG_M / 2
    corners = np.array([[-s, s, 0.0], [s, s, 0.0], [s, -s, 0.0], [-s, -s, 0.0]])
    bricks = []
    for lid in prop.links:
        Tb = frames[lid]
        inv = np.linalg.inv(Tb)
        tl = []
        if lid in tags:
            T = tags[lid]["T_prop_tag"].copy()
            T[:3, 3] = T[:3, 3] * P.LDU_M
            Tbt = inv @ T
            tl.append({"id": int(tags[lid]["id"]), "face": "panel", "size": TAG_M, "T_brick_tag": Tbt.tolist(),
                       "corners": (corners @ Tbt[:3, :3].T + Tbt[:3, 3]).tolist()})
        bricks.append({"id": brick_id(prop, lid), "type": "lego link", "tags": tl, "mesh": _box_mesh(prop, lid, lib, inv)})
    return {"format": "waldo-tag-layout", "version": 1, "family": "tag36h11", "bricks": bricks}


def prop_document(prop: LegoProp, name: str) -> dict:
    """The ``waldo-prop`` v1 document: per link its element, parent, joint (brick frame) and rest pose."""
    frames = brick_frames(prop)
    bricks = []
    for lid, lk in prop.links.items():
        d = {"id": brick_id(prop, lid), "element": lk.element,
             "parent": None if lk.parent is None else brick_id(prop, lk.parent)}
        if lk.parent is not None:
            d["T_parent_brick"] = (np.linalg.inv(frames[lk.parent]) @ frames[lid]).tolist()
        if lk.element is not None:
            d["joint"] = {"axis": [float(x) for x in lk.axis], "pivot": [0.0, 0.0, 0.0]}
        bricks.append(d)
    return {"format": "waldo-prop", "version": 1, "name": name, "bricks": bricks}
