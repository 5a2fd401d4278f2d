"""Hyper-dual numbers: exact first and second derivatives of NumPy code.

A hyper-dual number is ``a + b ε1 + c ε2 + d ε1ε2`` with ε1² = ε2² = 0
(Fike & Alonso, "The development of hyper-dual numbers for exact
second-derivative calculations", AIAA 2011-886). Evaluating a function on
``x + e_i ε1 + e_j ε2`` gives, with no truncation error and no step size::

    a = f(x),   b = ∂f/∂x_i,   c = ∂f/∂x_j,   d = ∂²f/∂x_i∂x_j

:class:`HyperDual` carries all seeds at once: ``b`` has shape (N, 1, *S),
``c`` (1, N, *S) and ``d`` (N, N, *S) for a value of shape S, so one call of
a vectorised NumPy function yields its whole Jacobian and Hessian. A part
that is identically zero is stored as ``None``. It implements NumPy's
``__array_ufunc__`` / ``__array_function__`` protocols for the arithmetic,
the elementary functions and the common array functions listed in
``SUPPORTED``; anything else raises ``TypeError`` naming the function.
"""

from __future__ import annotations

import numpy as np


def _lift_value(a, nd):
    a = np.asarray(a)
    return a.reshape((1,) * (nd - a.ndim) + a.shape)


def _lift_part(p, nd):
    if p is None:
        return None
    extra = nd - (p.ndim - 2)
    return p.reshape(p.shape[:2] + (1,) * extra + p.shape[2:])


def _add(*parts):
    out = None
    for p in parts:
        if p is not None:
            out = p if out is None else out + p
    return out


def _scale(g, p):
    return None if p is None else g * p


def _prod(p, q):
    return None if (p is None or q is None) else p * q


