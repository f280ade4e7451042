"""Drawing placed LDraw parts offscreen with the project's rasteriser (:mod:`render.gl`).

A placement is ``(part name, colour code, 4x4 matrix part -> world in LDU)`` or a
:class:`.library.Placement`.  The camera: ``K`` (3x3 pixels, OpenCV: pixel centres at
integer coordinates) and ``T_cam_world`` (4x4, world LDU -> camera LDU, OpenCV axes:
x right, y down, z forward).  Internally camera space is scaled to metres
(:data:`M_PER_LDU`) because the rasteriser's clip planes are in metres (0.05..20 m,
i.e. 125..50 000 LDU from the camera).

Each part is uploaded once per (library, part, colour, style) and reused by every later
picture of the same size, so a booklet's pictures cost only the draw calls.
"""
from __future__ import annotations

import dataclasses

import moderngl
import numpy as np
from scipy.spatial import ConvexHull, QhullError

from ..gl import Rasteriser
from .library import Placement

M_PER_LDU = 0.0004               # 1 LDU = 0.4 mm
NEAR_LDU = 0.05 / M_PER_LDU      # the rasteriser's near clipping plane (0.05 m), in LDU
HIGHLIGHT = (1.0, 0.78, 0.0)     # new parts are tinted towards this
HIGHLIGHT_MIX = 0.35
FADE_MIX = 0.7                   # faded parts: this much of the background colour
LIGHT = (0.3, 0.5, 1.0)
AMBIENT = 0.45

_RASTERS = {}                    # (w, h, ss) -> _Raster


class _Raster:
    def __init__(self, w, h, ss):
        self.gl = Rasteriser(w, h, ss)
        self.meshes = {}           # (library folder, part, colour, style, background) -> [Drawable]

    def drawables(self, lib, part, colour, style, background, edges=True):
        """The GPU meshes of a part in a colour and style: its BFC-certified triangles (drawn with
        back faces culled), the others (drawn two-sided) and, with ``edges``, its edge lines;
        uploaded on first use."""
        key = (str(lib.root), part, int(colour), style, tuple(background) if style == "fade" else None)
        ds = self._surfaces(lib, key)
        if edges:
            ds = ds + self._edges(lib, key)
        return ds

    def _edges(self, lib, key):
        ek = key + ("edges",)
        ds = self.meshes.get(ek)
        if ds is None:
            _root, part, colour, style, background = key
            p = lib.part(part)
            m = len(p.edges)
            ds = []
            if m:
                rgb = _styled(edge_rgb(lib, p, colour), style, background)
                d = self.gl.add_mesh(p.edges.reshape(-1, 3), np.tile([0.0, -1.0, 0.0], (2 * m, 1)),
                                     np.arange(2 * m).reshape(m, 2), np.repeat(rgb, 2, axis=0), obj_id=0,
                                     flat=True)
                self.gl.items.remove(d)
                d.mode = moderngl.LINES
                ds.append(d)
            self.meshes[ek] = ds
        return ds

    def _surfaces(self, lib, key):
        ds = self.meshes.get(key)
        if ds is None:
            _root, part, colour, style, background = key
            p = lib.part(part)
            rgb = _styled(part_rgb(lib, p, colour), style, background)
            ds = []
            for sel, cull in ((p.certified, True), (~p.certified, False)):
                n = int(sel.sum())
                if n == 0:
                    continue
                d = self.gl.add_mesh(p.triangles[sel].reshape(-1, 3), np.repeat(p.normals[sel], 3, axis=0),
                                     np.arange(3 * n).reshape(n, 3), np.repeat(rgb[sel], 3, axis=0), obj_id=0,
                                     flat=True)
                self.gl.items.remove(d)
                d.cull = cull
                ds.append(d)
            self.meshes[key] = ds
        return ds


def _styled(rgb, style, background):
    if style == "highlight":
        return (1 - HIGHLIGHT_MIX) * rgb + HIGHLIGHT_MIX * np.asarray(HIGHLIGHT)
    if style == "fade":
        return (1 - FADE_MIX) * rgb + FADE_MIX * np.asarray(background, float)
    return rgb


def _raster(w, h, ss):
    key = (int(w), int(h), int(ss))
    r = _RASTERS.get(key)
    if r is None:
        r = _RASTERS[key] = _Raster(*key)
    return r


def release():
    """Free every cached GPU mesh and framebuffer (the next picture uploads again)."""
    for r in _RASTERS.values():
        r.gl.items = [d for ds in r.meshes.values() for d in ds]
        r.gl.release()
    _RASTERS.clear()


def part_rgb(lib, part, colour):
    """Per-triangle RGB (N,3) of a :class:`.library.Part` placed in ``colour``."""
    return _codes_rgb(lib, part.colours, colour)


