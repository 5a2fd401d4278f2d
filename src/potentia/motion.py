"""Prescribed rigid motion from keyframes: the drive of moving colliders.

A :class:`RigidMotion` is a rotation R(t) about a fixed point c followed by a
translation T(t), interpolated between keyframes with continuous velocity and
angular velocity, and with their exact time derivatives. A point p0 of the
reference (build-time) geometry is at::

    p(t) = c + T(t) + R(t) (p0 − c)

and moves with the rigid velocity field::

    dp/dt = V(t) + ω(t) × (p(t) − c − T(t)),    V = dT/dt,    [ω]× = (dR/dt) Rᵀ

The interpolation is evaluated once per force evaluation, not per particle, so it is plain
NumPy. What is applied per point is compiled, the one place of each formula: :func:`carry`
(a reference point to the world, p = c + T + R (p0 − c)), :func:`to_body` (its inverse),
:func:`rotate` (R a) and :func:`surface_velocity` (V + ω × r). :meth:`RigidMotion.apply`
(driven particles, the moving sphere), the moving plane (``terms/colliders.py``) and the
moving mesh (``terms/mesh.py``) all go through them.
"""

from __future__ import annotations

import numpy as np
import scipy.linalg as la
from numba import njit

from . import _validate as check

#: Below this angle (rad) the Rodrigues coefficients and the quaternion logarithm
#: use their Taylor series (the closed forms lose digits, then divide 0 by 0).
SMALL_ANGLE = 1e-4


