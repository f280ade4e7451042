"""Pictures of a rig map: one panel per configuration, a legend, and a contact sheet for big rigs.

Each panel draws the armature in its rest pose seen from the front, the side or above (Blender's
views: front = armature x to the right, z up, seen from -y), the configuration's bones thick, the
others thin and grey, and beside each of its bones a label (the bone, then each element and what it
drives) placed on free space by :mod:`waldo.render.labels`, so labels touch no bone, no arrow and no
other label.  A curved arrow in the element's colour shows which way turning each motor forward
turns its bone: the arc a point circling the bone's rotation axis sweeps, seen in the view.  The
title is the voice phrase; the cost (the solver's penalty, lower is easier) only with ``explain``.

A rig map with more configurations than fit one page gets numbered pages of ``per_page`` panels and
a contact sheet of all of them (``wolf.png``: every configuration as a thumbnail; ``wolf-p01.png``
...: the labelled panels).  Drawn with OpenCV: no display, no GL.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path

import cv2
import numpy as np
from scipy.spatial.transform import Rotation

from waldo.mapping.elements import default_catalog

from .labels import place_labels

_FONT = cv2.FONT_HERSHEY_SIMPLEX
_BONE = (150, 80, 30)                  # BGR: this configuration's bones (dark blue)
_GREY = (205, 205, 205)
_INK = (40, 40, 40)
_ELEMENT_COLOURS = [(40, 39, 214), (44, 160, 44), (14, 127, 255), (189, 103, 148), (207, 190, 23),
                    (75, 86, 140), (194, 119, 227), (34, 189, 188), (127, 127, 127)]      # BGR
_VIEWS = {"front": (0, 2), "side": (1, 2), "top": (0, 1)}
_VIEW_WORDS = {"front": "front view (x right, z up)", "side": "side view (y right, z up)",
               "top": "top view (x right, y up)"}
ARC_PX = 13                            # radius of a turning arrow on the picture, px
MARGIN = 4                             # text keeps this far from every edge, px


@dataclass
class Text:
    """A text box drawn on a page: ``box`` = (x0, y0, x1, y1) page pixels, x1/y1 exclusive."""
    kind: str                          # "title", "label", "legend", "thumb"
    box: tuple
    lines: list
    panel: int | None = None


@dataclass
class Arrow:
    """A turning arrow: ``points`` (N×2 page px, in the turning direction) for one motor binding."""
    panel: int
    bone: str
    element: str
    axis: str
    sign: int
    points: np.ndarray


@dataclass
class Page:
    """One picture: the image (H×W×3 uint8 BGR) and what was drawn where (page pixels)."""
    image: np.ndarray
    kind: str                          # "panels" or "contact sheet"
    view: str
    configurations: list               # indices into the rig map's configurations
    texts: list = field(default_factory=list)
    arrows: list = field(default_factory=list)
    bones: dict = field(default_factory=dict)     # panel -> {bone: 2×2 page px (head, tail)}
    panels: list = field(default_factory=list)    # panel rectangles (x0, y0, x1, y1)
    left_out: list = field(default_factory=list)  # labels with no free spot
    path: str | None = None


def _auto_view(arm):
    """The view (front, side, top) in which the rest pose spreads widest."""
    p = np.array([v for b in arm.bones for v in (b.head, b.tail)])
    span = p.max(0) - p.min(0)
    return max(_VIEWS, key=lambda v: (span[_VIEWS[v][0]] + 1e-3) * (span[_VIEWS[v][1]] + 1e-3))


def toward_viewer(view):
    """Unit vector from the armature toward the viewer of a view (armature space)."""
    i, j = _VIEWS[view]
    return np.cross(np.eye(3)[i], np.eye(3)[j])


def rest_rotation(bone):
    """A bone's rest orientation in armature space (columns: its x, y, z axes): the smallest rotation
    taking +y to the bone, then its roll about the bone (Blender's ``vec_roll_to_mat3``)."""
    y = np.subtract(bone.tail, bone.head).astype(float)
    y /= np.linalg.norm(y)
    if y[1] < -1 + 1e-9:                                 # pointing down -y: Blender's choice
        base = np.diag([-1.0, -1.0, 1.0])
    else:
        base = Rotation.align_vectors([y], [[0.0, 1.0, 0.0]])[0].as_matrix()
    return Rotation.from_rotvec(bone.roll * y).as_matrix() @ base


class _Fit:
    """Armature space -> pixels of one region (orthographic, aspect kept), showing ``window``
    (lo, hi of the two view coordinates; default: the whole armature)."""

    def __init__(self, arm, view, rect, margin, window=None):
        self.ax = _VIEWS[view]
        x0, y0, x1, y1 = rect
        if window is None:
            window = _extent(arm, view)
        lo, hi = window
        span = np.maximum(hi - lo, 1e-6)
        self.s = min((x1 - x0 - 2 * margin) / span[0], (y1 - y0 - 2 * margin) / span[1])
        self.c3 = (lo + hi) / 2
        self.c2 = np.array([(x0 + x1) / 2, (y0 + y1) / 2])

    def __call__(self, p3):
        p = np.atleast_2d(np.asarray(p3, float))[:, list(self.ax)]
        return np.column_stack([self.c2[0] + self.s * (p[:, 0] - self.c3[0]),
                                self.c2[1] - self.s * (p[:, 1] - self.c3[1])])

    def bones(self, arm, names=None):
        """{bone: 2×2 pixels (head, tail)} for the armature's bones (or ``names``), in one projection."""
        bs = [b for b in arm.bones if names is None or b.name in names]
        q = self(np.array([v for b in bs for v in (b.head, b.tail)]))
        return {b.name: q[2 * k:2 * k + 2] for k, b in enumerate(bs)}


def _extent(arm, view, names=None):
    """(lo, hi) of the view coordinates of the bones (all, or ``names``)."""
    ax = list(_VIEWS[view])
    p = np.array([v for b in arm.bones if names is None or b.name in names for v in (b.head, b.tail)])[:, ax]
    return p.min(0), p.max(0)


ZOOM_BONES = 40          # a rig with more bones than this is shown zoomed on each configuration


def _window(arm, view, bones):
    """The part of the armature a panel shows: all of it, or for a big rig the configuration's bones
    with room around them (a square at least 1/8 of the armature's extent wide)."""
    lo, hi = _extent(arm, view)
    if len(arm.bones) <= ZOOM_BONES:
        return None
    clo, chi = _extent(arm, view, set(bones))
    span = hi - lo
    if np.all(chi - clo > 0.5 * span):
        return None
    half = max(1.6 * float((chi - clo).max()), 0.125 * float(span.max())) / 2
    c = (clo + chi) / 2
    return c - half, c + half


def _ipt(q):
    return int(round(float(q[0]))), int(round(float(q[1])))


def _text_size(lines, scale):
    (w, h), base = cv2.getTextSize("Ag", _FONT, scale, 1)
    lh = h + base + 2
    width = max(cv2.getTextSize(t, _FONT, scale, 1)[0][0] for t in lines) + 6
    return width, lh * len(lines) + 4, lh, h


def _put_lines(img, box, lines, colours, scale, lh, h, bg=(255, 255, 255)):
    x0, y0, x1, y1 = box
    cv2.rectangle(img, (x0, y0), (x1 - 1, y1 - 1), bg, -1)
    for k, (t, c) in enumerate(zip(lines, colours)):
        cv2.putText(img, t, (x0 + 3, y0 + 2 + k * lh + h), _FONT, scale, c, 1, cv2.LINE_AA)


def motor_types(catalog=None):
    """Element types whose family is ``motor`` in the catalog."""
    cat = catalog or default_catalog()
    return {t for t, d in cat["types"].items() if d.get("family") == "motor"}


def turning_arc(bone, axis, sign, fit, view, frac=0.5, radius_px=ARC_PX):
    """The arrow of a motor turning ``bone`` about its own ``axis`` (``sign`` +1/-1), in pixels.

    A point circling the rotation axis (through the bone, ``frac`` of the way from head to tail) at
    ``radius_px`` on the picture, swept in the positive sense about ``sign`` × the axis: the part of
    the circle nearest the viewer, ±(90° + 30°·|axis·toward viewer|), so an edge-on circle still
    reads as the near side's motion.  Returns N×2 pixels, in the turning direction.
    """
    R = rest_rotation(bone)
    n = R[:, "xyz".index(axis)] * (1 if sign >= 0 else -1)
    w = toward_viewer(view)
    u1 = w - (w @ n) * n
    if np.linalg.norm(u1) < 1e-6:                        # axis toward the viewer: start anywhere
        u1 = np.cross(n, np.eye(3)[_VIEWS[view][0]])
    u1 /= np.linalg.norm(u1)
    u2 = np.cross(n, u1)
    c = np.add(bone.head, frac * np.subtract(bone.tail, bone.head))
    r = radius_px / fit.s
    half = math.radians(90 + 30 * abs(float(w @ n)))
    phi = np.linspace(-half, half, 25)
    pts = c + r * (np.cos(phi)[:, None] * u1 + np.sin(phi)[:, None] * u2)
    return fit(pts)


def _draw_arrow(img, pts, colour, thick=2):
    p = [_ipt(q) for q in pts]
    cv2.polylines(img, [np.array(p, np.int32)], False, colour, thick, cv2.LINE_AA)
    tip = np.asarray(pts[-1], float)
    d = tip - np.asarray(pts[-4], float)
    if np.linalg.norm(d) < 1e-6:
        return
    d /= np.linalg.norm(d)
    nrm = np.array([-d[1], d[0]])
    head = np.array([tip + 2 * d, tip - 7 * d + 4 * nrm, tip - 7 * d - 4 * nrm])
    cv2.fillConvexPoly(img, np.round(head).astype(np.int32), colour, cv2.LINE_AA)


def _element_colours(rigmap):
    ids = []
    for e in rigmap.get("elements", []):
        ids += e.get("channels") or [e["id"]]
    for c in rigmap["configurations"]:
        ids += [b["element"] for b in c["bindings"] if b["element"] not in ids]
    return {e: _ELEMENT_COLOURS[k % len(_ELEMENT_COLOURS)] for k, e in enumerate(dict.fromkeys(ids))}


def _element_types(rigmap):
    out = {}
    for e in rigmap.get("elements", []):
        for ch in e.get("channels") or [e["id"]]:
            out[ch] = e.get("type")
    return out


def _cost_words(conf):
    terms = " + ".join(f"{k} {v:.2f}" for k, v in conf.get("terms", {}).items() if abs(v) > 5e-3)
    return f"cost {conf['cost']:.2f} (lower is easier)" + (f" = {terms}" if terms else "")


def _header(page, k, sub, x0, y0, W, lines_scales):
    """Title lines at the panel's top; returns the header's height."""
    y = MARGIN
    for text, scale, colour in lines_scales:
        for part in _wrap(text, W - 2 * MARGIN, scale):
            w, h, lh, th = _text_size([part], scale)
            _put_lines(sub, (MARGIN, y, MARGIN + w, y + h), [part], [colour], scale, lh, th)
            page.texts.append(Text("title", (x0 + MARGIN, y0 + y, x0 + MARGIN + w, y0 + y + h), [part], k))
            y += h
    return y + 4


def _inset(page, k, sub, x0, y0, arm, view, mine, window, mask):
    """A small picture of the whole armature in the panel's lower right corner, the shown part framed."""
    H, W = sub.shape[:2]
    iw, ih = 120, 90
    r = (W - iw - MARGIN, H - ih - MARGIN, W - MARGIN, H - MARGIN)
    cv2.rectangle(sub, r[:2], (r[2] - 1, r[3] - 1), (255, 255, 255), -1)
    cv2.rectangle(sub, r[:2], (r[2] - 1, r[3] - 1), (200, 200, 200), 1)
    fit = _Fit(arm, view, r, 5)
    px = fit.bones(arm)
    cv2.polylines(sub, [np.round(pq).astype(np.int32) for n, pq in px.items() if n not in mine], False, _GREY, 1,
                  cv2.LINE_AA)
    cv2.polylines(sub, [np.round(pq).astype(np.int32) for n, pq in px.items() if n in mine], False, _BONE, 2,
                  cv2.LINE_AA)
    lo, hi = window
    a = fit(_lift(view, [lo, hi]))
    cv2.rectangle(sub, _ipt(a[0]), _ipt(a[1]), (120, 120, 120), 1)
    mask[r[1] - 2:r[3] + 2, r[0] - 2:r[2] + 2] = 1
    page.texts.append(Text("inset", (x0 + r[0], y0 + r[1], x0 + r[2], y0 + r[3]), [], k))


def _lift(view, pts2):
    """View coordinates back to armature space (0 along the viewing direction)."""
    out = np.zeros((len(pts2), 3))
    i, j = _VIEWS[view]
    for n, (u, v) in enumerate(pts2):
        out[n, i], out[n, j] = u, v
    return out


def _panel(page, k, conf, index, arm, view, rect, rigmap, colours, motors, explain):
    """Draw one configuration into ``rect`` of the page; records texts, arrows and bones."""
    img = page.image
    x0, y0, x1, y1 = rect
    cv2.rectangle(img, (x0, y0), (x1 - 1, y1 - 1), (225, 225, 225), 1)
    sub = img[y0:y1, x0:x1]
    H, W = y1 - y0, x1 - x0
    mask = np.zeros((H, W), np.uint8)
    head = [(f'[{index + 1}] say "{conf["phrase"]}"', 0.5, _INK)]
    if explain:
        head.append((_cost_words(conf), 0.36, (90, 90, 90)))
    probe = Page(np.zeros((200, W, 3), np.uint8), "probe", view, [])
    hh = _header(probe, k, probe.image, 0, 0, W, head)
    mine = set(conf["bones"])
    window = _window(arm, view, mine)
    fit = _Fit(arm, view, (0, hh, W, H), 64, window)
    px = fit.bones(arm)
    off = np.array([x0, y0], float)
    page.bones[k] = {n: pq + off for n, pq in px.items()}
    grey = [np.round(pq).astype(np.int32) for n, pq in px.items() if n not in mine]
    cv2.polylines(sub, grey, False, _GREY, 1, cv2.LINE_AA)
    cv2.polylines(mask, grey, False, 1, 5)
    for name in conf["bones"]:
        p, q = px[name]
        cv2.line(sub, _ipt(p), _ipt(q), _BONE, 4, cv2.LINE_AA)
        cv2.circle(sub, _ipt(p), 4, _BONE, -1, cv2.LINE_AA)
        cv2.line(mask, _ipt(p), _ipt(q), 1, 9)
        cv2.circle(mask, _ipt(p), 7, 1, -1)
    by_bone = {}
    for bd in conf["bindings"]:
        by_bone.setdefault(bd["bone"], []).append(bd)
    types = _element_types(rigmap)
    for bone, bds in by_bone.items():
        turns = [bd for bd in bds if bd["channel"] == "rot" and types.get(bd["element"]) in motors]
        for j, bd in enumerate(turns):
            sign = 1 if bd["sign"] * bd.get("scale", 1.0) >= 0 else -1
            pts = turning_arc(arm[bone], bd["axis"], sign, fit, view, frac=(j + 1) / (len(turns) + 1))
            _draw_arrow(sub, pts, colours[bd["element"]])
            cv2.polylines(mask, [np.round(pts).astype(np.int32)], False, 1, 8)
            page.arrows.append(Arrow(k, bone, bd["element"], bd["axis"], sign, pts + (x0, y0)))
    sub[1:hh, 1:W - 1] = 255                                   # bones run under the title: clear it
    mask[:hh, :] = 1
    _header(page, k, sub, x0, y0, W, head)
    if window is not None:
        _inset(page, k, sub, x0, y0, arm, view, mine, window, mask)
    labels, anchors, sizes, metrics = [], [], [], []
    for bone, bds in by_bone.items():
        lines = [bone] + [f"{bd['element']} {bd['channel']} {bd['axis']}" for bd in bds]
        cols = [_INK] + [colours[bd["element"]] for bd in bds]
        w, h, lh, th_ = _text_size(lines, 0.38)
        p, q = px[bone]
        labels.append((bone, lines, cols))
        anchors.append(tuple((p + q) / 2))
        sizes.append((w, h))
        metrics.append((lh, th_))
    boxes = place_labels(mask, anchors, sizes, margin=MARGIN)
    for (bone, lines, cols), a, box, (lh, th_) in zip(labels, anchors, boxes, metrics):
        if box is None:
            page.left_out.append(f"[{index + 1}] {bone}")
            continue
        q = (min(max(a[0], box[0]), box[2] - 1), min(max(a[1], box[1]), box[3] - 1))
        if math.dist(q, a) > 8:
            cv2.line(sub, _ipt(a), _ipt(q), (150, 150, 150), 1, cv2.LINE_AA)
        _put_lines(sub, box, lines, cols, 0.38, lh, th_)
        page.texts.append(Text("label", (x0 + box[0], y0 + box[1], x0 + box[2], y0 + box[3]), lines, k))


def _legend(page, rect, colours, view, explain, arrows=True):
    """The legend strip: what the strokes, dots, arrows and label lines mean (``colours``: the elements
    on the page)."""
    img = page.image
    x0, y0, x1, y1 = rect
    cv2.rectangle(img, (x0, y0), (x1 - 1, y1 - 1), (248, 248, 248), -1)
    scale = 0.4
    _w, _h, lh, th = _text_size(["Ag"], scale)
    items = [("bone", "bones this configuration moves"), ("grey", "other bones"),
             ("dot", "pivot (the bone's head)"),
             ("arrow", "turning the motor forward turns the bone this way, seen in this " + view + " view")]
    items = items if arrows else items[:3]
    x, y = x0 + MARGIN + 2, y0 + 6
    for kind, words in items:
        w, h, lh, th = _text_size([words], scale)
        if x + 34 + w > x1 - MARGIN:
            x, y = x0 + MARGIN + 2, y + h + 4
        gy = y + h // 2
        if kind == "bone":
            cv2.line(img, (x, gy), (x + 26, gy), _BONE, 4, cv2.LINE_AA)
        elif kind == "grey":
            cv2.line(img, (x, gy), (x + 26, gy), (170, 170, 170), 1, cv2.LINE_AA)
        elif kind == "dot":
            cv2.circle(img, (x + 13, gy), 4, _BONE, -1, cv2.LINE_AA)
        else:
            t = np.linspace(math.radians(200), math.radians(-60), 20)
            _draw_arrow(img, np.column_stack([x + 13 + 9 * np.cos(t), gy + 7 * np.sin(t)]), _INK, 2)
        b = (x + 32, y, x + 32 + w, y + h)
        _put_lines(img, b, [words], [_INK], scale, lh, th, bg=(248, 248, 248))
        page.texts.append(Text("legend", b, [words]))
        x = b[2] + 14
    y += h + 4
    rows = ["labels: the bone, then each element and what it drives (rot = rotation, loc = position, "
            "about or along the bone's own x y z); arrows and label lines share the element's colour:"]
    if explain:
        rows.append("cost: how awkward the configuration is to drive (the solver's penalties: node, range, "
                    "annoyance, chain, symmetry, partitions; lower is easier; docs/mapping.md)")
    for words in rows:
        for part in _wrap(words, x1 - x0 - 2 * MARGIN - 6, scale):
            w, h, lh, th = _text_size([part], scale)
            b = (x0 + MARGIN + 2, y, x0 + MARGIN + 2 + w, y + h)
            _put_lines(img, b, [part], [_INK], scale, lh, th, bg=(248, 248, 248))
            page.texts.append(Text("legend", b, [part]))
            y += h + 2
    x = x0 + MARGIN + 2
    for e, c in colours.items():
        w, h, lh, th = _text_size([e], scale)
        if x + w > x1 - MARGIN:
            x, y = x0 + MARGIN + 2, y + h + 2
        b = (x, y, x + w, y + h)
        _put_lines(img, b, [e], [c], scale, lh, th, bg=(248, 248, 248))
        page.texts.append(Text("legend", b, [e]))
        x = b[2] + 10
    return y + h + 4


def _wrap(text, width, scale):
    words, out, cur = text.split(), [], ""
    for wd in words:
        t = (cur + " " + wd).strip()
        if cur and cv2.getTextSize(t, _FONT, scale, 1)[0][0] + 6 > width:
            out.append(cur)
            cur = wd
        else:
            cur = t
    return out + ([cur] if cur else [])


def _legend_height(width, colours, view, explain, arrows):
    probe = Page(np.zeros((400, width, 3), np.uint8), "probe", view, [])
    return _legend(probe, (0, 0, width, 400), colours, view, explain, arrows) + 2


def draw_page(arm, rigmap, indices, view="auto", panel=(480, 460), cols=3, explain=False):
    """One page of labelled panels (the configurations ``indices``) with a legend strip below."""
    view = _auto_view(arm) if view == "auto" else view
    confs = rigmap["configurations"]
    colours = _element_colours(rigmap)
    motors = motor_types()
    n = len(indices)
    cols = max(1, min(n, cols))
    rows = math.ceil(n / cols) or 1
    w, h = panel
    W = max(cols * w, 720)
    types = _element_types(rigmap)
    used = {bd["element"] for i in indices for bd in confs[i]["bindings"]}
    shown = {e: c for e, c in colours.items() if e in used}
    turns = any(bd["channel"] == "rot" and types.get(bd["element"]) in motors
                for i in indices for bd in confs[i]["bindings"])
    lh = _legend_height(W, shown, view, explain, turns)
    page = Page(np.full((rows * h + lh, W, 3), 255, np.uint8), "panels", view, list(indices))
    for k, i in enumerate(indices):
        r0, c0 = divmod(k, cols)
        rect = (c0 * w, r0 * h, (c0 + 1) * w, (r0 + 1) * h)
        page.panels.append(rect)
        _panel(page, k, confs[i], i, arm, view, rect, rigmap, colours, motors, explain)
    _legend(page, (0, rows * h, W, rows * h + lh), shown, view, explain, turns)
    return page


def contact_sheet(arm, rigmap, view="auto", tile=(190, 170), cols=12):
    """Every configuration as a thumbnail: its number and phrase above the armature, its bones thick."""
    view = _auto_view(arm) if view == "auto" else view
    confs = rigmap["configurations"]
    n = len(confs)
    cols = max(1, min(n, cols))
    rows = math.ceil(n / cols)
    w, h = tile
    page = Page(np.full((rows * h, cols * w, 3), 255, np.uint8), "contact sheet", view, list(range(n)))
    scale = 0.36
    for i, c in enumerate(confs):
        r0, c0 = divmod(i, cols)
        x0, y0 = c0 * w, r0 * h
        page.panels.append((x0, y0, x0 + w, y0 + h))
        sub = page.image[y0:y0 + h, x0:x0 + w]
        cv2.rectangle(sub, (0, 0), (w - 1, h - 1), (225, 225, 225), 1)
        text = f"{i + 1} {c['phrase']}"
        while cv2.getTextSize(text, _FONT, scale, 1)[0][0] + 6 > w - 2 * MARGIN and len(text) > 4:
            text = text[:-2].rstrip() + "."
        tw, th, lh, hh = _text_size([text], scale)
        b = (MARGIN, MARGIN, MARGIN + tw, MARGIN + th)
        _put_lines(sub, b, [text], [_INK], scale, lh, hh)
        page.texts.append(Text("thumb", (x0 + b[0], y0 + b[1], x0 + b[2], y0 + b[3]), [text], i))
        fit = _Fit(arm, view, (0, b[3] + 2, w, h), 8)
        mine = set(c["bones"])
        px = fit.bones(arm)
        cv2.polylines(sub, [np.round(pq).astype(np.int32) for n, pq in px.items() if n not in mine], False, _GREY,
                      1, cv2.LINE_AA)
        for name in c["bones"]:
            p, q = px[name]
            cv2.line(sub, _ipt(p), _ipt(q), _BONE, 3, cv2.LINE_AA)
            cv2.circle(sub, _ipt(p), 3, _BONE, -1, cv2.LINE_AA)
    return page


def draw_configurations(arm, rigmap, path=None, view="auto", per_page=6, explain=False, on_page=None):
    """Draw every configuration of a rig map (dict) over an armature.

    Parameters
    ----------
    arm : mapping.armature.Armature
    rigmap : dict
        A ``waldo-rigmap`` document (``mapping.rigmap.rigmap_to_dict``).
    path : str, optional
        PNG file.  Up to ``per_page`` configurations: one picture there.  More: a contact sheet of
        all of them there and the labelled panels on ``<stem>-p01.png``, ``<stem>-p02.png``, ...
        beside it.
    view : {"auto", "front", "side", "top"}
        ``"auto"`` picks the view in which the rest pose spreads widest.
    per_page : int
        Panels per page.
    explain : bool
        Also print each configuration's cost, and say in the legend what it means.
    on_page : callable, optional
        Called with no argument after each page is drawn (a progress bar's ``update``).

    Returns
    -------
    list of Page
        The pictures, the contact sheet (if any) first; each with its ``path`` when written.
    """
    n = len(rigmap["configurations"])
    chunks = [list(range(i, min(n, i + per_page))) for i in range(0, max(n, 1), per_page)]
    pages = []
    for ch in chunks:
        pages.append(draw_page(arm, rigmap, ch, view, explain=explain))
        if on_page:
            on_page()
    if len(pages) > 1:
        pages.insert(0, contact_sheet(arm, rigmap, view))
    if path:
        p = Path(path)
        for k, pg in enumerate(pages):
            pg.path = str(p if k == 0 else p.with_name(f"{p.stem}-p{k:02d}{p.suffix or '.png'}"))
    return pages


def page_count(n_configurations, per_page=6):
    """How many pages of panels :func:`draw_configurations` draws (a contact sheet comes on top when
    there are several)."""
    return max(1, math.ceil(n_configurations / per_page))


def write_page(page, path=None):
    """Write a page as PNG to ``path`` (default: its own ``path``); OSError when it cannot be written."""
    path = str(path or page.path)
    if not cv2.imwrite(path, page.image):
        raise OSError(f"cannot write {path}")


def write_pages(pages):
    """Write each page to its ``path``."""
    for pg in pages:
        write_page(pg)
