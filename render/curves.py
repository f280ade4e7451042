"""The pose-distance curve, like Fig. 10 of Lamberti et al. 2018: D (%) against time (s).

The horizontal dashed line is the audio-notice threshold (10 % in the paper);
the area under the curve up to T is shaded, the amount of work W of eq. (10)
being that area divided by T.  Drawn with OpenCV (no display, no matplotlib).
"""
from __future__ import annotations

import math

import cv2
import numpy as np

from waldo.mapping.outfile import install_file, temporary_name

CURVE_BGR = (180, 119, 31)        # blue
THRESHOLD_BGR = (40, 40, 214)     # red, dashed
AREA_BGR = (245, 228, 208)        # light blue
AXIS_BGR = (60, 60, 60)
GRID_BGR = (232, 232, 232)
_FONT = cv2.FONT_HERSHEY_SIMPLEX
_MARGIN = (72, 24, 44, 56)        # left, right, top, bottom (pixels)


def nice_step(span, ticks=6):
    """A round tick step (1, 2 or 5 × 10^k) giving about ``ticks`` ticks over ``span``."""
    if not span > 0:
        return 1.0
    raw = span / ticks
    mag = 10 ** math.floor(math.log10(raw))
    return next(m * mag for m in (1, 2, 5, 10) if m * mag >= raw)


def _dashed(img, y, x0, x1, colour, dash=10, gap=7):
    x = x0
    while x < x1:
        cv2.line(img, (x, y), (min(x + dash, x1), y), colour, 2, cv2.LINE_8)
        x += dash + gap


def draw_pose_distance(times_s, d_percent, path=None, threshold_percent=10.0, T=None, title=None,
                       size=(800, 450)):
    """Draw the curve; returns the BGR ``uint8`` image and writes it to ``path`` (PNG) if given.

    Parameters
    ----------
    times_s, d_percent : array_like
        The samples: seconds (t = 0 at the left edge) and D in percent.
    threshold_percent : float or None
        Height of the dashed notice line (None: no line).
    T : float, optional
        Shade the area under the curve over [0, T] seconds (the integral of eq. 10).
    title : str, optional
    size : (width, height) in pixels

    Raises
    ------
    OSError
        ``path`` cannot be written (an existing file is first kept as ``.bak``).
    """
    t = np.asarray(times_s, dtype=float).ravel()
    d = np.asarray(d_percent, dtype=float).ravel()
    if t.size == 0 or t.size != d.size:
        raise ValueError("the curve needs as many times as distances, at least one")
    w, h = size
    left, right, top, bottom = _MARGIN
    x_min = min(0.0, float(t.min()))
    x_max = float(t.max()) if t.max() > x_min else x_min + 1.0
    y_max = max(100.0, float(d.max()), float(threshold_percent or 0))
    y_step = nice_step(y_max, 5)
    y_max = math.ceil(y_max / y_step - 1e-9) * y_step
    x_step = nice_step(x_max - x_min, 8)
    x_min = math.floor(x_min / x_step + 1e-9) * x_step
    x_max = math.ceil(x_max / x_step - 1e-9) * x_step
    pw, ph = w - left - right, h - top - bottom

    def px(tt, dd):
        return (np.round(left + (np.asarray(tt) - x_min) / (x_max - x_min) * pw).astype(int),
                np.round(top + ph - np.asarray(dd) / y_max * ph).astype(int))

    img = np.full((h, w, 3), 255, np.uint8)
    for k in range(int(round(y_max / y_step)) + 1):
        _, y = px(0, k * y_step)
        cv2.line(img, (left, int(y)), (left + pw, int(y)), GRID_BGR, 1)
        cv2.putText(img, f"{k * y_step:g}", (left - 44, int(y) + 5), _FONT, 0.45, AXIS_BGR, 1, cv2.LINE_AA)
    for k in range(int(round((x_max - x_min) / x_step)) + 1):
        x, _ = px(x_min + k * x_step, 0)
        cv2.line(img, (int(x), top + ph), (int(x), top + ph + 5), AXIS_BGR, 1)
        label = f"{x_min + k * x_step:g}"
        cv2.putText(img, label, (int(x) - 4 * len(label), top + ph + 22), _FONT, 0.45, AXIS_BGR, 1, cv2.LINE_AA)
    xs, ys = px(t, d)
    if T is not None and T > 0:
        grid = np.concatenate([[0.0], t[(t > 0) & (t < T)], [float(T)]])
        ax, ay = px(grid, np.interp(grid, t, d))
        poly = np.concatenate([np.stack([ax, ay], 1), [[ax[-1], top + ph], [ax[0], top + ph]]]).astype(np.int32)
        cv2.fillPoly(img, [poly], AREA_BGR)
    cv2.rectangle(img, (left, top), (left + pw, top + ph), AXIS_BGR, 1)
    if threshold_percent is not None:
        _, yt = px(0, threshold_percent)
        _dashed(img, int(yt), left + 1, left + pw - 1, THRESHOLD_BGR)
        cv2.putText(img, f"{threshold_percent:g} % notice", (left + 8, int(yt) - 6), _FONT, 0.42,
                    THRESHOLD_BGR, 1, cv2.LINE_AA)
    pts = np.stack([xs, ys], 1).astype(np.int32)
    if len(pts) == 1:
        cv2.circle(img, tuple(int(v) for v in pts[0]), 4, CURVE_BGR, -1, cv2.LINE_AA)
    else:
        cv2.polylines(img, [pts], False, CURVE_BGR, 2, cv2.LINE_AA)
    cv2.putText(img, "time (s)", (left + pw // 2 - 30, h - 12), _FONT, 0.5, AXIS_BGR, 1, cv2.LINE_AA)
    cv2.putText(img, "D (%)", (8, top - 14), _FONT, 0.5, AXIS_BGR, 1, cv2.LINE_AA)
    if title:
        cv2.putText(img, title, (left + 60, top - 14), _FONT, 0.55, (20, 20, 20), 1, cv2.LINE_AA)
    if path is not None:
        tmp = temporary_name(path)
        try:
            if not cv2.imwrite(str(tmp), img):
                raise OSError(f"the PNG writer failed for {path}")
            install_file(tmp, path)           # the same curve as the one there: left alone, no backup
        finally:
            tmp.unlink(missing_ok=True)
    return img
