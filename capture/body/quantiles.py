"""Percentiles by partial sorting, for the many small calls of the per-frame segmentation.

:func:`percentiles` gives what ``numpy.percentile(a, q, axis=0)`` gives (its default "linear" method,
Hyndman & Fan 1996 definition 7) from one ``numpy.partition`` at the ranks it needs, without
``numpy.percentile``'s general machinery, which costs about 0.5 ms a call at the sizes the
segmentation sees (thousands of points; one-off timing, docs/body.md *Where the speed stands*).
"""
from __future__ import annotations

import numpy as np


def percentiles(a, q):
    """Percentiles ``q`` (a sequence, in [0, 100]) of ``a`` along its first axis.

    Parameters
    ----------
    a : numpy.ndarray
        N values, or N x K (the percentiles of each column); N ≥ 1, no NaN.
    q : sequence of float
        Percentiles, in percent.

    Returns
    -------
    numpy.ndarray
        ``len(q)`` values, or ``len(q)`` x K: ``numpy.percentile(a, q, axis=0)`` (linear interpolation
        between the two order statistics around rank ``(N - 1) q / 100``), float64, rounded as numpy
        rounds it (the difference of the two in ``a``'s precision).
    """
    a = np.asarray(a)
    n = a.shape[0]
    rank = (n - 1) * (np.asarray(q, float) / 100.0)          # numpy's order of operations
    lo = np.floor(rank).astype(int)
    hi = np.minimum(lo + 1, n - 1)
    part = np.partition(a, np.unique(np.concatenate([lo, hi])), axis=0)
    x0, x1 = part[lo], part[hi]
    if not np.issubdtype(a.dtype, np.floating):
        x0, x1 = x0.astype(float), x1.astype(float)
    t = (rank - lo).reshape((-1,) + (1,) * (a.ndim - 1))
    d = x1 - x0                                  # in a's own precision, as numpy takes it
    # numpy's _lerp: a + d·t below t = 0.5, b − d·(1 − t) from it (exact at both ends)
    return np.where(t >= 0.5, x1 - d * (1.0 - t), x0 + d * t)