class HyperDual:
    """Array-valued hyper-dual number (see module docstring)."""

    __array_priority__ = 1000

    def __init__(self, a, b=None, c=None, d=None) -> None:
        self.a = np.asarray(a, dtype=np.float64)
        self.b, self.c, self.d = b, c, d

    # -- construction and extraction ------------------------------------------
    @classmethod
    def seed(cls, p: np.ndarray, second: bool) -> HyperDual:
        """Seed every entry of ``p`` (m, k, 3): derivative index i = 3 * point + axis."""
        m, k, _ = p.shape
        N = 3 * k
        eye = np.eye(N)
        b = eye.reshape(N, 1, 1, k, 3)
        c = eye.reshape(1, N, 1, k, 3) if second else None
        return cls(p, b, c, None)

    def derivatives(self) -> tuple[np.ndarray, np.ndarray | None, np.ndarray | None]:
        """(value S, first derivatives (N, *S), second derivatives (N, N, *S) or None)."""
        S = self.a.shape
        b = None if self.b is None else np.broadcast_to(self.b, self.b.shape[:1] + (1,) + S)[:, 0]
        if self.c is None:
            return self.a, b, None
        N = self.c.shape[1]
        d = np.zeros((N, N) + S) if self.d is None else np.broadcast_to(self.d, (N, N) + S)
        return self.a, b, d

    @classmethod
    def _of(cls, x, nd):
        if isinstance(x, HyperDual):
            return (_lift_value(x.a, nd), _lift_part(x.b, nd), _lift_part(x.c, nd), _lift_part(x.d, nd))
        return (_lift_value(x, nd), None, None, None)

    # -- array protocol ---------------------------------------------------------
    @property
    def shape(self):
        return self.a.shape

    @property
    def ndim(self):
        return self.a.ndim

    def __len__(self):
        return len(self.a)

    def __getitem__(self, key):
        key = key if isinstance(key, tuple) else (key,)
        a = self.a[key]
        full = (slice(None), slice(None)) + key

        def take(p):
            if p is None:
                return None
            p = np.broadcast_to(p, p.shape[:2] + self.a.shape)[full]
            if p.shape[2:] != a.shape:
                raise TypeError(
                    "this indexing (advanced indices separated by slices) is not supported "
                    "in differentiated code; index one axis at a time"
                )
            return p

        return HyperDual(a, take(self.b), take(self.c), take(self.d))

    def reshape(self, *shape):
        shape = shape[0] if len(shape) == 1 and isinstance(shape[0], tuple | list) else shape
        a = self.a.reshape(shape)

        def r(p):
            if p is None:
                return None
            p = np.broadcast_to(p, p.shape[:2] + self.a.shape)
            return p.reshape(p.shape[:2] + a.shape)

        return HyperDual(a, r(self.b), r(self.c), r(self.d))

    def sum(self, axis=None, keepdims=False):
        return _sum(self, axis=axis, keepdims=keepdims)

    @property
    def T(self):
        return _transpose(self)

    def __array_ufunc__(self, ufunc, method, *inputs, **kwargs):
        if method != "__call__" or kwargs.get("out") is not None:
            return NotImplemented
        if ufunc.__name__ in _COMPARISONS:
            vals = [x.a if isinstance(x, HyperDual) else x for x in inputs]
            return ufunc(*vals, **kwargs)
        if ufunc in _UNARY and len(inputs) == 1:
            return _unary(inputs[0], *_UNARY[ufunc])
        if ufunc in _BINARY:
            return _BINARY[ufunc](*inputs)
        raise TypeError(_unsupported(f"np.{ufunc.__name__}"))

    def __array_function__(self, func, types, args, kwargs):
        impl = _FUNCTIONS.get(func)
        if impl is None:
            raise TypeError(_unsupported(f"np.{getattr(func, '__name__', func)}"))
        return impl(*args, **kwargs)

    # arithmetic operators delegate to the ufuncs
    def __add__(self, o):
        return np.add(self, o)

    __radd__ = __add__

    def __sub__(self, o):
        return np.subtract(self, o)

    def __rsub__(self, o):
        return np.subtract(o, self)

    def __mul__(self, o):
        return np.multiply(self, o)

    __rmul__ = __mul__

    def __truediv__(self, o):
        return np.true_divide(self, o)

    def __rtruediv__(self, o):
        return np.true_divide(o, self)

    def __pow__(self, o):
        return np.power(self, o)

    def __rpow__(self, o):
        return np.power(o, self)

    def __neg__(self):
        return np.negative(self)

    def __pos__(self):
        return self

    # comparisons act on the values (for np.where and masks)
    def __lt__(self, o):
        return np.less(self, o)

    def __le__(self, o):
        return np.less_equal(self, o)

    def __gt__(self, o):
        return np.greater(self, o)

    def __ge__(self, o):
        return np.greater_equal(self, o)

    def __matmul__(self, o):
        raise TypeError(_unsupported("the @ operator"))


def _unsupported(what: str) -> str:
    return (
        f"{what} is not supported by potentia's automatic differentiation of constraint "
        f"functions. Supported: arithmetic, ** with any exponent, {', '.join(SUPPORTED)}"
    )


# -- elementwise rules ---------------------------------------------------------
def _unary(x, f0, f1, f2):
    """Chain rule: g(x) has b' = g' b, c' = g' c, d' = g' d + g'' b c."""
    if not isinstance(x, HyperDual):
        return f0(np.asarray(x, dtype=float))
    a = x.a
    g1 = f1(a)
    d = _add(_scale(g1, x.d), _scale(f2(a), _prod(x.b, x.c)))
    return HyperDual(f0(a), _scale(g1, x.b), _scale(g1, x.c), d)


