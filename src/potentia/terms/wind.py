"""Linear drag against moving air: a uniform wind plus, optionally, a seeded turbulent gust.

:class:`Wind` is the force f_i = −c_i (v_i − w(x_i, t)) of a particle in air that moves
with the velocity w(x, t) = w0 + u(x, t), and :class:`Gust` is the turbulent part u: a
sum of random divergence-free Fourier modes, smooth in space and time, drawn once from a
seed. The simulated time t is the system's (:attr:`ParticleSystem.time
<potentia.ParticleSystem>`), read at every evaluation.
"""

from __future__ import annotations

import math
import numbers
from typing import TYPE_CHECKING

import numpy as np
from numba import njit, prange

from .. import _validate as check
from . import _kernels as kern
from .base import Term
from .parameters import componentwise, derivatives_doc, per_particle, setter_doc, validated

if TYPE_CHECKING:
    from ..assembly import JacobianAccumulator
    from ..system import ParticleSystem

__all__ = ["Gust", "Wind"]

#: Width of the band of wave numbers and of angular frequencies, in octaves: each mode's
#: |k| is 2π/length_scale times 2^s and its ω is 2π/time_scale times 2^r, s and r uniform
#: in [−BAND/2, BAND/2].
BAND = 1.0


class Gust:
    """A seeded, smooth, divergence-free turbulent velocity field u(x, t) (m/s).

    The field is a sum of ``modes`` travelling plane waves (random Fourier modes)::

        u(x, t) = Σ_j a_j cos(k_j·x − ω_j t + φ_j),        a_j·k_j = 0,

    so that ∇·u = Σ_j −(a_j·k_j) sin(...) = 0 exactly (to rounding), and u is C∞ in x
    and t. Its spatial gradient is analytic::

        ∂u_a/∂x_b = −Σ_j a_{j,a} k_{j,b} sin(k_j·x − ω_j t + φ_j).

    **Construction.** Everything is drawn from ``numpy.random.default_rng(seed)`` when
    the gust is made, so the same arguments give the same field to the bit.

    - Directions: the modes come in triples sharing a random orthonormal frame
      (e1, e2, e3) (uniform over rotations); in a triple the wave vectors lie along
      e1, e2, e3 and the amplitudes along e2, e3, e1, so that Σ â âᵀ = I over each
      triple. A remainder of one or two modes (``modes`` not a multiple of 3) has its
      amplitude along a body diagonal (±1, ±1, ±1)/√3 of random signs and its wave
      vector random, perpendicular to it. Either way every mode is transverse
      (a_j ⊥ k_j) and Σ_j â_{j,a}² = modes/3 for each component a.
    - Spectrum: |k_j| = (2π / length_scale) 2^s_j and ω_j = (2π / time_scale) 2^r_j,
      with s_j, r_j uniform in [−1/2, 1/2] (a band of one octave, :data:`BAND`,
      around each scale); phases φ_j uniform in [0, 2π). Every mode carries the same
      energy: |a_j| = amplitude √(6 / modes).
    - Normalisation: averaged over space and time the cross terms of distinct modes
      vanish and cos² averages to 1/2, so the mean square of component a is
      Σ_j |a_j|² â_{j,a}² / 2 = amplitude² (modes/3) (6/modes) / 2 = amplitude²:
      each component has RMS ``amplitude`` and mean 0.

    Parameters
    ----------
    amplitude : float
        RMS of each component of u, >= 0 (m/s).
    length_scale : float
        Wavelength around which the wave numbers lie, > 0 (m).
    time_scale : float
        Period around which the angular frequencies lie, > 0 (s).
    seed : int
        Seed of the random modes, >= 0.
    modes : int
        Number of Fourier modes, >= 1.

    Attributes
    ----------
    wave_vectors : (modes, 3) float64, k_j (rad/m), read-only.
    frequencies : (modes,) float64, ω_j (rad/s), read-only.
    phases : (modes,) float64, φ_j (rad), read-only.
    amplitudes : (modes, 3) float64, a_j (m/s), read-only.

    Examples
    --------
    >>> import numpy as np
    >>> from potentia.terms.wind import Gust
    >>> g = Gust(amplitude=2.0, length_scale=0.5, time_scale=3.0, seed=7)
    >>> x = np.random.default_rng(0).uniform(0.0, 2.0, (5, 3))
    >>> g.velocity(x, t=1.5).shape, g.gradient(x, t=1.5).shape
    ((5, 3), (5, 3, 3))
    >>> bool(np.abs(np.trace(g.gradient(x, 1.5), axis1=1, axis2=2)).max() < 1e-12)  # ∇·u = 0
    True
    """

    def __init__(
        self, amplitude: float, length_scale: float, time_scale: float, seed: int = 0, modes: int = 32
    ) -> None:
        self.amplitude = check.scalar(amplitude, "Gust: amplitude")
        if self.amplitude < 0:
            raise ValueError(f"Gust: amplitude = {self.amplitude:g} must be >= 0")
        self.length_scale = check.scalar(length_scale, "Gust: length_scale", positive=True)
        self.time_scale = check.scalar(time_scale, "Gust: time_scale", positive=True)
        self.seed = _integer(seed, "Gust: seed", least=0)
        self.modes = _integer(modes, "Gust: modes", least=1)
        rng = np.random.default_rng(self.seed)
        k_hat, a_hat = _directions(rng, self.modes)
        half = 0.5 * BAND
        wave_numbers = (2.0 * np.pi / self.length_scale) * 2.0 ** rng.uniform(-half, half, self.modes)
        self.frequencies = (2.0 * np.pi / self.time_scale) * 2.0 ** rng.uniform(-half, half, self.modes)
        self.phases = rng.uniform(0.0, 2.0 * np.pi, self.modes)
        self.wave_vectors = wave_numbers[:, None] * k_hat
        self.amplitudes = self.amplitude * math.sqrt(6.0 / self.modes) * a_hat
        # ∂u/∂x = Σ_j sin(θ_j) P_j with P_j = −a_j k_jᵀ, (modes, 3, 3)
        self._outer = np.ascontiguousarray(-self.amplitudes[:, :, None] * self.wave_vectors[:, None, :])
        for a in (self.wave_vectors, self.frequencies, self.phases, self.amplitudes, self._outer):
            a.flags.writeable = False

    def _phase_at(self, t: float) -> np.ndarray:
        """ψ_j = φ_j − ω_j t, (modes,): the phase of each mode at x = 0."""
        return self.phases - self.frequencies * t

    def velocity(self, x, t: float) -> np.ndarray:
        """The gust u(x, t) at points ``x``.

        Parameters
        ----------
        x : (k, 3) array, positions (m); a single point (3,) gives a (3,) result.
        t : float, time (s).

        Returns
        -------
        (k, 3) float64, u (m/s).
        """
        pts, single = _points(x, "Gust.velocity: x")
        t = check.scalar(t, "Gust.velocity: t")
        out = np.empty_like(pts)
        _velocity_kernel(pts, self.wave_vectors, self._phase_at(t), self.amplitudes, out)
        return out[0] if single else out

    def gradient(self, x, t: float) -> np.ndarray:
        """The spatial gradient of the gust, ``gradient[i, a, b]`` = ∂u_a/∂x_b at x_i.

        ∂u_a/∂x_b = −Σ_j a_{j,a} k_{j,b} sin(k_j·x − ω_j t + φ_j) (exact); its trace,
        ∇·u, vanishes to rounding.

        Parameters
        ----------
        x : (k, 3) array, positions (m); a single point (3,) gives a (3, 3) result.
        t : float, time (s).

        Returns
        -------
        (k, 3, 3) float64 (1/s).
        """
        pts, single = _points(x, "Gust.gradient: x")
        t = check.scalar(t, "Gust.gradient: t")
        out = np.empty((pts.shape[0], 3, 3))
        _gradient_kernel(pts, self.wave_vectors, self._phase_at(t), self._outer, _ONE, out)
        return out[0] if single else out

    def __repr__(self) -> str:
        return (
            f"Gust(amplitude={self.amplitude:g}, length_scale={self.length_scale:g}, "
            f"time_scale={self.time_scale:g}, seed={self.seed}, modes={self.modes})"
        )


