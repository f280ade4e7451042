"""What the assistant draws on a camera frame: tags, the ghost, the bones and arrows; the side-by-side view.

Colours (RGB): detected tag outlines green, the ghost the part's own colours tinted amber and blended
over the frame, bones by residual (green within tolerance, amber within 3x, red beyond), the arrows
magenta.  All functions take and return RGB uint8 images; poses are OpenCV camera frames in metres.
"""
from __future__ import annotations

import cv2
import numpy as np

from waldo.render.ldraw.draw import as_placement, hull_points, projected_region, render_placements
from waldo.render.overlay import draw_tags

from .glthread import on_gl

FONT = cv2.FONT_HERSHEY_SIMPLEX
GREEN, AMBER, RED, MAGENTA, WHITE = (40, 220, 60), (255, 184, 0), (235, 50, 40), (255, 0, 255), (255, 255, 255)
KEY = (1.0, 0.0, 1.0)            # the ghost's background (chroma key; supersample 1: no blending at edges)
GHOST_ALPHA = 0.7
GHOST_STILL_PX = 0.25        # the ghost moved less than this on the picture: its last drawing is reused
ARROW_RADIUS_M = 0.10            # the arrow runs on this circle about a motor's joint axis


def tags(rgb, detections):
    """Outline every detected tag (corners in pixels, ArUco order); returns a new image."""
    if not detections:
        return rgb.copy()
    return draw_tags(rgb, {d.id: np.asarray(d.corners, float) for d in detections}, color=(0, 255, 0))


def ghost(rgb, lib, placement, K, label=None, cache=None):
    """Blend the ghost part(s) over ``rgb`` (not modified); returns (image, (x0, y0, mask)): the window
    of the frame it was drawn in and, there, the mask of its pixels (None when it is not in view).

    ``placement``: one placement (part, colour, matrix part -> camera in LDU) or a list of them.
    Only the parts' window is drawn (:func:`render.ldraw.draw.projected_region`).  ``cache``: a
    dict kept between frames; the part is drawn again only when it moved by more than
    :data:`GHOST_STILL_PX` on the picture, else the last drawing is blended onto the new frame.
    """
    h, w = rgb.shape[:2]
    out = rgb.copy()
    got = _ghost_window(lib, placement, K, w, h, cache if cache is not None else {})
    if got is None:
        return out, None
    x0, y0, img, mask = got
    sl = (slice(y0, y0 + img.shape[0]), slice(x0, x0 + img.shape[1]))
    mixed = cv2.addWeighted(img, GHOST_ALPHA, rgb[sl], 1 - GHOST_ALPHA, 0)
    np.copyto(out[sl], mixed, where=mask[..., None])
    pts = cv2.findNonZero(mask.view(np.uint8))
    if label and pts is not None:
        x, y, bw, _bh = cv2.boundingRect(pts)
        text(out, label, (x0 + x + bw - 1 + 24, y0 + y + 12), AMBER)
    return out, (x0, y0, mask)


def _ghost_window(lib, placement, K, w, h, cache):
    """(x0, y0, RGB window, its boolean mask) of the ghost drawn alone, or None; see :func:`ghost`."""
    pls = [as_placement(p) for p in (placement if isinstance(placement, list) else [placement])]
    uv = np.concatenate([project(K, hull_points(lib, p.part) @ np.asarray(p.matrix, float)[:3, :3].T
                                 + np.asarray(p.matrix, float)[:3, 3]) for p in pls])   # camera LDU: same pixels
    key = (tuple((p.part, p.colour) for p in pls), w, h, np.asarray(K, float).tobytes())
    old = cache.get("last")
    if old is not None and old[0] == key and old[1].shape == uv.shape \
            and float(np.abs(old[1] - uv).max()) <= GHOST_STILL_PX:
        return old[2]
    region = projected_region(lib, pls, K, np.eye(4), w, h)
    got = None
    if region is not None:
        img = on_gl(render_placements, lib, pls, K, np.eye(4), w, h, highlight=range(len(pls)), background=KEY,
                    supersample=1, edges=True, region=region)
        key_rgb = tuple(int(round(v * 255)) for v in KEY)
        mask = cv2.inRange(img, key_rgb, key_rgb) == 0          # exact key: no supersampling, no blended edges
        got = (region[0], region[1], img, mask) if mask.any() else None
    cache["last"] = (key, uv, got)
    cache["drawn"] = cache.get("drawn", 0) + 1
    return got


def text(img, s, org, color=WHITE, scale=0.5):
    x, y = int(org[0]), int(org[1])
    (tw, th), _b = cv2.getTextSize(s, FONT, scale, 1)
    x = max(2, min(x, img.shape[1] - tw - 4))
    y = max(th + 4, min(y, img.shape[0] - 4))
    cv2.rectangle(img, (x - 3, y - th - 4), (x + tw + 3, y + 4), (30, 30, 36), -1)
    cv2.putText(img, s, (x, y), FONT, scale, color, 1, cv2.LINE_AA)


def banner(img, s, color=WHITE):
    cv2.rectangle(img, (0, 0), (img.shape[1], 26), (30, 30, 36), -1)
    cv2.putText(img, s[:90], (8, 18), FONT, 0.5, color, 1, cv2.LINE_AA)


