"""Geodesic extremities (capture/body/extremities.py) and the segmentation's percentiles (capture/body/quantiles.py).

The extrema are checked against farthest-point sampling done by brute force on
all-pairs geodesic distances from scipy's Floyd-Warshall (scipy.sparse.csgraph.
shortest_path), which shares nothing with the Dijkstra-with-a-limit the module
runs; the percentiles against numpy.percentile itself.
"""
import numpy as np
import pytest
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import shortest_path

from waldo.capture.body.extremities import extremities, geodesic_extrema, grid_graph
from waldo.capture.body.quantiles import percentiles


def _brute_force_fps(W, start, n, min_geodesic_m):
    """Farthest-point sampling on the all-pairs geodesic matrix (undirected Floyd-Warshall)."""
    D = shortest_path(W, method="FW", directed=False)
    dist, out = D[start].copy(), []
    for _ in range(n):
        finite = np.isfinite(dist)
        k = int(np.argmax(np.where(finite, dist, -1.0)))
        if not finite.any() or D[start, k] < min_geodesic_m:
            break
        out.append(k)
        dist = np.minimum(dist, D[k])
    return out


def _stick_figure(rng, spacing=0.02):
    """Points (user frame, metres) along a 1.75 m figure's limbs: trunk, head, arms out, legs apart."""
    segs = [((0, 0.95, 0), (0, 1.45, 0)), ((0, 1.45, 0), (0, 1.72, 0)),            # trunk, neck and head
            ((0, 1.40, 0), (-0.75, 1.30, 0)), ((0, 1.40, 0), (0.75, 1.30, 0)),     # arms (right: +x)
            ((0, 0.95, 0), (-0.15, 0.05, 0)), ((0, 0.95, 0), (0.15, 0.05, 0))]     # legs
    pts = []
    for a, b in segs:
        a, b = np.array(a, float), np.array(b, float)
        k = max(2, int(np.linalg.norm(b - a) / spacing))
        pts.append(a + np.linspace(0, 1, k)[:, None] * (b - a))
    P = np.vstack(pts)
    return P + rng.normal(0, 0.002, P.shape)


@pytest.mark.parametrize("seed", range(3))
def test_geodesic_extrema_are_farthest_point_sampling_on_the_geodesic_metric(seed):
    """On a random graph of a few hundred points (with pieces the k-d tree graph leaves apart, which the
    module bridges), the extrema are those of brute-force farthest-point sampling over Floyd-Warshall
    distances of the same bridged graph."""
    from waldo.capture.body.extremities import _bridge
    rng = np.random.default_rng(seed)
    X = np.vstack([_stick_figure(rng, 0.04), rng.normal((0.0, 1.2, 0.5), 0.02, (20, 3))])   # a loose blob
    start = int(np.argmin(np.linalg.norm(X - (0, 0.95, 0), axis=1)))
    got, d0 = geodesic_extrema(X, start, n=5, radius_m=0.06)
    from scipy.spatial import cKDTree
    pairs = cKDTree(X).query_pairs(0.06, output_type="ndarray")
    w = np.linalg.norm(X[pairs[:, 0]] - X[pairs[:, 1]], axis=1) + 1e-6
    one_way = coo_matrix((w, (pairs[:, 0], pairs[:, 1])), shape=(len(X), len(X))).tocsr()
    bridged = _bridge(one_way + one_way.T, X, start)
    assert got == _brute_force_fps(bridged, start, 5, 0.3)
    assert len(got) == 5
    np.testing.assert_allclose(d0, shortest_path(bridged, method="FW", directed=False)[start], rtol=1e-9)