class Wind(Term):
    """Linear drag against moving air, f_i = −c_i (v_i − w(x_i, t)) (dissipative: no potential).

    The air moves with w(x, t) = w0 + u(x, t): the mean wind w0 and, with ``gust``, the
    turbulence u of a :class:`Gust`, at the system's time t (``system.time``, read at each
    evaluation). The derivatives are::

        ∂f_i/∂v_i = −c_i I,        ∂f_i/∂x_i = c_i ∂w/∂x (x_i, t) = c_i ∇u(x_i, t).

    ∂f/∂x is not symmetric in general (∇u is not), and it is neither negative nor
    positive definite. With ``definite=True`` (what implicit integrators ask for) the
    term gives only ∂f/∂v = −c I, symmetric negative semi-definite, and drops ∂f/∂x:
    this is what the wind's x-dependence costs implicit Euler, which then sees the
    change of the gust over a step's displacement only at the next step (explicitly).
    That is harmless while h² c |∇u| / m ≪ 1, with |∇u| ~ amplitude 2π / length_scale,
    and loses accuracy when particles cross a length scale in a few steps. Without a
    gust ∂f/∂x = 0 and nothing is dropped.

    A particle moving with the air, v_i = w(x_i, t), feels no force; a free particle of
    mass m in uniform wind relaxes to it as v(t) = w0 + (v0 − w0) e^{−c t / m}.

    Parameters
    ----------
    velocity : (3,) array
        Mean wind w0 (m/s).
    coefficient : float or (n,) array
        Drag coefficient c >= 0 (kg/s), one for all particles or one each.
    gust : Gust or None
        Turbulence added to w0 (default: none, a uniform wind).

    Examples
    --------
    >>> import numpy as np
    >>> import potentia as pt
    >>> from potentia.terms.wind import Gust, Wind
    >>> s = pt.ParticleSystem(np.zeros((1, 3)), masses=0.01)
    >>> _ = s.add(Wind((3.0, 0.0, 0.0), coefficient=0.02))
    >>> s.forces()  # at rest in a 3 m/s wind: c w0
    array([[0.06, 0.  , 0.  ]])
    >>> g = pt.ParticleSystem(np.random.default_rng(1).uniform(0, 1, (4, 3)))
    >>> _ = g.add(Wind((1.0, 0.0, 0.0), 0.5, gust=Gust(1.0, length_scale=1.0, time_scale=2.0)))
    >>> g.time = 0.7
    >>> pt.check_derivatives(g).ok
    True
    """

    has_potential = False
    parameters = ("coefficient", "velocity")

    def __init__(self, velocity, coefficient, gust: Gust | None = None) -> None:
        self.velocity = _wind_velocity(velocity)
        if np.ndim(coefficient) == 0:  # a scalar can be checked now; an array needs the particle count
            check.coefficient(coefficient, "Wind: coefficient", 1)
        self._value = coefficient
        self.coefficient: np.ndarray | None = None
        if gust is not None and not isinstance(gust, Gust):
            raise ValueError(f"Wind: gust must be a Gust or None, got {type(gust).__name__}")
        self.gust = gust
        self._system: ParticleSystem | None = None

    def bind(self, system: ParticleSystem) -> None:
        n = system.n
        self._system = system
        self._all = np.arange(n)
        self._coefficients(check.coefficient(self._value, "Wind: coefficient", n))

    def _coefficients(self, c: np.ndarray) -> None:
        self.coefficient = c
        self._D = -c[:, None, None] * np.eye(3)  # ∂f/∂v, (n, 3, 3), the same every step

    @property
    def time(self) -> float:
        """The time t (s) at which the term is evaluated: its system's ``time``."""
        if self._system is None:
            raise ValueError("Wind: the term is not in a system yet (ParticleSystem.add it first)")
        return float(self._system.time)

    def air_velocity(self, x, t: float | None = None) -> np.ndarray:
        """w(x, t) = w0 + u(x, t), the velocity of the air at points ``x`` (k, 3), shape (k, 3) (m/s).

        ``t`` defaults to the system's time; without a gust, w = w0 everywhere.
        """
        pts, single = _points(x, "Wind.air_velocity: x")
        if self.gust is None:
            w = np.broadcast_to(self.velocity, pts.shape).copy()
        else:
            w = self.gust.velocity(pts, self.time if t is None else t) + self.velocity
        return w[0] if single else w

    def energy(self, x: np.ndarray, v: np.ndarray) -> float:
        return 0.0

    def add_forces(self, x: np.ndarray, v: np.ndarray, f: np.ndarray) -> None:
        self._forces(x, v, self.coefficient, f)

    def _forces(self, x: np.ndarray, v: np.ndarray, c: np.ndarray, f: np.ndarray) -> None:
        """Add c_i (w(x_i, t) − v_i) into f, for the coefficients c (n,)."""
        if self.gust is None:
            _uniform_forces(v, self.velocity, c, f)
        else:
            rel = self.gust.velocity(x, self.time)  # u(x, t), then w − v = w0 + u − v
            rel += self.velocity
            rel -= v
            kern.add_scaled_rows(f, c, rel)

    @derivatives_doc(
        """∂f/∂c or ∂f/∂w0: ∂f_i/∂c_i = w(x_i, t) − v_i, the wind's own force at c = 1, and ∂f_i/∂w0 = c_i I.""",
        ('name : {"coefficient", "velocity"}', "c (kg/s), one per particle, or the mean wind w0 (m/s), three entries."),
        ("(n, 1) or (3, n) int64", "Particle i for entry i of c; every particle for each component of w0."),
        (
            "(n, 1, 3) or (3, n, 3) float64",
            "The air's velocity relative to the particle, w(x_i, t) − v_i (m/s), or c_i e_a (kg/s).",
        ),
    )
    def parameter_derivatives(self, name: str, x: np.ndarray, v: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        self._check_parameter(name)
        if self.coefficient is None:
            raise ValueError("Wind: the term is not in a system yet (ParticleSystem.add it first)")
        if name == "velocity":
            return componentwise(self.coefficient)
        f = np.zeros_like(x)
        self._forces(x, v, np.ones(x.shape[0]), f)
        return per_particle(f)

    @setter_doc(
        "Set ``coefficient`` c (kg/s), (n,) >= 0 (once in a system), or ``velocity`` w0 (m/s), (3,).",
        '{"coefficient", "velocity"}',
        ("(n,) or (3,) array_like", "The new values."),
    )
    def set_parameter(self, name: str, values) -> None:
        self._check_parameter(name)
        if name == "velocity":
            self.velocity = validated(self, name, values, signed=True)
        else:
            self._coefficients(validated(self, name, values))

    def add_jacobians(self, x: np.ndarray, v: np.ndarray, jac: JacobianAccumulator, definite: bool) -> None:
        if self.gust is None or definite:
            jac.add_particle_blocks(self._all, dfdv=self._D)
            return
        g = self.gust
        K = np.empty((x.shape[0], 3, 3))
        _gradient_kernel(x, g.wave_vectors, g._phase_at(self.time), g._outer, self.coefficient, K)
        jac.add_particle_blocks(self._all, dfdx=K, dfdv=self._D)

    def __repr__(self) -> str:
        w = ", ".join(f"{c:g}" for c in self.velocity)
        return f"Wind(velocity=({w}){', gusty' if self.gust is not None else ''})"


# -- construction and validation --------------------------------------------------------


def _directions(rng: np.random.Generator, m: int) -> tuple[np.ndarray, np.ndarray]:
    """Unit wave directions k̂ and transverse unit amplitudes â, both (m, 3), Σ_j â_{j,a}² = m/3."""
    groups, rest = divmod(m, 3)
    e1 = _unit(rng.standard_normal((groups, 3)))
    e2 = rng.standard_normal((groups, 3))
    e2 = _unit(e2 - np.sum(e2 * e1, axis=1, keepdims=True) * e1)
    e3 = np.cross(e1, e2)
    k_hat = np.stack([e1, e2, e3], axis=1).reshape(-1, 3)  # triple g: e1, e2, e3
    a_hat = np.stack([e2, e3, e1], axis=1).reshape(-1, 3)  # ... with amplitudes along e2, e3, e1
    diagonal = rng.choice([-1.0, 1.0], size=(rest, 3)) / math.sqrt(3.0)
    other = rng.standard_normal((rest, 3))
    other = _unit(other - np.sum(other * diagonal, axis=1, keepdims=True) * diagonal)
    return np.concatenate([k_hat, other]), np.concatenate([a_hat, diagonal])


def _unit(a: np.ndarray) -> np.ndarray:
    return a / np.linalg.norm(a, axis=1, keepdims=True)


def _integer(value, name: str, *, least: int) -> int:
    if isinstance(value, bool) or not isinstance(value, numbers.Integral):
        raise ValueError(f"{name} must be an integer, got {value!r}")
    if value < least:
        raise ValueError(f"{name} = {value} must be >= {least}")
    return int(value)


def _wind_velocity(value) -> np.ndarray:
    try:
        arr = np.array(value, dtype=np.float64)
    except (TypeError, ValueError):
        raise ValueError(f"Wind: velocity must be three finite numbers (m/s), got {_short(value)}") from None
    if arr.shape != (3,):
        raise ValueError(f"Wind: velocity must be three finite numbers (m/s), got shape {arr.shape}")
    if not np.isfinite(arr).all():
        i = int(np.argmax(~np.isfinite(arr)))
        raise ValueError(f"Wind: velocity must be three finite numbers (m/s), got velocity[{i}] = {arr[i]}")
    return arr


def _short(value) -> str:
    text = " ".join(repr(value).split())
    return text if len(text) <= 60 else text[:57] + "..."


def _points(x, name: str) -> tuple[np.ndarray, bool]:
    """``x`` as a C-contiguous float64 (k, 3) array (no copy when it is one), and whether it was one point."""
    try:
        arr = np.asarray(x, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise ValueError(f"{name} must be an array of numbers of shape (k, 3): {exc}") from None
    single = arr.shape == (3,)
    if single:
        arr = arr.reshape(1, 3)
    if arr.ndim != 2 or arr.shape[1] != 3:
        raise ValueError(f"{name} must have shape (k, 3) or (3,), got {arr.shape}")
    if not np.isfinite(arr).all():
        i, a = (int(j) for j in np.argwhere(~np.isfinite(arr))[0])
        raise ValueError(f"{name}[{i}, {a}] = {arr[i, a]} is not finite")
    return np.ascontiguousarray(arr), single


_ONE = np.ones(1)  # the scale of a bare gust gradient


# -- kernels -----------------------------------------------------------------------------
#
# Every kernel walks the points in chunks of CHUNK (one chunk per parallel task), copies a
# chunk's coordinates into contiguous columns, and then, mode after mode, updates every
# point of the chunk. That inner loop over points carries no dependency from one point to
# the next, so the compiler vectorises it (the modes are still summed in order for every
# point: the same bits whatever the chunk or thread). It needs a cosine and a sine it can
# inline and vectorise, which libm's are not: _cos_sin below.

#: Points per parallel task.
CHUNK = 256
#: π/2 = PIO2_1 + PIO2_2 + PIO2_3 (Cody–Waite): PIO2_1 and PIO2_2 hold 30 significant bits
#: each, so that n·PIO2_1 and n·PIO2_2 are exact for |n| < 2^23 (|θ| < 1.3e7), and the
#: reduced argument r = θ − n π/2 is accurate to ~1e-16 + |θ| 1e-35.
PIO2_1 = 1.570796325802803
PIO2_2 = 9.920935791635221e-10
PIO2_3 = 5.170182981794105e-19
TWO_OVER_PI = 0.6366197723675814
# Taylor coefficients (−1)^k / (2k+1)! and (−1)^k / (2k)!, exactly rounded (m! is exact in
# float64 up to 18!). On |r| <= π/4 the first omitted terms, r^17/17! and r^18/18!, are
# below 5e-17 and 3e-18.
_S = [(-1.0) ** k / math.factorial(2 * k + 1) for k in range(1, 8)]
_C = [(-1.0) ** k / math.factorial(2 * k) for k in range(1, 9)]
SIN1, SIN2, SIN3, SIN4, SIN5, SIN6, SIN7 = _S
COS1, COS2, COS3, COS4, COS5, COS6, COS7, COS8 = _C


@njit(cache=True, inline="always")
def _cos_sin(theta):
    """(cos θ, sin θ), to within a few units in the last place for |θ| < 1e7, branch-free."""
    n = math.floor(theta * TWO_OVER_PI + 0.5)
    r = ((theta - n * PIO2_1) - n * PIO2_2) - n * PIO2_3  # |r| <= π/4 (+ rounding)
    z = r * r
    sr = r + r * z * (SIN1 + z * (SIN2 + z * (SIN3 + z * (SIN4 + z * (SIN5 + z * (SIN6 + z * SIN7))))))
    cr = 1.0 + z * (COS1 + z * (COS2 + z * (COS3 + z * (COS4 + z * (COS5 + z * (COS6 + z * (COS7 + z * COS8)))))))
    q = n - 4.0 * math.floor(0.25 * n)  # the quadrant, 0 to 3: θ = r + q π/2 (mod 2π)
    odd = (q == 1.0) | (q == 3.0)
    c = sr if odd else cr
    s = cr if odd else sr
    c = -c if (q == 1.0) | (q == 2.0) else c
    s = -s if q >= 2.0 else s
    return c, s


@njit(cache=True, parallel=True)
def _velocity_kernel(x, K, psi, A, out):
    """out[i] = Σ_j A[j] cos(K[j]·x[i] + psi[j])."""
    n, m = x.shape[0], K.shape[0]
    for chunk in prange((n + CHUNK - 1) // CHUNK):
        lo = chunk * CHUNK
        b = min(n, lo + CHUNK) - lo
        px, py, pz = np.empty(b), np.empty(b), np.empty(b)
        u0, u1, u2 = np.zeros(b), np.zeros(b), np.zeros(b)
        for i in range(b):
            px[i], py[i], pz[i] = x[lo + i, 0], x[lo + i, 1], x[lo + i, 2]
        for j in range(m):
            k0, k1, k2, p = K[j, 0], K[j, 1], K[j, 2], psi[j]
            a0, a1, a2 = A[j, 0], A[j, 1], A[j, 2]
            for i in range(b):
                c, _ = _cos_sin(k0 * px[i] + k1 * py[i] + k2 * pz[i] + p)
                u0[i] += a0 * c
                u1[i] += a1 * c
                u2[i] += a2 * c
        for i in range(b):
            out[lo + i, 0], out[lo + i, 1], out[lo + i, 2] = u0[i], u1[i], u2[i]


@njit(cache=True, parallel=True)
def _gradient_kernel(x, K, psi, P, scale, out):
    """out[i] = scale[i] Σ_j sin(K[j]·x[i] + psi[j]) P[j] (a scale of length 1 serves every point)."""
    n, m = x.shape[0], K.shape[0]
    per_point = scale.shape[0] > 1
    for chunk in prange((n + CHUNK - 1) // CHUNK):
        lo = chunk * CHUNK
        b = min(n, lo + CHUNK) - lo
        px, py, pz = np.empty(b), np.empty(b), np.empty(b)
        g = np.zeros((9, b))
        for i in range(b):
            px[i], py[i], pz[i] = x[lo + i, 0], x[lo + i, 1], x[lo + i, 2]
        for j in range(m):
            k0, k1, k2, p = K[j, 0], K[j, 1], K[j, 2], psi[j]
            q0, q1, q2 = P[j, 0, 0], P[j, 0, 1], P[j, 0, 2]
            q3, q4, q5 = P[j, 1, 0], P[j, 1, 1], P[j, 1, 2]
            q6, q7, q8 = P[j, 2, 0], P[j, 2, 1], P[j, 2, 2]
            for i in range(b):
                _, s = _cos_sin(k0 * px[i] + k1 * py[i] + k2 * pz[i] + p)
                g[0, i] += q0 * s
                g[1, i] += q1 * s
                g[2, i] += q2 * s
                g[3, i] += q3 * s
                g[4, i] += q4 * s
                g[5, i] += q5 * s
                g[6, i] += q6 * s
                g[7, i] += q7 * s
                g[8, i] += q8 * s
        for i in range(b):
            cs = scale[lo + i] if per_point else scale[0]
            for a in range(3):
                for d in range(3):
                    out[lo + i, a, d] = cs * g[3 * a + d, i]


@njit(cache=True, parallel=True)
def _uniform_forces(v, w0, c, f):
    """f[i] += c[i] (w0 − v[i])."""
    for i in prange(v.shape[0]):
        for r in range(3):
            f[i, r] += c[i] * (w0[r] - v[i, r])


@njit(cache=True)
def _cos_sin_array(theta):
    """(cos θ, sin θ) of an array by :func:`_cos_sin`, for the tests."""
    c, s = np.empty_like(theta), np.empty_like(theta)
    for i in range(theta.size):
        c[i], s[i] = _cos_sin(theta[i])
    return c, s