class RigidMotion:
    """A rigid motion keyed at times t_0 < … < t_{K−1}: rotation about ``center``, then translation.

    At time t a reference point p0 is at p(t) = c + T(t) + R(t) (p0 − c) and
    moves at dp/dt = V(t) + ω(t) × (p(t) − c − T(t)), where V = dT/dt and ω is
    the world-frame angular velocity, [ω]× = (dR/dt) Rᵀ. Both are the exact
    time derivatives of the interpolated T and R.

    **Translation**: the clamped cubic spline through the keys: a cubic per
    interval in Hermite form, with the knot slopes that make dT/dt and d²T/dt²
    continuous at every interior key (a tridiagonal solve) and dT/dt = 0 at
    t_0 and t_{K−1}. T is C² on [t_0, t_{K−1}] and hits every key.

    **Rotation**: a cubic Hermite curve in the tangent space of the quaternions,
    in Kim, Kim & Shin's cumulative form (SIGGRAPH 1995). On the interval
    [t_i, t_{i+1}] of length h, with s = (t − t_i) / h::

        R(t) = R_i exp([a_1] β_1(s)) exp([a_2] β_2(s)) exp([a_3] β_3(s))
        β_1 = 1 − (1 − s)³,   β_2 = 3s² − 2s³,   β_3 = s³     (cumulative Bernstein basis)
        a_1 = h w_i / 3,   a_3 = h w_{i+1} / 3,   a_2 = log(exp(−a_1) R_iᵀ R_{i+1} exp(−a_3))

    where w_i is the angular velocity at key i in the body frame of key i:
    zero at the first and last keys (clamped), and at interior keys Bessel's
    three-point tangent w_i = (h_i r_{i−1} + h_{i−1} r_i) / (h_{i−1} + h_i)
    of the interval rates r_i = log(R_iᵀ R_{i+1}) / h_i. The curve hits every
    key rotation exactly at its time (R(t_i) = R_i, bit for bit), and its body
    angular velocity at the ends of an interval is w_i and w_{i+1}, so ω is
    continuous (R is C¹, not C² in general). A rotation at a constant rate
    about a fixed axis keyed at any times is reproduced exactly on the
    intervals between interior keys (the three a_k are then equal, parallel and
    β_1 + β_2 + β_3 = 3s is linear). The logarithms take the short way: each
    key's quaternion takes the sign closer to the previous key's, so
    consecutive keys are at most π apart along the interpolation (key a
    spin at least every half turn).

    Before t_0 and after t_{K−1} the motion holds still at the first and last
    keys' pose (V = ω = 0), and since both vanish at those keys, velocity is
    continuous where it starts and stops. One key (K = 1) is a constant pose.

    Parameters
    ----------
    times : (K,) array of float
        Keyframe times (s), finite and strictly increasing, K >= 1.
    translations : (K, 3) array of float or None
        T at each key (m); None: zeros.
    rotations : (K, 3) array of float or None
        R at each key as a rotation vector, axis times angle (rad), turning
        about ``center``; None: the identity.
    center : (3,) array of float
        The point c the rotations turn about (m), in the reference frame.

    Attributes
    ----------
    times : (K,) float64
    translations, rotations : (K, 3) float64
    center : (3,) float64

    Examples
    --------
    A lid lifted by 10 cm and turned a quarter turn about z over one second:

    >>> import numpy as np
    >>> from potentia.motion import RigidMotion
    >>> m = RigidMotion([0.0, 1.0], [[0, 0, 0], [0, 0, 0.1]], [[0, 0, 0], [0, 0, np.pi / 2]])
    >>> p, v = m.apply([[1.0, 0.0, 0.0]], 1.0)
    >>> np.round(p, 12) + 0.0
    array([[0. , 1. , 0.1]])
    >>> R, T, omega, V = m.at(0.5)       # halfway: moving at 1.5 times the mean rates
    >>> np.round(V, 12) + 0.0, np.round(omega / (np.pi / 2), 12) + 0.0
    (array([0.  , 0.  , 0.15]), array([0. , 0. , 1.5]))
    """

    def __init__(self, times, translations=None, rotations=None, center=(0.0, 0.0, 0.0)) -> None:
        self.times = _times(times)
        K = len(self.times)
        self.translations = _keys(translations, "translations", K)
        self.rotations = _keys(rotations, "rotations", K)
        self.center = check.vector3(center, "RigidMotion: center")
        for a in (self.times, self.translations, self.rotations, self.center):
            a.flags.writeable = False  # the interpolation below is derived from them once
        self._static = not (self.translations.any() or self.rotations.any())
        self._h = np.diff(self.times)
        self._slopes = _clamped_spline_slopes(self.times, self.translations)
        self._R = np.array([_exp(r) for r in self.rotations]).reshape(K, 3, 3)
        self._a = _rotation_controls(self.times, self.rotations)

    @property
    def is_static(self) -> bool:
        """True when every key is the identity: all translations and rotation vectors exactly zero."""
        return self._static

    def at(self, t: float) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """The pose and its rates at time t.

        Parameters
        ----------
        t : float
            Time (s).

        Returns
        -------
        R : (3, 3) float64, the rotation matrix R(t).
        T : (3,) float64, the translation T(t) (m).
        omega : (3,) float64, the world-frame angular velocity ω(t), [ω]× = (dR/dt) Rᵀ (rad/s).
        V : (3,) float64, dT/dt (m/s).
        """
        t = check.scalar(t, "RigidMotion.at: t")
        ts = self.times
        zero = np.zeros(3)
        if t <= ts[0] or len(ts) == 1:
            return self._R[0].copy(), self.translations[0].copy(), zero, zero.copy()
        if t >= ts[-1]:
            return self._R[-1].copy(), self.translations[-1].copy(), zero, zero.copy()
        i = int(np.searchsorted(ts, t, side="right")) - 1  # ts[i] <= t < ts[i + 1]
        h = self._h[i]
        s = (t - ts[i]) / h
        T, V = self._translation(i, h, s)
        R, omega = self._rotation(i, h, s)
        return R, T, omega, V

    def apply(self, points, t: float) -> tuple[np.ndarray, np.ndarray]:
        """Move reference points to time t: p = c + T + R (p0 − c), dp/dt = V + ω × (p − c − T).

        Parameters
        ----------
        points : (k, 3) array of float, reference positions p0 (m).
        t : float, time (s).

        Returns
        -------
        positions : (k, 3) float64 (m)
        velocities : (k, 3) float64 (m/s)
        """
        p0 = check.vectors(points, "RigidMotion.apply: points")
        return carry_points(p0, self.at(t), self.center)  # the identity pose returns the points bit for bit

    def to_body(self, x, t: float) -> np.ndarray:
        """World points back to the reference frame: p0 = c + Rᵀ (x − c − T), the inverse of :meth:`apply`.

        Parameters
        ----------
        x : (k, 3) array of float, world positions at time t (m).
        t : float, time (s).

        Returns
        -------
        (k, 3) float64, the reference positions p0 (m).
        """
        x = check.vectors(x, "RigidMotion.to_body: x")
        R, T, _, _ = self.at(t)
        out = np.empty_like(x)
        _to_body_points(x, _float64(R), _float64(T), self.center, out)  # x − T + (Rᵀ − I)(x − T − c)
        return out

    def key_derivatives(self, name: str, points, t: float) -> tuple[np.ndarray, np.ndarray]:
        """The exact derivatives of reference points carried to time t with respect to the keys ``name``.

        T(t) is linear in the translation keys (the spline's slopes solve a linear system), so its
        derivatives are the interpolation of unit keys. R(t) and ω(t) are analytic functions of the
        rotation keys away from the branch points of the logarithm (consecutive keys half a turn
        apart), and their derivatives are taken by the complex step, Im F(ρ + i ε e) / ε, exact to
        rounding (no difference is formed).

        Parameters
        ----------
        name : {"translations", "rotations"}
            The keys.
        points : (k, 3) array of float
            Reference positions p0 (m).
        t : float
            Time (s).

        Returns
        -------
        dx : (K, 3, k, 3) float64
            dx[j, c, a, r] = ∂p_{a, r}(t) / ∂name[j, c] (m per m, or m per rad).
        dv : (K, 3, k, 3) float64
            The same of the points' velocities dp/dt (1/s, or m/(s rad)).

        Raises
        ------
        ValueError
            If ``name`` is neither.
        """
        p0 = check.vectors(points, "RigidMotion.key_derivatives: points")
        t = check.scalar(t, "RigidMotion.key_derivatives: t")
        K, k = len(self.times), len(p0)
        dx, dv = np.zeros((K, 3, k, 3)), np.zeros((K, 3, k, 3))
        i, h, s = self._interval(t)
        if name == "translations":
            if i is None:  # held at the first or the last key
                w, dw = np.zeros(K), np.zeros(K)
                w[0 if t <= self.times[0] else -1] = 1.0
            else:
                unit = np.eye(K)
                w, dw = _hermite(unit, _clamped_spline_slopes(self.times, unit), i, h, s)
            for c in range(3):
                dx[:, c, :, c] = w[:, None]
                dv[:, c, :, c] = dw[:, None]
            return dx, dv
        if name != "rotations":
            raise ValueError(f"RigidMotion: no keys {name!r} to differentiate; it has translations and rotations")
        T, V = (np.zeros(3), np.zeros(3)) if i is None else _hermite(self.translations, self._slopes, i, h, s)
        eps = 1e-30
        for j in range(K):
            for c in range(3):
                rot = self.rotations.astype(np.complex128)
                rot[j, c] += 1j * eps
                keys = np.array([_exp(r) for r in rot])
                if i is None:
                    R, omega = keys[0 if t <= self.times[0] else -1], np.zeros(3)
                else:
                    R, omega = _hermite_rotation(keys, _rotation_controls(self.times, rot), i, h, s)
                arm = (p0 - self.center) @ R.T
                x = self.center + T + arm
                u = V + np.cross(omega, arm)
                dx[j, c], dv[j, c] = x.imag / eps, u.imag / eps
        return dx, dv

    def _interval(self, t: float) -> tuple[int | None, float, float]:
        """(i, h, s) of the interval [t_i, t_{i+1}) holding t, or (None, 0, 0) where the motion holds still."""
        ts = self.times
        if t <= ts[0] or len(ts) == 1 or t >= ts[-1]:
            return None, 0.0, 0.0
        i = int(np.searchsorted(ts, t, side="right")) - 1  # ts[i] <= t < ts[i + 1]
        h = self._h[i]
        return i, h, (t - ts[i]) / h

    def __repr__(self) -> str:
        span = f"t = {self.times[0]:g} s" if len(self.times) == 1 else f"{self.times[0]:g} s to {self.times[-1]:g} s"
        return f"RigidMotion({len(self.times)} keys, {span})"

    # -- interpolation on one interval -------------------------------------------------
    def _translation(self, i: int, h: float, s: float) -> tuple[np.ndarray, np.ndarray]:
        """T and dT/dt of the cubic Hermite interval i at s ∈ [0, 1)."""
        return _hermite(self.translations, self._slopes, i, h, s)

    def _rotation(self, i: int, h: float, s: float) -> tuple[np.ndarray, np.ndarray]:
        """R and the world angular velocity ω of the cumulative Hermite interval i at s ∈ [0, 1)."""
        return _hermite_rotation(self._R, self._a, i, h, s)