def tick(img, s):
    """A green tick and ``s`` at the bottom left: the step verifies."""
    h = img.shape[0]
    pts = np.array([[20, h - 40], [34, h - 24], [62, h - 62]], np.int32)
    cv2.polylines(img, [pts], False, GREEN, 6, cv2.LINE_AA)
    text(img, s, (72, h - 30), GREEN, 0.6)


def project(K, P):
    P = np.atleast_2d(np.asarray(P, float))
    uv = (P @ np.asarray(K, float).T)
    return uv[:, :2] / uv[:, 2:3]


def residual_colour(deg, tol):
    a = abs(deg)
    return GREEN if a <= tol else AMBER if a <= 3 * tol else RED


def bone(img, K, head, tail, colour, name=None):
    """A bone from ``head`` to ``tail`` (camera frame, m): a thick line with a dot at the head."""
    if head[2] <= 1e-3 or tail[2] <= 1e-3:
        return
    (u0, v0), (u1, v1) = project(K, [head, tail])
    p0, p1 = (int(round(u0 * 4)), int(round(v0 * 4))), (int(round(u1 * 4)), int(round(v1 * 4)))
    cv2.line(img, p0, p1, colour, 3, cv2.LINE_AA, shift=2)
    cv2.circle(img, p0, 4 * 4, colour, 2, cv2.LINE_AA, shift=2)
    if name:
        text(img, name, ((u0 + u1) / 2 + 8, (v0 + v1) / 2), colour, 0.4)


def arc_points(T_cam_parent, T_plan, T_meas, axis, pivot, radius=ARROW_RADIUS_M, n=24):
    """Camera-frame points of the arrow of one motor: where the tip of its ``radius`` z-arm is now (start)
    and where it is in the rest pose (end), on the circle about the joint axis."""
    axis, pivot = np.asarray(axis, float), np.asarray(pivot, float)
    z = np.array([0.0, 0, 1]) - axis * axis[2]
    if np.linalg.norm(z) < 1e-6:
        z = np.array([0.0, 1, 0]) - axis * axis[1]
    arm = pivot + radius * z / np.linalg.norm(z)          # brick frame: the z-arm tip
    now = (T_meas @ np.r_[arm, 1])[:3]                    # parent frame
    rest = (T_plan @ np.r_[arm, 1])[:3]
    c = (T_plan @ np.r_[pivot, 1])[:3]
    a = T_plan[:3, :3] @ axis
    u, v = now - c - a * (a @ (now - c)), rest - c - a * (a @ (rest - c))
    ang = np.arctan2(a @ np.cross(u, v), u @ v)
    t = np.linspace(0, 1, n)[:, None] * ang                  # Rodrigues' rotation of u about a, u ⟂ a
    P = c + u * np.cos(t) + np.cross(a, u) * np.sin(t)
    return P @ T_cam_parent[:3, :3].T + T_cam_parent[:3, 3], float(np.degrees(ang))


def arrow(img, K, P, label):
    """Draw the arc ``P`` (camera frame, m) with an arrowhead at its end and ``label`` beside it."""
    if np.any(P[:, 2] <= 1e-3):
        return
    uv = project(K, P)
    text(img, label, uv[len(uv) // 2] + np.array([10, -10]), WHITE)     # first: the arrow stays on top
    cv2.polylines(img, [np.round(uv * 4).astype(np.int32)], False, MAGENTA, 2, cv2.LINE_AA, shift=2)
    end, before = uv[-1], uv[max(0, len(uv) - 4)]
    d = end - before
    if np.linalg.norm(d) > 1e-6:
        d = d / np.linalg.norm(d)
        n = np.array([-d[1], d[0]])
        tri = np.array([end, end - 10 * d + 5 * n, end - 10 * d - 5 * n])
        cv2.fillConvexPoly(img, np.round(tri * 4).astype(np.int32), MAGENTA, cv2.LINE_AA, shift=2)


def side_by_side(picture, readings, title, lines=()):
    """The no-camera view: ``picture`` (the booklet's view of the prop, RGB) beside the readings panel."""
    h, w = picture.shape[:2]
    panel = np.full((h, 320, 3), 36, np.uint8)
    cv2.putText(panel, title[:36], (12, 28), FONT, 0.6, WHITE, 1, cv2.LINE_AA)
    y = 60
    for r in readings:
        v = r["value"]
        cv2.putText(panel, f"{r['id']} ({r.get('port', '')})", (12, y), FONT, 0.5, WHITE, 1, cv2.LINE_AA)
        cv2.putText(panel, "-" if v is None else f"{v:7.1f} {r['unit']}", (180, y), FONT, 0.5, AMBER, 1,
                    cv2.LINE_AA)
        cv2.rectangle(panel, (12, y + 6), (300, y + 14), (70, 70, 80), -1)
        if v is not None:
            f = float(np.clip((v - r["lo"]) / (r["hi"] - r["lo"]), 0, 1))
            z = float(np.clip((0 - r["lo"]) / (r["hi"] - r["lo"]), 0, 1))
            x0, x1 = sorted((12 + 288 * z, 12 + 288 * f))
            cv2.rectangle(panel, (int(x0), y + 6), (int(max(x1, x0 + 2)), y + 14), AMBER, -1)
        y += 40
    for s in lines:
        cv2.putText(panel, s[:40], (12, y), FONT, 0.45, (200, 200, 200), 1, cv2.LINE_AA)
        y += 22
    return np.hstack([picture, panel])
