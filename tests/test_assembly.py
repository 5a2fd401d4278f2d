"""The Jacobian accumulator against a dense assembly, and its pattern cache."""

from __future__ import annotations

import numpy as np

import potentia as pt
from potentia.assembly import JacobianAccumulator


def test_blocks_land_where_a_dense_loop_puts_them():
    rng = np.random.default_rng(0)
    n = 7
    triples = np.array([[0, 3, 5], [5, 3, 6], [1, 2, 0]])
    pairs = np.array([[4, 1], [1, 4], [2, 6]])  # a repeated pair: blocks add up
    blocks = rng.normal(size=(3, 3, 3, 3, 3))
    B = rng.normal(size=(3, 3, 3))
    jac = JacobianAccumulator(n)
    jac.add_blocks(triples, dfdx=blocks)
    jac.add_pair_blocks(pairs, dfdx=B, dfdv=B)
    K, D = jac.assemble()
    dense = np.zeros((3 * n, 3 * n))
    for e, idx in enumerate(triples):
        for a, i in enumerate(idx):
            for b, j in enumerate(idx):
                dense[3 * i : 3 * i + 3, 3 * j : 3 * j + 3] += blocks[e, a, b]
    pair_dense = np.zeros_like(dense)
    for e, (k, l) in enumerate(pairs):
        for i, j, sign in ((k, k, 1), (k, l, -1), (l, k, -1), (l, l, 1)):
            pair_dense[3 * i : 3 * i + 3, 3 * j : 3 * j + 3] += sign * B[e]
    np.testing.assert_allclose(K.toarray(), dense + pair_dense, rtol=0, atol=1e-14)
    np.testing.assert_allclose(D.toarray(), pair_dense, rtol=0, atol=1e-14)


def test_cached_pattern_gives_the_same_matrix_as_a_fresh_assembly():
    rng = np.random.default_rng(1)
    x = rng.random((6, 3))
    s = pt.ParticleSystem(x)
    s.add(pt.Spring([[0, 1], [2, 3], [4, 5]], 2.0, 0.1))
    s.add(pt.BendSpring([[0, 1, 2], [3, 4, 5]], 1.0))
    s.jacobians()  # fills the cache
    y = x + 0.1 * rng.normal(size=x.shape)
    cached = s.jacobians(y)[0].toarray()
    fresh = s.jacobians(y, terms=s.terms)[0].toarray()  # terms= bypasses the cache
    assert np.array_equal(cached, fresh)


def test_every_built_in_term_keeps_the_cached_pattern_between_calls():
    """A term that passed new index arrays each call would rebuild the pattern every step."""
    rng = np.random.default_rng(2)
    s = pt.ParticleSystem(rng.random((6, 3)), rng.normal(size=(6, 3)))
    pairs = [[0, 1], [2, 3]]
    for term in (
        pt.Spring(pairs, 2.0, 0.1),
        pt.ZeroLengthSpring(pairs, 1.0, 0.2),
        pt.DistanceSquared(pairs),
        pt.Distance(pairs),
        pt.PowerLaw(pairs, -1.0),
        pt.BendSpring([[0, 1, 2]], 1.0),
        pt.Constraint([[3, 4]], lambda p: np.sum((p[:, 0] - p[:, 1]) ** 2, axis=-1) - 1.0, 1.0, 0.1),
        pt.Gravity(),
        pt.Drag(0.1),
        pt.Plane([0, 0, 0.5], [0, 0, 1], 10.0, 0.1),
        pt.Sphere([0.5, 0.5, 0.5], 0.3, 10.0, 0.1),
    ):
        s.add(term)
    for definite in (False, True):
        s.jacobians(definite=definite)
        first = s._pattern_cache["pattern"]
        s.jacobians(s.x + 0.01, definite=definite)
        assert s._pattern_cache["pattern"] is first
