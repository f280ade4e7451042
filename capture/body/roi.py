"""The part of a depth frame the body trackers work on: the whole image, or a box around the last person.

A tracked person fills a fraction of the view (a third at 3.5 m); the per-pixel steps of the segmentation
(depth edges, components, the floor test, the distance transform) cost as much for the empty room as for
the person.  :class:`DepthView` hands the trackers the subsampled depth and its back-projection inside a
box (rows and columns of the ``stride`` image) around the last frame's person, grown by
:data:`MARGIN_M` at the person's range, with the principal point moved by the box's corner, so that every
step downstream sees the same pixels at the same camera-frame coordinates as in the whole image.  A person
found touching the box's edge where it is not the image's (moved out of it, or an arm flung out) sends
the frame back to the whole image (:meth:`DepthView.to_full`): the box only ever saves time.
"""
from __future__ import annotations

import numpy as np

MARGIN_M = 0.30      # the box around the last person, at its range (metres): a hand at 9 m/s at 30 frames/s


def _depth_m(depth) -> np.ndarray:
    """Depth in metres, float32, NaN invalid, of uint16 millimetres (0 invalid) or float metres (<= 0, NaN)."""
    d = np.asarray(depth)
    if np.issubdtype(d.dtype, np.integer):            # millimetres, 0 = invalid
        m = d.astype(np.float32)
        np.divide(m, np.float32(1000.0), out=m)
        np.copyto(m, np.float32(np.nan), where=d == 0)
        return m
    m = d.astype(np.float32, copy=True)               # metres, NaN or <= 0 invalid
    m[~(m > 0)] = np.nan
    return m


def depth_at(depth, rows, cols) -> np.ndarray:
    """The full-resolution ``depth`` image at pixels (``rows``, ``cols``): metres as :class:`DepthView`'s
    ``z`` holds them (float32, NaN invalid), so a pixel reads the same inside a box and beyond it."""
    return _depth_m(np.asarray(depth)[rows, cols])


class DepthView:
    """One frame's subsampled depth ``z`` (metres, NaN invalid) and back-projection ``X``, ``Y`` (metres,
    camera frame), inside ``box`` (row and column slices of the stride image; None: all of it).

    Parameters
    ----------
    depth : numpy.ndarray
        The full-resolution depth image (uint16 millimetres or float metres; 0/NaN invalid).
    fx, fy, cx, cy : float
        Its intrinsics (pixels).
    stride : int
        Every ``stride``-th pixel.
    box : tuple of slice or None
        Rows and columns of the stride image to work on.

    Attributes
    ----------
    fx, fy, cx, cy : float
        The whole image's intrinsics (pixels); pixel (i, j) of ``z`` is full-resolution pixel
        (stride·(c0 + j), stride·(r0 + i)).
    r0, c0 : int
        The box's corner in the stride image (0, 0 for the whole image).
    shape : tuple
        The whole stride image's (rows, columns).
    """

    def __init__(self, depth, fx, fy, cx, cy, stride, box=None):
        self.depth, self.stride = np.asarray(depth), int(stride)
        self.fx, self.fy, self.cx, self.cy = float(fx), float(fy), float(cx), float(cy)
        s = self.stride
        self.shape = (len(range(0, self.depth.shape[0], s)), len(range(0, self.depth.shape[1], s)))
        self._set(box)

    def _set(self, box):
        h, w = self.shape
        if box is not None and box[0].start == 0 and box[1].start == 0 and box[0].stop >= h and box[1].stop >= w:
            box = None
        self.box = box
        s = self.stride
        r, c = box if box is not None else (slice(0, h), slice(0, w))
        self.r0, self.c0 = r.start, c.start
        self.z = _depth_m(self.depth[r.start * s:r.stop * s:s, c.start * s:c.stop * s:s])
        # as floor.backproject on the whole image and cut, to the bit (the same float32 operations)
        u = (np.arange(c.start, c.stop, dtype=np.float32) * s - self.cx) / self.fx
        v = (np.arange(r.start, r.stop, dtype=np.float32) * s - self.cy) / self.fy
        self.X, self.Y = self.z * u[None, :], self.z * v[:, None]

    @property
    def cropped(self) -> bool:
        return self.box is not None

    def to_full(self):
        """Work on the whole image from now on (the box is dropped)."""
        if self.box is not None:
            self._set(None)

    def crop(self, image):
        """``image`` (the whole stride image's shape, or None) cut to the box."""
        if image is None or self.box is None:
            return image
        return image[self.box]

    def paste(self, mask):
        """A mask of the box's shape placed in the whole stride image (False outside the box)."""
        if self.box is None:
            return mask
        out = np.zeros(self.shape, bool)
        out[self.box] = mask
        return out

    def touches_edge(self, mask) -> bool:
        """True when ``mask`` (the box's shape) reaches an edge of the box that is not the image's: the person
        may go on beyond it."""
        if self.box is None:
            return False
        (r, c), (h, w) = self.box, self.shape
        return bool((r.start > 0 and mask[0].any()) or (r.stop < h and mask[-1].any()) or
                    (c.start > 0 and mask[:, 0].any()) or (c.stop < w and mask[:, -1].any()))

    def box_around(self, mask, range_m, margin_m=MARGIN_M):
        """The box (whole-image rows and columns of the stride image) around ``mask`` (this view's shape)
        grown by ``margin_m`` metres at ``range_m`` metres (at least 8 pixels), for the next frame; None when the
        mask is empty."""
        rows, cols = np.flatnonzero(mask.any(axis=1)), np.flatnonzero(mask.any(axis=0))
        if not len(rows):
            return None
        pad = max(8, int(np.ceil(margin_m * self.fx / (self.stride * max(float(range_m), 0.3)))))
        h, w = self.shape
        return (slice(max(self.r0 + rows[0] - pad, 0), min(self.r0 + rows[-1] + pad + 1, h)),
                slice(max(self.c0 + cols[0] - pad, 0), min(self.c0 + cols[-1] + pad + 1, w)))