def _hermite(ys: np.ndarray, slopes: np.ndarray, i: int, h: float, s: float) -> tuple[np.ndarray, np.ndarray]:
    """The cubic Hermite interval i of keys ``ys`` (K, m) with knot slopes ``slopes`` at s ∈ [0, 1): value, rate."""
    y0, y1 = ys[i], ys[i + 1]
    m0, m1 = slopes[i] * h, slopes[i + 1] * h
    s2, s3 = s * s, s * s * s
    T = (2 * s3 - 3 * s2 + 1) * y0 + (s3 - 2 * s2 + s) * m0 + (3 * s2 - 2 * s3) * y1 + (s3 - s2) * m1
    V = ((6 * s2 - 6 * s) * (y0 - y1) + (3 * s2 - 4 * s + 1) * m0 + (3 * s2 - 2 * s) * m1) / h
    return T, V


def _hermite_rotation(keys: np.ndarray, a: np.ndarray, i: int, h: float, s: float) -> tuple[np.ndarray, np.ndarray]:
    """R and the world angular velocity ω of the cumulative Hermite interval i at s ∈ [0, 1).

    ``keys`` (K, 3, 3) are the key rotations, ``a`` (K − 1, 3, 3) the intervals' control vectors. With
    E_k = exp([a_k] β_k) (each a rotation about a fixed axis, so dE_k/dt = E_k [a_k] β_k'), the product
    rule gives the body rate Ω = E_3ᵀ E_2ᵀ a_1 β_1' + E_3ᵀ a_2 β_2' + a_3 β_3' (Rᵀ[a]R = [Rᵀa]), and ω = R Ω.
    """
    a1, a2, a3 = a[i]
    r = 1.0 - s
    beta = (1.0 - r * r * r, s * s * (3.0 - 2.0 * s), s * s * s)
    dbeta = (3.0 * r * r / h, 6.0 * s * r / h, 3.0 * s * s / h)
    E1, E2, E3 = _exp(a1 * beta[0]), _exp(a2 * beta[1]), _exp(a3 * beta[2])
    R = keys[i] @ E1 @ E2 @ E3
    body = E3.T @ (E2.T @ (a1 * dbeta[0]) + a2 * dbeta[1]) + a3 * dbeta[2]
    return R, R @ body