def _binary(x, y, f, fx, fy, fxx, fxy, fyy):
    """Chain rule for g(x, y) with partial derivatives fx, fy, fxx, fxy, fyy of the values."""
    nd = max(np.ndim(x.a if isinstance(x, HyperDual) else x), np.ndim(y.a if isinstance(y, HyperDual) else y))
    ax, bx, cx, dx = HyperDual._of(x, nd)
    ay, by, cy, dy = HyperDual._of(y, nd)
    gx, gy = fx(ax, ay), fy(ax, ay)
    b = _add(_scale(gx, bx), _scale(gy, by))
    c = _add(_scale(gx, cx), _scale(gy, cy))
    second = [_scale(gx, dx), _scale(gy, dy)]
    if cx is not None or cy is not None:
        second += [
            _scale(fxx(ax, ay), _prod(bx, cx)),
            _scale(fxy(ax, ay), _add(_prod(bx, cy), _prod(by, cx))),
            _scale(fyy(ax, ay), _prod(by, cy)),
        ]
    return HyperDual(f(ax, ay), b, c, _add(*second))


def _add_sub(sign):
    def op(x, y):
        nd = max(np.ndim(getattr(x, "a", x)), np.ndim(getattr(y, "a", y)))
        ax, bx, cx, dx = HyperDual._of(x, nd)
        ay, by, cy, dy = HyperDual._of(y, nd)
        s = lambda p: _scale(sign, p)  # noqa: E731
        return HyperDual(ax + sign * ay, _add(bx, s(by)), _add(cx, s(cy)), _add(dx, s(dy)))

    return op


def _multiply(x, y):
    nd = max(np.ndim(getattr(x, "a", x)), np.ndim(getattr(y, "a", y)))
    ax, bx, cx, dx = HyperDual._of(x, nd)
    ay, by, cy, dy = HyperDual._of(y, nd)
    return HyperDual(
        ax * ay,
        _add(_scale(ax, by), _scale(ay, bx)),
        _add(_scale(ax, cy), _scale(ay, cx)),
        _add(_scale(ax, dy), _prod(bx, cy), _prod(cx, by), _scale(ay, dx)),
    )


def _divide(x, y):
    if isinstance(y, HyperDual):
        return _multiply(x, np.reciprocal(y))
    return _multiply(x, 1.0 / np.asarray(y, dtype=float))


def _power(x, y):
    if isinstance(y, HyperDual):  # x**y = exp(y log x)
        return np.exp(_multiply(y, np.log(x)))
    p = np.asarray(y, dtype=float)
    return _unary(
        x,
        lambda a: a**p,
        lambda a: p * a ** (p - 1.0),
        lambda a: p * (p - 1.0) * a ** (p - 2.0),
    )


def _arctan2(y, x):
    r2 = lambda Y, X: X * X + Y * Y  # noqa: E731
    return _binary(
        y, x, np.arctan2,
        lambda Y, X: X / r2(Y, X),
        lambda Y, X: -Y / r2(Y, X),
        lambda Y, X: -2.0 * X * Y / r2(Y, X) ** 2,
        lambda Y, X: (Y * Y - X * X) / r2(Y, X) ** 2,
        lambda Y, X: 2.0 * X * Y / r2(Y, X) ** 2,
    )  # fmt: skip


def _hypot(x, y):
    r = np.hypot
    return _binary(
        x, y, r,
        lambda X, Y: X / r(X, Y),
        lambda X, Y: Y / r(X, Y),
        lambda X, Y: Y * Y / r(X, Y) ** 3,
        lambda X, Y: -X * Y / r(X, Y) ** 3,
        lambda X, Y: X * X / r(X, Y) ** 3,
    )  # fmt: skip


def _sq(a):
    return 1.0 - a * a


