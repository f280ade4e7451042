"""How big a tag must be, in pixels and in millimetres, for the tracker to give a reliable rotation.

A tag's black square of edge ``s`` metres, ``d`` metres from a camera of focal
length ``fx`` pixels, spans about ``fx * s / d`` pixels when it faces the
camera (less when tilted: times the cosine of the tilt along one axis).
Below :data:`MIN_TAG_PX` the corners no longer pin the rotation down:
bench/tracking.py (the "rotation error against tag size" table) measures the
rotation error of 36h11 tags against their size in pixels, with the Kinect v1
model's noise; under 30 px the two IPPE poses of a tag become hard to tell
apart, the p90 rotation error passes 2 degrees and detection starts to fail
(a 44.8 mm tag at 2-3 m, 8-12 px, is found in few frames).

Used by registration's messages (assist/registration) and by the printable
tag sheet, which sizes tags for the distance the user gives.
"""
from __future__ import annotations

KINECT_V1_FX_PX = 525.0      # focal length of the Kinect v1's 640x480 colour (and registered depth) image
MIN_TAG_PX = 30.0            # black-square edge, in pixels, that a reliable rotation needs (see above)


def tag_px(size_m: float, distance_m: float, fx_px: float = KINECT_V1_FX_PX) -> float:
    """Edge of a tag's black square in pixels, facing the camera.

    Parameters
    ----------
    size_m : float
        Black-square edge (metres).
    distance_m : float
        Distance from the camera (metres, > 0).
    fx_px : float
        Focal length (pixels).

    Returns
    -------
    float
        Pixels.
    """
    if distance_m <= 0:
        raise ValueError(f"distance must be positive, not {distance_m} m")
    return fx_px * size_m / distance_m


def min_tag_px() -> float:
    """The black-square edge (pixels) a tag needs for a reliable rotation (:data:`MIN_TAG_PX`)."""
    return MIN_TAG_PX


def tag_size_for_distance(distance_m: float, fx_px: float = KINECT_V1_FX_PX, min_px: float = MIN_TAG_PX) -> float:
    """Smallest black-square edge (metres) that spans ``min_px`` pixels at ``distance_m``.

    Parameters
    ----------
    distance_m : float
        Farthest distance from the camera the tag will be used at (metres, > 0).
    fx_px : float
        Camera focal length (pixels); default the Kinect v1's 525.
    min_px : float
        Pixels the edge must span; default :data:`MIN_TAG_PX`.

    Returns
    -------
    float
        Metres (e.g. 0.0571 for 1.0 m with the defaults).  For a printed
        36h11 tag the black square is 8/10 of the full tag with its white
        border (8 of 10 cells).

    Examples
    --------
    >>> round(tag_size_for_distance(2.0) * 1000, 1)
    114.3
    """
    if distance_m <= 0:
        raise ValueError(f"distance must be positive, not {distance_m} m")
    if fx_px <= 0 or min_px <= 0:
        raise ValueError("focal length and pixel size must be positive")
    return min_px * distance_m / fx_px


def max_distance_for_tag(size_m: float, fx_px: float = KINECT_V1_FX_PX, min_px: float = MIN_TAG_PX) -> float:
    """Farthest distance (metres) at which a tag of black-square edge ``size_m`` still spans ``min_px``."""
    if size_m <= 0:
        raise ValueError(f"tag size must be positive, not {size_m} m")
    return fx_px * size_m / min_px