# -- a pose applied to points: compiled, the one place of each formula ----------------------------
@njit(cache=True, inline="always")
def rotate(R, a0, a1, a2):
    """R a of the vector a = (a0, a1, a2), each row's sum from left to right."""
    return (
        R[0, 0] * a0 + R[0, 1] * a1 + R[0, 2] * a2,
        R[1, 0] * a0 + R[1, 1] * a1 + R[1, 2] * a2,
        R[2, 0] * a0 + R[2, 1] * a1 + R[2, 2] * a2,
    )


@njit(cache=True, inline="always")
def carry(p0, p1, p2, R, T, c):
    """(p, r): the reference point p0 carried by the pose (R, T) about c, and its arm r = R (p0 − c) = p − c − T.

    p = p0 + T + (r − a) with a = p0 − c: that is c + T + R a, and the identity pose returns p0
    bit for bit (r − a = 0 exactly).
    """
    a0, a1, a2 = p0 - c[0], p1 - c[1], p2 - c[2]
    r0, r1, r2 = rotate(R, a0, a1, a2)
    return (p0 + T[0] + (r0 - a0), p1 + T[1] + (r1 - a1), p2 + T[2] + (r2 - a2)), (r0, r1, r2)


@njit(cache=True, inline="always")
def arm(x0, x1, x2, T, c):
    """r = x − T − c: the arm of a world point x about the carried centre c + T."""
    return x0 - T[0] - c[0], x1 - T[1] - c[1], x2 - T[2] - c[2]