def edge_rgb(lib, part, colour):
    """Per-edge-line RGB (M,3) of a :class:`.library.Part` placed in ``colour``."""
    return _codes_rgb(lib, part.edge_colours, colour)


def _codes_rgb(lib, codes, colour):
    uniq, inv = np.unique(codes, return_inverse=True)
    table = np.array([lib.rgb(int(c), int(colour)) for c in uniq], float).reshape(-1, 3)
    return table[inv]


def as_placement(p):
    """A placement tuple ``(name, colour, matrix)`` or :class:`Placement` -> :class:`Placement`."""
    if isinstance(p, Placement):
        return p
    name, colour, M = p[0], p[1], p[2]
    return Placement(str(name), int(colour), np.asarray(M, float))


def _scaled(T_cam_world):
    S = np.diag([M_PER_LDU, M_PER_LDU, M_PER_LDU, 1.0])
    return S @ np.asarray(T_cam_world, float)


def _items(r, lib, placements, highlight, fade, background, edges=False):
    hi, fa = set(highlight), set(fade)
    items = []
    for i, p in enumerate(placements):
        p = as_placement(p)
        style = "highlight" if i in hi else "fade" if i in fa else "normal"
        M = np.asarray(p.matrix, float)
        items += [dataclasses.replace(d, obj_id=i, T_world_obj=M)
                  for d in r.drawables(lib, p.part, p.colour, style, background, edges)]
    return items


def render_placements(lib, placements, K, T_cam_world, width, height, highlight=(), fade=(),
                      background=(1.0, 1.0, 1.0), supersample=2, edges=True, region=None):
    """Draw placed parts -> RGB (height, width, 3) uint8.

    ``highlight``/``fade``: indices into ``placements`` drawn tinted (new parts) or washed
    towards the background (earlier parts).  ``background``: RGB 0..1.  ``edges``: draw the
    parts' LDraw edge lines (type 2) in their edge colours, as building instructions do.
    ``region``: ``(x0, y0, x1, y1)`` pixels of the (width, height) picture: only that window is
    drawn and returned ((y1 - y0, x1 - x0, 3); the same pixels as the whole picture's there), so
    a small part on a large frame costs its own window, not the frame (:func:`projected_region`).
    """
    r = _raster(width, height, supersample)
    r.gl.items = _items(r, lib, placements, highlight, fade, background, edges)
    try:
        rgb, _ = r.gl.render(_scaled(T_cam_world), np.asarray(K, float), LIGHT, AMBIENT,
                             background=tuple(background), passes=("color",), region=region)
    finally:
        r.gl.items = []
    return rgb


def render_ids(lib, placements, K, T_cam_world, width, height):
    """Per pixel, the index of the visible placement (int32, -1 = none) and its camera depth z (LDU, 0 = none)."""
    r = _raster(width, height, 1)
    r.gl.items = _items(r, lib, placements, (), (), (1, 1, 1))
    try:
        _, data = r.gl.render(_scaled(T_cam_world), np.asarray(K, float), passes=("data",))
    finally:
        r.gl.items = []
    ids = np.where(data[..., 0] > 0, np.rint(data[..., 1]), -1).astype(np.int32)
    return ids, data[..., 0] / M_PER_LDU


def placement_mask(lib, placements, index, K, T_cam_world, width, height, occluded=True):
    """Boolean (height, width) mask of the pixels of ``placements[index]``.

    ``occluded``: only where it is visible in front of the other placements; False: its
    whole silhouette as if alone.
    """
    if occluded:
        ids, _ = render_ids(lib, placements, K, T_cam_world, width, height)
        return ids == index
    ids, _ = render_ids(lib, [placements[index]], K, T_cam_world, width, height)
    return ids == 0


def projected_bbox(lib, placement, K, T_cam_world):
    """Pixel bounding box ``(u0, v0, u1, v1)`` (float) of a placement's vertices in front of the
    camera (z > 0), unclipped to the image; None when none is in front."""
    p = as_placement(placement)
    part = lib.part(p.part)
    v = part.triangles.reshape(-1, 3).astype(float)
    if not len(v):
        return None
    T = np.asarray(T_cam_world, float) @ np.asarray(p.matrix, float)
    c = v @ T[:3, :3].T + T[:3, 3]
    c = c[c[:, 2] > 1e-6]
    if not len(c):
        return None
    K = np.asarray(K, float)
    u = K[0, 0] * c[:, 0] / c[:, 2] + K[0, 2]
    w = K[1, 1] * c[:, 1] / c[:, 2] + K[1, 2]
    return float(u.min()), float(w.min()), float(u.max()), float(w.max())


