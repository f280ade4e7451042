"""Node similarity and per-bone metrics against the reference's worked values
and independent re-implementations."""
import numpy as np
import pytest
from hypothesis import given, settings, strategies as st

from waldo.mapping import metrics
from waldo.mapping.similarity import PAPER_ITERATIONS, adjacency, similarity


def chain(n):
    return adjacency([None] + list(range(n - 1)), n)


def reference_ns(a_t, a_s, iterations=15):
    """original-system.md §5: NS(i,k) = 100 - 100 * round(x, 3)."""
    return 100 - 100 * np.round(similarity(a_t, a_s, iterations), 3)


def test_worked_node_similarity_matrices():
    # The three worked examples of original-system.md §5 (15 iterations, L2 norm).
    np.testing.assert_allclose(reference_ns(chain(2), chain(2)), [[29.3, 100], [100, 29.3]], atol=0.05)
    np.testing.assert_allclose(reference_ns(chain(2), chain(3)), [[50, 50, 100], [100, 50, 50]], atol=0.05)
    np.testing.assert_allclose(reference_ns(chain(3), chain(3)),
                               [[59.2, 99.9, 100], [99.9, 18.4, 99.9], [100, 99.9, 59.2]], atol=0.05)


def loop_similarity(pt, ps, iterations, scale):
    """Zager & Verghese by explicit neighbour sums (no Kronecker products)."""
    n, m = len(pt), len(ps)
    ch_t = [[j for j in range(n) if pt[j] == i] for i in range(n)]
    ch_s = [[l for l in range(m) if ps[l] == k] for k in range(m)]
    x = np.ones((n, m))
    for _ in range(iterations):
        y = np.zeros((n, m))
        for i in range(n):
            for k in range(m):
                v = sum(x[j, l] for j in ch_t[i] for l in ch_s[k])                 # T ⊗ S
                if pt[i] is not None and ps[k] is not None:
                    v += x[pt[i], ps[k]]                                           # Tᵀ ⊗ Sᵀ
                v += (pt[i] is not None) * (ps[k] is not None) * x[i, k]            # in-degrees
                v += len(ch_t[i]) * len(ch_s[k]) * x[i, k]                          # out-degrees
                y[i, k] = v
        nrm = np.sqrt((y ** 2).sum())
        if nrm == 0:
            x = y
            break
        x = y / nrm
    if scale == "max" and x.max() > 0:
        x = x / x.max()
    return x


forest = st.integers(1, 6).flatmap(
    lambda n: st.tuples(*[st.just(None)] + [st.one_of(st.none(), st.integers(0, i - 1)) for i in range(1, n)]))


@settings(max_examples=80, deadline=None)
@given(pt=forest, ps=forest, it=st.integers(1, 16), scale=st.sampled_from(["l2", "max"]))
def test_similarity_matches_neighbour_sum_definition(pt, ps, it, scale):
    got = similarity(adjacency(pt, len(pt)), adjacency(ps, len(ps)), it, scale)
    np.testing.assert_allclose(got, loop_similarity(pt, ps, it, scale), atol=1e-12)


def test_paper_iteration_count_and_best_match_scaling():
    assert PAPER_ITERATIONS == 11           # paper §4.2.1 ("set to 11 as in [27]")
    s = similarity(chain(2), chain(2), 11, "max")
    np.testing.assert_allclose(s, [[1, 0], [0, 1]])   # same position -> similarity 1 (paper)


def test_dof_coverage_reference_examples():
    # original-system.md §5: t rot x vs s rot x -> 0; vs s rot [x, y] -> 5 (of 100).
    assert metrics.dof_coverage(("x",), (), ("x",), ()) == 0
    assert metrics.dof_coverage(("x",), (), ("x", "y"), ()) * 100 == pytest.approx(5)
    # Hand-worked: rot y vs s rot [x]: wrong letter, 1/1 -> rot part 1, halved.
    assert metrics.dof_coverage(("y",), (), ("x",), ()) == pytest.approx(0.5)
    # Three rotations on two axes cannot be covered.
    assert metrics.dof_coverage(("x", "y", "z"), (), ("x", "z"), ()) == pytest.approx(0.5)
    # xyz bone on an xyx-ordered source: the proper-Euler alternative xyx matches exactly.
    assert metrics.dof_coverage(("x", "y", "z"), (), ("x", "y", "x"), ()) == 0
    # Position: 3 target locations, source with 3 locations and no rotation -> covered.
    assert metrics.dof_coverage((), ("x", "y", "z"), (), ("x", "y", "z")) == 0
    # More DOFs than the source: position part 1.
    assert metrics.dof_coverage((), ("x", "y", "z"), (), ("x",)) == pytest.approx(0.5)


def test_rotation_alternatives_are_the_twelve_euler_sequences():
    alts = metrics.rotation_alternatives(("x", "y", "z"))
    assert len(alts) == 12 and len(set(alts)) == 12
    for a in alts:          # proper Euler (aba) or Tait-Bryan (abc), no axis twice in a row
        assert a[0] != a[1] and a[1] != a[2]
    assert set(metrics.rotation_alternatives(("x", "z"))) == {"xz", "zx"}


def test_position_in_chain_and_symmetry_values():
    assert metrics.position_in_chain(2, 0, 4) == 0.5          # eq. (6)
    assert metrics.symmetry_cost("L", "L") == 0               # §4.2.6
    assert metrics.symmetry_cost("L", "R") == 1
    assert metrics.symmetry_cost(None, "R") == 0.5
    assert metrics.symmetry_cost("L", None) == 0.5
    assert metrics.symmetry_cost(None, None) == 0
    assert metrics.partition_count(2, 5) == pytest.approx(0.4)  # eq. (7)
