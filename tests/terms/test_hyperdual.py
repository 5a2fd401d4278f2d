"""Hyper-dual numbers give exact first and second derivatives."""

from __future__ import annotations

import numpy as np
from finite_differences import jacobian, relative_error

from potentia.terms._hyperdual import HyperDual

rng = np.random.default_rng(8)


def _derivatives(fn, p):
    a, b, d = fn(HyperDual.seed(p, second=True)).derivatives()
    return a, b, d


def test_norm_gradient_and_hessian_are_exact():
    """∇|q| = u and ∇²|q| = P / |q| (note §4), to rounding."""
    p = rng.normal(size=(4, 1, 3))
    a, b, d = _derivatives(lambda q: np.linalg.norm(q[:, 0], axis=-1), p)
    q = p[:, 0]
    l = np.linalg.norm(q, axis=-1)
    u = q / l[:, None]
    P = np.eye(3) - u[:, :, None] * u[:, None, :]
    np.testing.assert_allclose(a, l, rtol=1e-15)
    np.testing.assert_allclose(np.moveaxis(b, 0, -1), u, rtol=1e-14, atol=1e-15)
    np.testing.assert_allclose(np.moveaxis(d, (0, 1), (-2, -1)), P / l[:, None, None], rtol=1e-13, atol=1e-15)


def test_elementary_functions_match_differences():
    def f(q):
        x, y, z = q[:, 0, 0], q[:, 0, 1], q[:, 1, 2]
        terms = [
            np.sin(x) * np.cos(y) + np.tan(0.3 * z),
            np.exp(0.5 * x) / (2.0 + y**2) + np.log1p(z * z) + np.expm1(0.1 * x),
            np.arctan2(y, x) + np.hypot(x, z) + np.arctan(z) + np.tanh(y) + np.cosh(0.2 * z),
            np.sqrt(1.5 + x * x) ** 3 + np.cbrt(2.0 + y * y) + (1.1 + z * z) ** (0.5 + x * x),
            np.arcsin(0.3 * np.tanh(x)) + np.arccos(0.2 * np.tanh(y)) + np.sinh(0.3 * z),
            np.abs(x - 5.0) + np.square(y) + np.reciprocal(3.0 + z * z) - (-x),
            np.sum(np.cross(q[:, 0], q[:, 1]), axis=-1) + np.where(x > 0, x * y, -z),
            np.concatenate([q[:, 0], q[:, 1]], axis=-1).sum(-1) * np.moveaxis(q, 1, 2)[:, 0, 1],
            np.expand_dims(x, -1)[:, 0] * np.reshape(q, (len(q), 6))[:, 5] + q.T[2, 1],
        ]
        return np.stack(terms, axis=-1)

    p = rng.normal(size=(3, 2, 3)) * 0.7
    a, b, d = _derivatives(f, p)
    J = np.moveaxis(b, 0, -1)  # (m, r, N)
    for e in range(len(p)):

        def fe(y, e=e):
            q = p.copy()
            q[e] = y.reshape(2, 3)
            return f(q)[e]

        J_fd = jacobian(fe, p[e].ravel(), 1e-6)
        assert relative_error(J[e], J_fd) <= 1e-8
        for r in range(a.shape[1]):

            def grad(y, e=e, r=r):
                q = p.copy()
                q[e] = y.reshape(2, 3)
                return np.moveaxis(f(HyperDual.seed(q, second=False)).derivatives()[1], 0, -1)[e, r]

            H_fd = jacobian(grad, p[e].ravel(), 1e-6)
            assert relative_error(d[:, :, e, r], H_fd) <= 1e-7


def test_constant_parts_stay_exact_zero():
    p = rng.normal(size=(2, 1, 3))
    a, b, d = _derivatives(lambda q: q[:, 0, 0] * 0.0 + 3.0, p)
    assert np.all(b == 0.0) and np.all(d == 0.0)