@njit(cache=True, inline="always")
def to_body(x0, x1, x2, R, T, c):
    """The reference point c + Rᵀ (x − c − T) of the world point x: the inverse of :func:`carry`.

    Evaluated as x − T + (Rᵀ − I) r with r = :func:`arm`, so that the identity pose gives x − T exactly.
    """
    r0, r1, r2 = arm(x0, x1, x2, T, c)
    return (
        x0 - T[0] + ((R[0, 0] - 1.0) * r0 + R[1, 0] * r1 + R[2, 0] * r2),
        x1 - T[1] + (R[0, 1] * r0 + (R[1, 1] - 1.0) * r1 + R[2, 1] * r2),
        x2 - T[2] + (R[0, 2] * r0 + R[1, 2] * r1 + (R[2, 2] - 1.0) * r2),
    )


@njit(cache=True, inline="always")
def surface_velocity(r0, r1, r2, omega, V):
    """V + ω × r: the velocity of the body point at arm r (:func:`carry`, :func:`arm`)."""
    return (
        V[0] + (omega[1] * r2 - omega[2] * r1),
        V[1] + (omega[2] * r0 - omega[0] * r2),
        V[2] + (omega[0] * r1 - omega[1] * r0),
    )


@njit(cache=True)
def _carry_points(p0, R, T, c, omega, V, x, v):
    """x[k], v[k] = the point p0[k] carried by the pose, and its velocity (:func:`carry`, :func:`surface_velocity`)."""
    for k in range(p0.shape[0]):
        p, r = carry(p0[k, 0], p0[k, 1], p0[k, 2], R, T, c)
        x[k, 0], x[k, 1], x[k, 2] = p
        v[k, 0], v[k, 1], v[k, 2] = surface_velocity(r[0], r[1], r[2], omega, V)


@njit(cache=True)
def _to_body_points(x, R, T, c, out):
    """out[k] = the reference point of the world point x[k] (:func:`to_body`)."""
    for k in range(x.shape[0]):
        out[k, 0], out[k, 1], out[k, 2] = to_body(x[k, 0], x[k, 1], x[k, 2], R, T, c)


@njit(cache=True)
def _surface_velocities(x, T, omega, V, c, out):
    """out[k] = V + ω × (x[k] − T − c): the velocity of the body point at the world point x[k]."""
    for k in range(x.shape[0]):
        r0, r1, r2 = arm(x[k, 0], x[k, 1], x[k, 2], T, c)
        out[k, 0], out[k, 1], out[k, 2] = surface_velocity(r0, r1, r2, omega, V)


@njit(cache=True)
def _rotate_vectors(R, a, out):
    """out[k] = R a[k] (:func:`rotate`)."""
    for k in range(a.shape[0]):
        out[k, 0], out[k, 1], out[k, 2] = rotate(R, a[k, 0], a[k, 1], a[k, 2])


def _float64(a) -> np.ndarray:
    return np.ascontiguousarray(a, dtype=np.float64)