_UNARY = {
    np.negative: (np.negative, lambda a: -np.ones_like(a), lambda a: np.zeros_like(a)),
    np.positive: (np.positive, np.ones_like, np.zeros_like),
    np.sqrt: (np.sqrt, lambda a: 0.5 / np.sqrt(a), lambda a: -0.25 / (np.sqrt(a) * a)),
    np.cbrt: (np.cbrt, lambda a: 1.0 / (3.0 * np.cbrt(a) ** 2), lambda a: -2.0 / (9.0 * np.cbrt(a) ** 5)),
    np.square: (np.square, lambda a: 2.0 * a, lambda a: np.full_like(a, 2.0)),
    np.reciprocal: (lambda a: 1.0 / a, lambda a: -1.0 / a**2, lambda a: 2.0 / a**3),
    np.exp: (np.exp, np.exp, np.exp),
    np.expm1: (np.expm1, np.exp, np.exp),
    np.log: (np.log, lambda a: 1.0 / a, lambda a: -1.0 / a**2),
    np.log1p: (np.log1p, lambda a: 1.0 / (1.0 + a), lambda a: -1.0 / (1.0 + a) ** 2),
    np.sin: (np.sin, np.cos, lambda a: -np.sin(a)),
    np.cos: (np.cos, lambda a: -np.sin(a), lambda a: -np.cos(a)),
    np.tan: (np.tan, lambda a: 1.0 + np.tan(a) ** 2, lambda a: 2.0 * np.tan(a) * (1.0 + np.tan(a) ** 2)),
    np.arcsin: (np.arcsin, lambda a: 1.0 / np.sqrt(_sq(a)), lambda a: a / _sq(a) ** 1.5),
    np.arccos: (np.arccos, lambda a: -1.0 / np.sqrt(_sq(a)), lambda a: -a / _sq(a) ** 1.5),
    np.arctan: (np.arctan, lambda a: 1.0 / (1.0 + a * a), lambda a: -2.0 * a / (1.0 + a * a) ** 2),
    np.sinh: (np.sinh, np.cosh, np.sinh),
    np.cosh: (np.cosh, np.sinh, np.cosh),
    np.tanh: (np.tanh, lambda a: _sq(np.tanh(a)), lambda a: -2.0 * np.tanh(a) * _sq(np.tanh(a))),
    np.absolute: (np.absolute, np.sign, np.zeros_like),
}

_BINARY = {
    np.add: _add_sub(1.0),
    np.subtract: _add_sub(-1.0),
    np.multiply: _multiply,
    np.true_divide: _divide,
    np.power: _power,
    np.arctan2: _arctan2,
    np.hypot: _hypot,
}

_COMPARISONS = {"greater", "greater_equal", "less", "less_equal", "equal", "not_equal"}


# -- array functions -------------------------------------------------------------
def _negaxis(axis, nd):
    return axis - nd if axis >= 0 else axis


def _map_parts(x, fa, fp):
    nd = x.a.ndim
    full = lambda p: None if p is None else np.broadcast_to(p, p.shape[:2] + x.a.shape)  # noqa: E731
    return HyperDual(fa(x.a), *(None if p is None else fp(full(p), nd) for p in (x.b, x.c, x.d)))


def _sum(x, axis=None, keepdims=False):
    if not isinstance(x, HyperDual):
        return np.sum(np.asarray(x), axis=axis, keepdims=keepdims)
    nd = x.a.ndim
    axes = tuple(range(nd)) if axis is None else (axis if isinstance(axis, tuple) else (axis,))
    neg = tuple(_negaxis(a, nd) for a in axes)
    return _map_parts(
        x,
        lambda a: a.sum(axis=neg, keepdims=keepdims),
        lambda p, nd: p.sum(axis=neg, keepdims=keepdims),
    )


def _transpose(x, axes=None):
    nd = x.a.ndim
    axes = tuple(reversed(range(nd))) if axes is None else tuple(a % nd for a in axes)
    return _map_parts(x, lambda a: a.transpose(axes), lambda p, nd: p.transpose((0, 1) + tuple(a + 2 for a in axes)))


def _moveaxis(x, source, destination):
    nd = x.a.ndim
    axes = list(range(nd))
    axes.insert(destination % nd, axes.pop(source % nd))
    return _transpose(x, tuple(axes))


