"""Extremities of the body's surface graph: the head, hands and feet as geodesic extrema.

The person's points (user frame, metres) are joined to their neighbours within
``radius_m`` (a k-d tree, scipy.spatial.cKDTree); geodesic distances from the
point nearest the hip centre (Dijkstra, scipy.sparse.csgraph) are maximal at the
ends of the limbs and the head.  The farthest point is taken, added to the
sources, and so on (farthest-point sampling on the geodesic metric, as in
Plagemann et al., "Real-time identification and localization of body parts
from depth images", ICRA 2010) until ``n`` extrema at least ``min_geodesic_m``
from the hip are found.  They are labelled by height and side: the head is the
highest one above 0.8 H within 0.2 m of the body's axis, feet lie below 0.25 H,
the rest are hands (the person's right hand at user +x); two of a kind on the same
side of the hip (more than :data:`ACROSS_M` across) are one, that side's: a body
cut off by furniture has extrema where it is cut, and along a raised arm.
"""
from __future__ import annotations

import numpy as np
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import connected_components, dijkstra
from scipy.spatial import cKDTree


def grid_graph(mask, Q, z):
    """(points N x 3, CSR graph) of the mask's pixels (``Q`` their user-frame points): 8-neighbours joined
    unless their depths differ by more than 0.03 m + 0.012 z² (a depth edge: an arm in front of the chest);
    each edge stored both ways, weighted by the points' 3-D distance (metres)."""
    h, w = mask.shape
    idx = np.full(mask.shape, -1, np.int64)
    idx[mask] = np.arange(int(mask.sum()))
    rows, cols = [], []
    for di, dj in ((0, 1), (1, 0), (1, 1), (1, -1)):
        a = idx[0:h - di, max(0, -dj):w - max(0, dj)]
        b = idx[di:h, max(0, dj):w - max(0, -dj)]
        ok = (a >= 0) & (b >= 0)
        rows.append(a[ok])
        cols.append(b[ok])
    r, c = np.concatenate(rows), np.concatenate(cols)
    P = Q[mask]
    zz = z[mask]
    jump = np.abs(zz[r] - zz[c]) < 0.03 + 0.012 * zz[r] ** 2
    r, c = r[jump], c[jump]
    return P, _undirected(r, c, np.linalg.norm(P[r] - P[c], axis=1) + 1e-6, len(P))


def _undirected(r, c, w, n):
    """n x n CSR graph with edges ``r``-``c`` of weights ``w`` stored both ways (each pair once in the input)."""
    return coo_matrix((np.concatenate([w, w]), (np.concatenate([r, c]), np.concatenate([c, r]))),
                      shape=(n, n)).tocsr()


def _bridge(G, X, start, min_size=8):
    """Join every other component of ``G`` (of at least ``min_size`` points) to the start's component by
    its shortest 3-D gap (a limb that the depth-edge cut or the mask separated from the body)."""
    n, lab = connected_components(G, directed=False)
    if n == 1:
        return G
    main = lab == lab[start]
    sizes = np.bincount(lab)
    tree = cKDTree(X[main])
    main_idx = np.nonzero(main)[0]
    rows, cols, w = [], [], []
    for c in np.nonzero(sizes >= min_size)[0]:
        if c == lab[start]:
            continue
        members = np.nonzero(lab == c)[0]
        d, j = tree.query(X[members])
        k = int(np.argmin(d))
        rows.append(members[k])
        cols.append(main_idx[j[k]])
        w.append(float(d[k]) + 1e-6)
    if not rows:
        return G
    return (G + _undirected(np.array(rows), np.array(cols), np.array(w), G.shape[0])).tocsr()


def geodesic_extrema(X, start, n=5, radius_m=0.06, min_geodesic_m=0.3, graph=None):
    """Indices of up to ``n`` geodesic extrema of points ``X`` (N x 3) from point index ``start``
    (``graph``: a CSR graph of them with every edge stored both ways, as :func:`grid_graph` gives it;
    default: neighbours within ``radius_m``)."""
    if graph is None:
        pairs = cKDTree(X).query_pairs(radius_m, output_type="ndarray")
        if len(pairs) == 0:
            return [], None
        w = np.linalg.norm(X[pairs[:, 0]] - X[pairs[:, 1]], axis=1) + 1e-6
        graph = _undirected(pairs[:, 0], pairs[:, 1], w, len(X))
    G = _bridge(graph, X, start)
    d0 = dijkstra(G, directed=True, indices=start)          # G holds every edge both ways
    dist = d0.copy()
    out = []
    for _ in range(n):
        finite = np.isfinite(dist)
        if not finite.any():
            break
        k = int(np.argmax(np.where(finite, dist, -1.0)))
        if d0[k] < min_geodesic_m or not np.isfinite(d0[k]):
            break
        out.append(k)
        # a point farther than max(dist) from k cannot lower dist: Dijkstra stops there (limit)
        dist = np.minimum(dist, dijkstra(G, directed=True, indices=k, limit=float(dist[k])))
    return out, d0


ACROSS_M = 0.10     # a hand or foot this far across the hip's vertical is still labelled its own side (metres)


def extremities(X, hip_user, stature_m, n=5, graph=None) -> dict:
    """``{"Head", "Hand.L", "Hand.R", "Foot.L", "Foot.R"}`` -> user-frame point (those found)."""
    X = np.asarray(X, float)
    if len(X) < 50:
        return {}
    start = int(np.argmin(np.linalg.norm(X - np.asarray(hip_user), axis=1)))
    idx, _d = geodesic_extrema(X, start, n, graph=graph)
    H = stature_m
    pts = [X[i] for i in idx]
    found = {}
    heads = [p for p in pts if p[1] > 0.8 * H and abs(p[0] - hip_user[0]) < 0.2]
    if heads:
        found["Head"] = max(heads, key=lambda p: p[1])
    rest = [p for p in pts if not (heads and p is found["Head"])]
    feet = [p for p in rest if p[1] < 0.25 * H]
    hands = [p for p in rest if p[1] >= 0.25 * H]
    x0 = float(hip_user[0])
    for group, name in ((feet, "Foot"), (hands, "Hand")):
        group = sorted(group, key=lambda p: p[0])[:2] if len(group) <= 2 else sorted(
            sorted(group, key=lambda p: -abs(p[0] - x0))[:2], key=lambda p: p[0])
        if len(group) == 2 and group[0][0] < x0 + ACROSS_M and group[1][0] > x0 - ACROSS_M:
            found[f"{name}.L"], found[f"{name}.R"] = group[0], group[1]
        elif group:                  # one, or two on one side of the hip: the farther is that side's
            p = max(group, key=lambda q: abs(q[0] - x0))
            found[f"{name}.{'R' if p[0] > x0 else 'L'}"] = p
    return found
