"""The character's armature as Blender-style octahedral bone meshes."""
from __future__ import annotations

from pathlib import Path

import numpy as np

from waldo.mapping.armature import load_armature

BONE_COLOR = (0.55, 0.75, 0.95)


def bone_mesh(head, tail, width_ratio=0.1):
    """Octahedral bone from ``head`` to ``tail`` (metres); (verts, normals, tris, colours), flat faces."""
    h, t = np.asarray(head, float), np.asarray(tail, float)
    axis = t - h
    L = float(np.linalg.norm(axis))
    if L < 1e-9:
        return None
    a = axis / L
    ref = np.array([0, 0, 1.0]) if abs(a[2]) < 0.9 else np.array([1.0, 0, 0])
    u = np.cross(a, ref)
    u /= np.linalg.norm(u)
    w = np.cross(a, u)
    mid = h + 0.1 * axis
    r = width_ratio * L
    ring = [mid + r * u, mid + r * w, mid - r * u, mid - r * w]
    V, N = [], []
    for i in range(4):
        p, q = ring[i], ring[(i + 1) % 4]
        for apex in (h, t):
            tri = [apex, p, q]
            n = np.cross(tri[1] - tri[0], tri[2] - tri[0])
            n = n / (np.linalg.norm(n) + 1e-12)
            V += tri
            N += [n] * 3
    V, N = np.array(V), np.array(N)
    F = np.arange(len(V)).reshape(-1, 3)
    return V, N, F, np.tile(BONE_COLOR, (len(V), 1))


def armature_meshes(spec, base_dir="."):
    """Yield (bone name, mesh, head, tail) for every bone of ``spec['file']`` scaled by ``spec['scale']``.

    Points are in the armature object's frame; the scene places it with ``spec['T']``.
    """
    path = Path(spec["file"])
    if not path.is_absolute():
        path = Path(base_dir) / path
    arm = load_armature(path)
    s = spec["scale"]
    for b in arm.bones:
        head, tail = np.asarray(b.head) * s, np.asarray(b.tail) * s
        m = bone_mesh(head, tail, spec.get("bone_width", 0.1))
        if m is not None:
            yield b.name, m, head.reshape(1, 3), tail.reshape(1, 3)