def _expand_dims(x, axis):
    nd = x.a.ndim + 1
    ax = _negaxis(axis, nd)
    return _map_parts(x, lambda a: np.expand_dims(a, ax), lambda p, _: np.expand_dims(p, ax))


def _join(arrays, axis, stack):
    arrays = list(arrays)
    nd = max(np.ndim(getattr(x, "a", x)) for x in arrays)
    lifted = [HyperDual._of(x, nd) for x in arrays]
    shapes = [np.shape(v[0]) for v in lifted]
    target = np.broadcast_shapes(*shapes) if stack else None
    out_nd = nd + 1 if stack else nd
    ax = _negaxis(axis, out_nd)
    join = np.stack if stack else np.concatenate

    def value(v):
        return np.broadcast_to(v, target) if stack else v

    a = join([value(v[0]) for v in lifted], axis=ax)
    parts = []
    for j in (1, 2, 3):
        ps = [v[j] for v in lifted]
        if all(p is None for p in ps):
            parts.append(None)
            continue
        lead = np.broadcast_shapes(*(p.shape[:2] for p in ps if p is not None))
        filled = [
            np.zeros(lead + np.shape(v[0])) if p is None else np.broadcast_to(p, lead + np.shape(v[0]))
            for p, v in zip(ps, lifted, strict=True)
        ]
        if stack:
            filled = [np.broadcast_to(p, lead + target) for p in filled]
        parts.append(join(filled, axis=ax))
    return HyperDual(a, *parts)


def _stack(arrays, axis=0):
    return _join(arrays, axis, stack=True)


def _concatenate(arrays, axis=0):
    return _join(arrays, axis, stack=False)


def _norm(x, ord=None, axis=None, keepdims=False):
    if ord not in (None, 2, "fro"):
        raise TypeError(_unsupported(f"np.linalg.norm with ord={ord!r}"))
    return np.sqrt(_sum(x * x, axis=axis, keepdims=keepdims))


def _cross(a, b, axis=-1):
    if axis != -1:
        raise TypeError(_unsupported("np.cross with axis != -1"))
    a0, a1, a2 = a[..., 0], a[..., 1], a[..., 2]
    b0, b1, b2 = b[..., 0], b[..., 1], b[..., 2]
    return _stack([a1 * b2 - a2 * b1, a2 * b0 - a0 * b2, a0 * b1 - a1 * b0], axis=-1)


def _where(cond, x, y):
    cond = np.asarray(cond)
    nd = max(cond.ndim, np.ndim(getattr(x, "a", x)), np.ndim(getattr(y, "a", y)))
    ax, bx, cx, dx = HyperDual._of(x, nd)
    ay, by, cy, dy = HyperDual._of(y, nd)
    c = _lift_value(cond, nd)

    def pick(p, q):
        if p is None and q is None:
            return None
        return np.where(c, 0.0 if p is None else p, 0.0 if q is None else q)

    return HyperDual(np.where(c, ax, ay), pick(bx, by), pick(cx, cy), pick(dx, dy))


def _reshape(x, shape):
    return x.reshape(shape)


_FUNCTIONS = {
    np.sum: _sum,
    np.transpose: _transpose,
    np.moveaxis: _moveaxis,
    np.expand_dims: _expand_dims,
    np.stack: _stack,
    np.concatenate: _concatenate,
    np.linalg.norm: _norm,
    np.cross: _cross,
    np.where: _where,
    np.reshape: _reshape,
}

SUPPORTED = sorted(
    {f"np.{f.__name__}" for f in _UNARY}
    | {f"np.{f.__name__}" for f in _BINARY}
    | {"np.sum", "np.transpose", "np.moveaxis", "np.expand_dims", "np.stack"}
    | {"np.concatenate", "np.linalg.norm", "np.cross", "np.where", "np.reshape"}
)