def carry_points(points, pose, center) -> tuple[np.ndarray, np.ndarray]:
    """Reference points (k, 3) carried by ``pose`` = (R, T, ω, V) about ``center``: (positions, velocities).

    p = c + T + R (p0 − c) and dp/dt = V + ω × (p − c − T), each (k, 3), as :meth:`RigidMotion.apply`
    gives them (:func:`carry`, :func:`surface_velocity`).
    """
    R, T, omega, V = (_float64(a) for a in pose)
    p0 = _float64(points)
    x, v = np.empty_like(p0), np.empty_like(p0)
    _carry_points(p0, R, T, _float64(center), omega, V, x, v)
    return x, v


def rotate_vectors(R, vectors) -> np.ndarray:
    """R a of every row a of ``vectors`` (k, 3): directions carried by the rotation R (3, 3) (:func:`rotate`)."""
    a = _float64(vectors)
    out = np.empty_like(a)
    _rotate_vectors(_float64(R), a, out)
    return out


def surface_velocities(x, pose, center) -> np.ndarray:
    """V + ω × (x − c − T) at every world point x (k, 3): the velocity there of the body carried by ``pose``."""
    _, T, omega, V = (_float64(a) for a in pose)
    x = _float64(x)
    out = np.empty_like(x)
    _surface_velocities(x, T, omega, V, _float64(center), out)
    return out