def test_the_stick_figures_head_hands_and_feet_are_found_and_labelled():
    rng = np.random.default_rng(4)
    X = _stick_figure(rng)
    found = extremities(X, np.array([0.0, 0.95, 0.0]), 1.75)
    want = {"Head": (0, 1.72, 0), "Hand.L": (-0.75, 1.30, 0), "Hand.R": (0.75, 1.30, 0),
            "Foot.L": (-0.15, 0.05, 0), "Foot.R": (0.15, 0.05, 0)}
    assert set(found) == set(want)
    for name, p in want.items():
        assert np.linalg.norm(found[name] - np.array(p)) < 0.03, name


def test_the_grid_graph_is_undirected_and_cut_at_depth_edges():
    """A 2-row strip: the right half 0.5 m behind the left (a depth edge) is not joined to it; every edge is
    stored both ways with its points' 3-D distance."""
    z = np.full((2, 6), 2.0)
    z[:, 3:] = 2.5
    mask = np.ones_like(z, bool)
    v, u = np.mgrid[0:2, 0:6]
    Q = np.stack([u * 0.01, v * 0.01, z], axis=-1)
    P, G = grid_graph(mask, Q, z)
    assert (G != G.T).nnz == 0
    r, c = G.nonzero()
    left = (np.arange(12) % 6) < 3
    assert not np.any(left[r] != left[c])
    np.testing.assert_allclose(np.asarray(G[r, c]).ravel(), np.linalg.norm(P[r] - P[c], axis=1) + 1e-6)
    assert G.nnz == 2 * 2 * (2 * 2 + 3 + 2 * 2)              # each half: 4 horizontal, 3 vertical, 4 diagonal


@pytest.mark.parametrize("dtype", [np.float32, np.float64, np.uint16, np.int64])
@pytest.mark.parametrize("n", [1, 2, 3, 7, 101, 12345])
def test_percentiles_are_numpys_to_the_last_bit(n, dtype):
    rng = np.random.default_rng(n)
    a = (rng.normal(size=(n, 2)) * 300 + (1000 if dtype == np.uint16 else 0)).astype(dtype)
    for q in ([1, 99], [50], [80], [0, 100], [25, 75], [33.3], [99.9]):
        want = np.percentile(a, q, axis=0)
        got = percentiles(a, q)
        assert got.dtype == want.dtype and got.shape == want.shape
        assert np.array_equal(got, want), q
        assert np.array_equal(percentiles(a[:, 1], q), np.percentile(a[:, 1], q)), q


@pytest.mark.parametrize("case", ["both_sides", "slightly_across", "two_on_the_right"])
def test_hands_are_labelled_by_their_side_of_the_hip(case, monkeypatch):
    """The labelling alone (the extrema given): two hand candidates on either side of the hip's vertical are
    the left and the right hand, one up to 10 cm across still its own side's; two on the same side (a
    raised right hand and a point along that arm, the other hand hidden behind furniture) give that side's
    hand, the farther, and no other: before, the nearer was called the left hand, and a fresh start laid
    the left arm across the chest onto the right arm, confident."""
    import waldo.capture.body.extremities as ext
    hands = {"both_sides": [(-0.35, 0.9, 2.9), (0.4, 1.2, 2.9)],
             "slightly_across": [(0.05, 1.0, 2.9), (0.6, 1.4, 2.9)],
             "two_on_the_right": [(0.25, 1.38, 2.85), (0.8, 1.4, 2.9)]}[case]
    X = np.array([(0.0, 0.95, 2.9), (0.0, 1.7, 2.9)] + hands + [(-0.1, 0.85, 2.9)] + [(0.0, 1.0, 2.9)] * 50)
    monkeypatch.setattr(ext, "geodesic_extrema", lambda X, start, n, graph=None: ([1, 2, 3], None))
    found = ext.extremities(X, np.array([0.0, 0.95, 2.9]), 1.75)
    assert np.allclose(found["Head"], X[1])
    if case == "two_on_the_right":
        assert "Hand.L" not in found and np.allclose(found["Hand.R"], hands[1])
    else:
        assert np.allclose(found["Hand.L"], hands[0]) and np.allclose(found["Hand.R"], hands[1])
