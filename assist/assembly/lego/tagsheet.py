"""The printable tag sheet: every tag of the prop at true size on an A4 page at 300 dpi (PNG).

Each tag is drawn with its white border and labelled with its id, the brick (link) it goes on and where
(the tag panel pinned to that link); a 50 mm bar lets the user check the printer did not scale the page,
and the line under the title says up to what distance from the camera the tags are big enough
(:func:`capture.tags.size.max_distance_for_tag`).
"""
from __future__ import annotations

import cv2
import numpy as np

from waldo.capture.tags.size import max_distance_for_tag
from waldo.render.tagtex import sticker_image

DPI = 300
A4_MM = (210.0, 297.0)
MARGIN_MM = 15.0


def mm_px(mm: float) -> int:
    return int(round(mm / 25.4 * DPI))


def tag_sheet(tags: list[tuple[int, str]], size_m: float, title: str) -> np.ndarray:
    """Grey uint8 A4 page (300 dpi) with ``tags`` = [(id, label)] whose black squares are ``size_m`` wide."""
    W, H = mm_px(A4_MM[0]), mm_px(A4_MM[1])
    page = np.full((H, W), 255, np.uint8)
    black_px = mm_px(size_m * 1000.0)
    tile = black_px * 10 // 8                       # the one-cell white border on each side
    m = mm_px(MARGIN_MM)
    font = cv2.FONT_HERSHEY_SIMPLEX
    cv2.putText(page, title, (m, m + 40), font, 1.4, 0, 3, cv2.LINE_AA)
    cv2.putText(page, f"tag36h11, black square {size_m * 1000:.1f} mm; big enough up to "
                      f"{max_distance_for_tag(size_m):.2f} m from a Kinect v1. Print at 100 % (no scaling).",
                (m, m + 90), font, 0.8, 0, 2, cv2.LINE_AA)
    bar = mm_px(50.0)
    y = m + 120
    cv2.rectangle(page, (m, y), (m + bar, y + 12), 0, -1)
    cv2.putText(page, "50 mm", (m + bar + 20, y + 14), font, 0.8, 0, 2, cv2.LINE_AA)
    x, y = m, y + 70
    label_h = 90
    for tag_id, label in tags:
        if x + tile > W - m:
            x, y = m, y + tile + label_h + 40
        if y + tile + label_h > H - m:
            raise ValueError("the tags do not fit on one page")
        img = sticker_image(tag_id, cell_px=32)
        img = cv2.resize(img, (tile, tile), interpolation=cv2.INTER_NEAREST)
        page[y:y + tile, x:x + tile] = img
        cv2.rectangle(page, (x, y), (x + tile - 1, y + tile - 1), 160, 1)       # cut line
        cv2.putText(page, f"tag {tag_id}", (x, y + tile + 35), font, 1.0, 0, 2, cv2.LINE_AA)
        cv2.putText(page, label, (x, y + tile + 72), font, 0.7, 0, 2, cv2.LINE_AA)
        x += max(tile, 420) + 60
    return page