# -- input ----------------------------------------------------------------------------------
def _times(value) -> np.ndarray:
    try:
        ts = np.array(value, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise ValueError(f"RigidMotion: times must be an array of numbers of shape (K,): {exc}") from None
    if ts.ndim != 1:
        raise ValueError(f"RigidMotion: times must have shape (K,), one time per keyframe, got {ts.shape}")
    if len(ts) == 0:
        raise ValueError("RigidMotion: times must hold at least one keyframe, got shape (0,)")
    check._finite(ts, "RigidMotion: times")
    bad = np.diff(ts) <= 0
    if bad.any():
        i = int(np.argmax(bad)) + 1
        raise ValueError(
            f"RigidMotion: times must be strictly increasing, got times[{i}] = {ts[i]:g} "
            f"after times[{i - 1}] = {ts[i - 1]:g}"
        )
    return ts


def _keys(value, name: str, K: int) -> np.ndarray:
    if value is None:
        return np.zeros((K, 3))
    try:
        shape = np.shape(np.array(value, dtype=np.float64))
    except (TypeError, ValueError) as exc:
        raise ValueError(f"RigidMotion: {name} must be an array of numbers of shape ({K}, 3): {exc}") from None
    if shape != (K, 3):
        raise ValueError(f"RigidMotion: {name} must have shape ({K}, 3) like times, got {shape}")
    return check.vectors(value, f"RigidMotion: {name}", count=K)


# -- translation: the clamped cubic spline ------------------------------------------------------
def _clamped_spline_slopes(ts: np.ndarray, ys: np.ndarray) -> np.ndarray:
    """Knot slopes m (K, 3) of the C² cubic spline through (ts, ys) with m_0 = m_{K−1} = 0.

    Continuity of the second derivative at each interior knot i gives, with
    h_j = t_{j+1} − t_j and Δ_j = y_{j+1} − y_j::

        m_{i−1} / h_{i−1} + 2 (1/h_{i−1} + 1/h_i) m_i + m_{i+1} / h_i = 3 (Δ_{i−1} / h_{i−1}² + Δ_i / h_i²)

    a symmetric, strictly diagonally dominant tridiagonal system.
    """
    K = len(ts)
    m = np.zeros(np.shape(ys))
    if K < 3:
        return m
    h = np.diff(ts)
    g = 1.0 / h
    rhs = 3.0 * (np.diff(ys, axis=0) * (g * g)[:, None])
    rhs = rhs[:-1] + rhs[1:]
    bands = np.zeros((3, K - 2))
    bands[0, 1:] = g[1:-1]  # the coefficient of m_{i+1}
    bands[1] = 2.0 * (g[:-1] + g[1:])
    bands[2, :-1] = g[1:-1]  # the coefficient of m_{i−1}
    m[1:-1] = la.solve_banded((1, 1), bands, rhs)
    return m


# -- rotation: the cumulative Hermite curve ----------------------------------------------------
def _rotation_controls(ts: np.ndarray, rotvecs: np.ndarray) -> np.ndarray:
    """The control vectors (a_1, a_2, a_3) of every interval, shape (K − 1, 3, 3)."""
    K = len(ts)
    if K < 2:
        return np.zeros((0, 3, 3))
    q = np.array([_quat(r) for r in rotvecs])
    for i in range(1, K):  # each key's sign closer to the previous one: the short way
        if np.dot(q[i], q[i - 1]).real < 0.0:
            q[i] = -q[i]
    rel = [_qmul(_qconj(q[i]), q[i + 1]) for i in range(K - 1)]  # R_iᵀ R_{i+1}
    h = np.diff(ts)
    rates = np.array([_log(r) for r in rel]) / h[:, None]  # r_i
    w = np.zeros((K, 3), dtype=rates.dtype)
    w[1:-1] = (h[1:, None] * rates[:-1] + h[:-1, None] * rates[1:]) / (h[:-1] + h[1:])[:, None]
    a = np.empty((K - 1, 3, 3), dtype=q.dtype)
    for i in range(K - 1):
        a1, a3 = h[i] * w[i] / 3.0, h[i] * w[i + 1] / 3.0
        middle = _qmul(_qmul(_quat(-a1), rel[i]), _quat(-a3))
        a[i] = a1, _log(middle), a3
    return a


def _quat(r: np.ndarray) -> np.ndarray:
    """The unit quaternion (w, x, y, z) of the rotation vector r: (cos(θ/2), sin(θ/2) r/θ)."""
    theta = np.sqrt(r @ r)  # complex for the complex-step derivatives of key_derivatives: tests on the real part
    half = 0.5 * theta
    k = 0.5 - theta * theta / 48.0 if theta.real < SMALL_ANGLE else np.sin(half) / theta
    return np.concatenate([[np.cos(half)], k * r])


def _qconj(q: np.ndarray) -> np.ndarray:
    return np.array([q[0], -q[1], -q[2], -q[3]])


def _qmul(p: np.ndarray, q: np.ndarray) -> np.ndarray:
    """The Hamilton product p q (the rotation q, then p)."""
    w = p[0] * q[0] - p[1:] @ q[1:]
    return np.concatenate([[w], p[0] * q[1:] + q[0] * p[1:] + np.cross(p[1:], q[1:])])


def _log(q: np.ndarray) -> np.ndarray:
    """The rotation vector of the unit quaternion q, the short way (angle in [0, π])."""
    if q[0].real < 0.0:
        q = -q
    v = q[1:]
    s = np.sqrt(v @ v)
    if s.real < SMALL_ANGLE:  # 2 atan2(s, w) / s = (2 / w)(1 − s² / (3 w²) + …), w ≈ 1
        return (2.0 / q[0]) * (1.0 - s * s / (3.0 * q[0] * q[0])) * v
    angle = np.arctan(s / q[0]) if np.iscomplexobj(q) else np.arctan2(s, q[0])  # w >= 0: the same angle
    return (2.0 * angle / s) * v


def _exp(r: np.ndarray) -> np.ndarray:
    """Rodrigues' formula: exp([r]×) = I + (sin θ / θ) [r]× + (2 sin²(θ/2) / θ²) [r]×², θ = |r|."""
    theta2 = r @ r
    if theta2.real < SMALL_ANGLE * SMALL_ANGLE:
        a = 1.0 - theta2 / 6.0 + theta2 * theta2 / 120.0
        b = 0.5 - theta2 / 24.0 + theta2 * theta2 / 720.0
    else:
        theta = np.sqrt(theta2)
        a = np.sin(theta) / theta
        b = 2.0 * (np.sin(0.5 * theta) / theta) ** 2
    W = np.array([[0.0, -r[2], r[1]], [r[2], 0.0, -r[0]], [-r[1], r[0], 0.0]])
    return np.eye(3) + a * W + b * (W @ W)
