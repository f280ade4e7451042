"""Do two placed LEGO parts interpenetrate?  Solid voxels of the LDraw library's part meshes.

A part's *solid* is the set of points of a grid (``STEP`` LDU) that are inside its mesh — by a majority of
nine ray-parity votes (open3d's ``RaycastingScene.compute_occupancy``) *and* behind the nearest face by
its BFC-outward normal (LDraw's surface meshes have small gaps, an open cable socket makes parity lie;
the two tests fail in different places) — and deeper than ``DEPTH`` LDU below the surface.  Two parts interpenetrate when a
solid point of one falls in the other's solid: then they overlap by more than ``2 * DEPTH`` LDU somewhere.
Faces that merely touch (a beam flat on a housing, a pin in its hole) do not count.

Solids are cached per part in memory and on disk (``$WALDO_LDRAW_CACHE`` or ``~/.cache/waldo/ldraw``,
``.npz``, keyed by the part file's path, size and modification time).
"""
from __future__ import annotations

import hashlib
import os
from dataclasses import dataclass
from pathlib import Path

import numpy as np

STEP = 2.0          # LDU between grid points
DEPTH = 0.75        # LDU: a solid point is at least this far inside the surface
VOTES = 9           # rays cast per grid point; the majority says inside or out


@dataclass
class Solid:
    lo: np.ndarray          # grid origin (LDU, part frame)
    occ: np.ndarray         # bool (nx, ny, nz): the solid
    points: np.ndarray      # (N, 3) a sample of solid points (every other grid point), part frame

    def contains(self, p: np.ndarray) -> np.ndarray:
        """Which of the points ``p`` (N,3, part frame) are in the solid."""
        idx = np.floor((p - self.lo) / STEP + 0.5).astype(np.int64)
        ok = np.all((idx >= 0) & (idx < np.array(self.occ.shape)), axis=1)
        out = np.zeros(len(p), bool)
        out[ok] = self.occ[idx[ok, 0], idx[ok, 1], idx[ok, 2]]
        return out


def _cache_dir() -> Path:
    return Path(os.environ.get("WALDO_LDRAW_CACHE") or Path.home() / ".cache" / "waldo" / "ldraw")


def _compute(part) -> Solid:
    import open3d as o3d
    tri = np.asarray(part.triangles, np.float32).reshape(-1, 3)
    mesh = o3d.t.geometry.TriangleMesh()
    mesh.vertex.positions = o3d.core.Tensor(tri)
    mesh.triangle.indices = o3d.core.Tensor(np.arange(len(tri), dtype=np.int32).reshape(-1, 3))
    scene = o3d.t.geometry.RaycastingScene()
    scene.add_triangles(mesh)
    lo, hi = np.asarray(part.bbox[0], float), np.asarray(part.bbox[1], float)
    axes = [np.arange(lo[i], hi[i] + STEP, STEP) for i in range(3)]
    g = np.stack(np.meshgrid(*axes, indexing="ij"), -1).reshape(-1, 3).astype(np.float32)
    pts = o3d.core.Tensor(g)
    occ = scene.compute_occupancy(pts, nsamples=VOTES).numpy() > 0.5
    cp = scene.compute_closest_points(pts)
    q, pid = cp["points"].numpy(), cp["primitive_ids"].numpy()
    away = g - q
    occ &= np.einsum("ij,ij->i", away, np.asarray(part.normals)[pid]) < 0      # behind the nearest face
    occ &= np.linalg.norm(away, axis=1) > DEPTH
    occ = occ.reshape([len(a) for a in axes])
    sub = occ.copy()
    sub[1::2] = False
    sub[:, 1::2] = False
    sub[:, :, 1::2] = False
    points = np.argwhere(sub) * STEP + lo
    return Solid(lo, occ, points)


class Solids:
    """Solids of library parts, cached."""

    def __init__(self, lib):
        self.lib = lib
        self._mem = {}

    def _key(self, name):
        path = self.lib.find(name if name.endswith(".dat") else name + ".dat")
        st = os.stat(path)
        h = hashlib.sha1(f"{os.path.abspath(path)}|{st.st_size}|{st.st_mtime_ns}|{STEP}|{DEPTH}|{VOTES}|n".encode()).hexdigest()
        return f"solid-{name}-{h[:16]}.npz"

    def get(self, name: str) -> Solid:
        s = self._mem.get(name)
        if s is not None:
            return s
        f = _cache_dir() / self._key(name)
        try:
            with np.load(f, allow_pickle=False) as z:
                s = Solid(z["lo"], z["occ"], z["points"])
        except (OSError, KeyError, ValueError):
            s = _compute(self.lib.part(name))
            try:
                f.parent.mkdir(parents=True, exist_ok=True)
                tmp = f.with_suffix(f".{os.getpid()}.tmp.npz")
                np.savez_compressed(tmp, lo=s.lo, occ=s.occ, points=s.points)
                os.replace(tmp, f)
            except OSError:
                pass
        self._mem[name] = s
        return s


def _corners(solid: Solid) -> np.ndarray:
    c = getattr(solid, "_corners", None)
    if c is None:
        hi = solid.lo + (np.array(solid.occ.shape) - 1) * STEP
        c = np.array([[x, y, z] for x in (solid.lo[0], hi[0]) for y in (solid.lo[1], hi[1])
                      for z in (solid.lo[2], hi[2])])
        solid._corners = c
    return c


def _rigid_inverse(T: np.ndarray) -> np.ndarray:
    out = np.eye(4)
    out[:3, :3] = T[:3, :3].T
    out[:3, 3] = -T[:3, :3].T @ T[:3, 3]
    return out


def _inside_count(S: Solid, Ts, O: Solid, To) -> int:
    M = _rigid_inverse(To) @ Ts
    p = S.points @ M[:3, :3].T + M[:3, 3]
    return int(O.contains(p).sum())


def overlap(solids: Solids, part_a, T_a, part_b, T_b) -> int:
    """How many sample points of either part lie inside the other (0: they do not interpenetrate)."""
    A, B = solids.get(part_a), solids.get(part_b)
    return _inside_count(A, T_a, B, T_b) + _inside_count(B, T_b, A, T_a)


def collisions(solids: Solids, pieces, poses, pairs) -> list:
    """``[(i, j, n)]`` for the ``pairs`` of piece indices whose parts interpenetrate at ``poses`` (4x4 each).

    Pairs whose world boxes do not meet are passed over first, all at once.
    """
    if not pairs:
        return []
    used = sorted({i for p in pairs for i in p})
    boxes = np.zeros((len(pieces), 2, 3))
    for i in used:
        w = _corners(solids.get(pieces[i].part)) @ poses[i][:3, :3].T + poses[i][:3, 3]
        boxes[i] = w.min(0), w.max(0)
    P = np.asarray(pairs)
    lo = np.maximum(boxes[P[:, 0], 0], boxes[P[:, 1], 0])
    hi = np.minimum(boxes[P[:, 0], 1], boxes[P[:, 1], 1])
    meet = np.all(lo <= hi, axis=1)
    out = []
    for i, j in P[meet]:
        n = overlap(solids, pieces[i].part, poses[i], pieces[j].part, poses[j])
        if n:
            out.append((int(i), int(j), n))
    return out