def projected_region(lib, placements, K, T_cam_world, width, height, pad=2):
    """Integer window ``(x0, y0, x1, y1)`` (x1, y1 exclusive) of the picture that holds every
    placement's convex hull projected (grown by ``pad`` pixels for edge lines and rounding),
    clipped to the picture; None when nothing is in it.  A placement reaching behind the
    near plane (its projection unbounded) gives the whole picture."""
    K, T = np.asarray(K, float), np.asarray(T_cam_world, float)
    boxes = []
    for p in placements:
        p = as_placement(p)
        M = T @ np.asarray(p.matrix, float)
        c = hull_points(lib, p.part) @ M[:3, :3].T + M[:3, 3]
        if np.any(c[:, 2] <= NEAR_LDU):
            if np.all(c[:, 2] <= 0):
                continue
            return 0, 0, int(width), int(height)
        u = K[0, 0] * c[:, 0] / c[:, 2] + K[0, 2]
        v = K[1, 1] * c[:, 1] / c[:, 2] + K[1, 2]
        boxes.append((u.min(), v.min(), u.max(), v.max()))
    if not boxes:
        return None
    b = np.array(boxes)
    x0, y0 = max(0, int(np.floor(b[:, 0].min())) - pad), max(0, int(np.floor(b[:, 1].min())) - pad)
    x1 = min(int(width), int(np.ceil(b[:, 2].max())) + pad + 1)
    y1 = min(int(height), int(np.ceil(b[:, 3].max())) + pad + 1)
    return (x0, y0, x1, y1) if x1 > x0 and y1 > y0 else None


_HULLS = {}


def hull_points(lib, name):
    """The vertices of a part's convex hull (K,3 LDU, cached): every extreme of any projection is one."""
    key = (str(lib.root), name)
    h = _HULLS.get(key)
    if h is None:
        v = lib.part(name).triangles.reshape(-1, 3).astype(float)
        try:
            h = v[ConvexHull(v).vertices] if len(v) >= 4 else v
        except QhullError:             # flat or degenerate: all its points
            h = v
        _HULLS[key] = h
    return h


def look_at(eye, target, up=(0.0, -1.0, 0.0)):
    """T_cam_world (4x4) of an OpenCV camera at ``eye`` looking at ``target`` (LDU; LDraw's up is -y)."""
    eye, target, up = (np.asarray(a, float) for a in (eye, target, up))
    z = target - eye
    z /= np.linalg.norm(z)
    x = np.cross(z, up)
    if np.linalg.norm(x) < 1e-9:
        x = np.cross(z, [1.0, 0, 0])
    x /= np.linalg.norm(x)
    y = np.cross(z, x)
    R = np.stack([x, y, z])
    T = np.eye(4)
    T[:3, :3] = R
    T[:3, 3] = -R @ eye
    return T


def fit_camera(lib, placements, width, height, direction=(1.0, -0.8, -1.2), fov_deg=30.0, margin=1.1):
    """``(K, T_cam_world)`` framing every placement from ``direction`` (world LDU, from the model
    towards the camera): the parts' projected vertices fill the picture but for a border of
    ``margin`` (1.1: a tenth of it), centred.  The camera stands back far enough for a view of
    ``fov_deg`` on the model's bounding sphere, and never nearer than the rasteriser's near plane
    (:data:`NEAR_LDU`) allows."""
    pts = []
    for p in placements:
        p = as_placement(p)
        M = np.asarray(p.matrix, float)
        pts.append(hull_points(lib, p.part) @ M[:3, :3].T + M[:3, 3])
    pts = np.concatenate(pts) if pts else np.zeros((1, 3))
    centre = (pts.min(0) + pts.max(0)) / 2
    radius = max(np.linalg.norm(pts - centre, axis=1).max(), 1.0)
    d = np.asarray(direction, float)
    d /= np.linalg.norm(d)
    dist = max(margin * radius / np.sin(np.radians(fov_deg) / 2), 1.2 * NEAR_LDU + radius)
    T = look_at(centre + dist * d, centre)
    c = pts @ T[:3, :3].T + T[:3, 3]
    x, y = c[:, 0] / c[:, 2], c[:, 1] / c[:, 2]
    span_x, span_y = max(x.max() - x.min(), 1e-9), max(y.max() - y.min(), 1e-9)
    f = min(width / span_x, height / span_y) / margin
    cx = (width - 1) / 2 - f * (x.max() + x.min()) / 2
    cy = (height - 1) / 2 - f * (y.max() + y.min()) / 2
    K = np.array([[f, 0, cx], [0, f, cy], [0, 0, 1.0]])
    return K, T
