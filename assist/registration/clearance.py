"""Which faces of a synthetic prop's bricks look straight at a neighbouring brick.

A tag stuck on such a face is hidden from most views (the medium motor's
underside over the base, the base's top under the medium motor), so the
building instructions of :mod:`assist.registration.synthetic` leave those
faces bare.  Geometry only: rays from a grid on the face along its outward
normal, tested against the boxes of every other brick (slab test).
"""
from __future__ import annotations

import numpy as np

from waldo.render.bricks import brick_type

GRID = (-1.0 / 3.0, 0.0, 1.0 / 3.0)     # ray origins at these fractions of the face's width / height


def _boxes(bt):
    """(lo, hi) corners of each part of a brick type (brick frame, metres)."""
    return [(np.asarray(p.center) - np.asarray(p.size) / 2, np.asarray(p.center) + np.asarray(p.size) / 2)
            for p in bt.parts]


def _hits(origins, direction, T_cam_other, boxes, reach):
    """Per ray, True when it enters one of ``boxes`` (of the brick at ``T_cam_other``) within ``reach`` m."""
    R, t = T_cam_other[:3, :3], T_cam_other[:3, 3]
    o = (origins - t) @ R                    # into the other brick's frame
    d = R.T @ direction
    d = np.where(np.abs(d) < 1e-12, 1e-12, d)
    hit = np.zeros(len(o), bool)
    for lo, hi in boxes:
        t1, t2 = (lo - o) / d, (hi - o) / d
        near = np.minimum(t1, t2).max(axis=1)
        far = np.maximum(t1, t2).min(axis=1)
        hit |= (near <= far) & (far > 0) & (near < reach)
    return hit


def blocked_faces(poses: dict, types: dict, reach: float = 0.08) -> dict:
    """{brick id: set of face names} whose view along the outward normal meets another brick within ``reach`` m.

    ``poses``: brick id -> 4x4 pose (any common frame); ``types``: brick id -> (type name, box size or None).
    A face is blocked when its centre ray or at least a third of its 3x3 grid of rays hits.
    """
    bts = {b: brick_type(t, size=s) if t == "box" else brick_type(t) for b, (t, s) in types.items()}
    out = {}
    for bid, bt in bts.items():
        T = poses[bid]
        out[bid] = set()
        for name, f in bt.faces.items():
            n, up = np.asarray(f.normal, float), np.asarray(f.up, float)
            x = np.cross(up, n)
            local = np.array([np.asarray(f.center) + x * u * f.size[0] + up * v * f.size[1] + n * 1e-4
                              for u in GRID for v in GRID])
            origins = local @ T[:3, :3].T + T[:3, 3]
            hit = np.zeros(len(origins), bool)
            for other, obt in bts.items():
                if other != bid:
                    hit |= _hits(origins, T[:3, :3] @ n, poses[other], _boxes(obt), reach)
            if hit[len(GRID) ** 2 // 2] or hit.sum() * 3 >= len(hit):
                out[bid].add(name)
    return out
