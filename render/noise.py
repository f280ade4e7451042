"""Sensor noise: a Kinect v1 (structured light) depth model and a colour model.

Depth (:func:`kinect_v1_depth`), following the error analysis of Khoshelham &
Elberink (Sensors 2012) for the Kinect v1:

* depth comes from a disparity d = f·b / z (pixels, baseline b = 7.5 cm); the
  disparity carries Gaussian noise (σ_d = 1/16 px, which gives σ_z ≈ 1.4 mm at
  1 m and ≈ 3 mm at 1.5 m) and is quantised to 1/8 px, so the depth step grows
  as z² (≈ 2.9 mm at 1 m, 6.5 mm at 1.5 m);
* the device estimates each pixel's disparity by correlating a window of the
  speckle pattern (9 x 9 px; Konolige & Mihelich, "Technical description of
  Kinect calibration"), so neighbouring pixels share most of their window and
  their errors are correlated: the noise is white noise averaged over that
  window (a box filter) and rescaled to σ_d, which correlates two pixels ``l``
  px apart along a row by (w - l) / w.  On a plane 1/z is affine in the pixel
  coordinates, so the window mean of the true disparity is the centre's: the
  window changes the noise, not a plane's shape.  ``correlation_window_px=1``
  gives the independent per-pixel noise of earlier versions, for comparison;
* readings outside the working range (0.4–4.0 m) are invalid;
* the projector shadow: a pixel the IR projector cannot light (a nearer surface
  lies on the projector's ray to it) is invalid; the band is f·b·(1/z_near − 1/z_far)
  pixels wide, to the right of the nearer surface;
* dropout at depth edges (pixels next to a jump, each with probability
  ``edge_dropout``) and at grazing incidence (beyond 75°, growing to 100 % at
  85°), plus sparse random dropout;
* invalid pixels are 0; valid ones are millimetres (uint16).
"""
from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np


@dataclass(frozen=True)
class KinectV1Noise:
    """Parameters of the depth model (units in the names)."""
    baseline_m: float = 0.075
    sigma_disparity_px: float = 1.0 / 16.0
    disparity_step_px: float = 1.0 / 8.0
    min_range_m: float = 0.4
    max_range_m: float = 4.0
    edge_jump_m: float = 0.03
    edge_dropout: float = 0.5
    grazing_start_deg: float = 75.0
    grazing_full_deg: float = 85.0
    random_dropout: float = 0.002
    shadow: bool = True
    correlation_window_px: int = 9      # 1 = independent noise per pixel


INDEPENDENT = KinectV1Noise(correlation_window_px=1)


def disparity_noise(shape, sigma_px, window_px, rng):
    """Disparity errors (pixels): Gaussian, σ = ``sigma_px`` per pixel, correlated over a ``window_px`` box.

    Parameters
    ----------
    shape : tuple of int
        Image size (rows, columns).
    sigma_px : float
        Standard deviation of each pixel's error (pixels of disparity).
    window_px : int
        Side of the correlation window (pixels); 1 for independent errors.
    rng : numpy.random.Generator

    Returns
    -------
    numpy.ndarray
        float32 errors; two pixels (dx, dy) apart are correlated by
        max(0, 1 - |dx|/w) · max(0, 1 - |dy|/w).
    """
    w = int(window_px)
    if w < 1:
        raise ValueError(f"correlation window must be at least 1 px, not {window_px}")
    if w == 1:
        return sigma_px * rng.standard_normal(shape, dtype=np.float32)
    pad = w // 2 + 1
    big = rng.standard_normal((shape[0] + 2 * pad, shape[1] + 2 * pad), dtype=np.float32)
    smooth = cv2.blur(big, (w, w), borderType=cv2.BORDER_CONSTANT)[pad:-pad, pad:-pad]
    return (sigma_px * w) * smooth


def _shadow(disp, max_shift=40):
    """Pixels the projector cannot light (disparity in px, 0 = none): shadows fall right of nearer surfaces."""
    occ = np.zeros(disp.shape, bool)
    span = float(disp.max() - disp[disp > 0].min()) if np.any(disp > 0) else 0.0
    for k in range(1, min(max_shift, int(np.ceil(span))) + 1):
        occ[:, k:] |= (disp[:, :-k] - disp[:, k:]) >= k
    return occ


def kinect_v1_depth(z, cos_incidence, fx, rng, p: KinectV1Noise = KinectV1Noise()):
    """Noisy uint16 depth (mm, 0 = invalid) from exact camera-space z (metres, 0 = nothing)."""
    z = np.asarray(z, np.float64)
    valid = (z > 0) & np.isfinite(z)
    fb = fx * p.baseline_m
    disp = np.where(valid, fb / np.where(valid, z, 1.0), 0.0)
    if p.shadow:
        valid &= ~_shadow(disp)
    noisy = disp + disparity_noise(disp.shape, p.sigma_disparity_px, p.correlation_window_px, rng)
    q = np.round(noisy / p.disparity_step_px) * p.disparity_step_px
    zn = np.where(q > 0, fb / np.where(q > 0, q, 1.0), 0.0)
    valid &= (zn >= p.min_range_m) & (zn <= p.max_range_m)
    # edges: a jump larger than edge_jump_m within the 3x3 neighbourhood
    zz = np.where(z > 0, z, 100.0).astype(np.float32)
    k = np.ones((3, 3), np.uint8)
    jump = (cv2.dilate(zz, k) - cv2.erode(zz, k)) > p.edge_jump_m
    valid &= ~(jump & (rng.random(z.shape, dtype=np.float32) < p.edge_dropout))
    ang = np.degrees(np.arccos(np.clip(cos_incidence, 0.0, 1.0)))
    p_graze = np.clip((ang - p.grazing_start_deg) / (p.grazing_full_deg - p.grazing_start_deg), 0.0, 1.0)
    u = rng.random(z.shape, dtype=np.float32)
    valid &= (u >= p_graze) & (u < 1.0 - p.random_dropout)
    return np.where(valid, np.round(zn * 1000.0), 0).astype(np.uint16)


def exact_depth(z):
    """uint16 millimetres of exact depth (no noise; 0 where nothing was hit)."""
    z = np.asarray(z, np.float64)
    ok = (z > 0) & (z < 65.535)
    return np.where(ok, np.round(z * 1000.0), 0).astype(np.uint16)


def color_noise(rgb, rng, sigma=2.0, blur_sigma_px=0.5):
    """Slight optical blur and Gaussian sensor noise (σ in 8-bit levels) on an RGB image."""
    out = cv2.GaussianBlur(rgb, (0, 0), blur_sigma_px) if blur_sigma_px > 0 else rgb
    out = out.astype(np.float32) + sigma * rng.standard_normal(rgb.shape, dtype=np.float32)
    return np.clip(np.round(out), 0, 255).astype(np.uint8)
