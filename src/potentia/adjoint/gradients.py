"""Exact gradients of a simulated motion: the discrete adjoint of converged backward-Euler steps.

A converged step (:mod:`potentia.integrators.newton`; NOTES.md, "Exact gradients through implicit
steps") solves, on the free degrees of freedom F, G = M (v1 − v0) − h f(x1, v1, t1; θ) = 0 with
x1 = x0 + h v1. Its derivative with respect to v1 is the step's own matrix A = M − h D − h² K at the
solution (the exact Jacobians, ``definite=False``), so with λx, λv the loss's total derivatives with
respect to x1, v1, one transposed solve per step,

    Aᵀ μ = λv + h λx    (on F; μ = 0 on fixed and driven particles),

carries them back to the step's start and to the parameters::

    dL/dx0 = λx + h Kᵀ μ  (0 on driven particles, whose x1 is their motion's),    dL/dv0 = M μ,
    dL/dθ += h (∂f/∂θ)ᵀ μ,    dL/dm_i += −μ_i · (v1 − v0)_i + h μ_i · g

(:mod:`potentia.adjoint.parameters` has each parameter's share). The linearised step of
``ImplicitEuler(newton_tol=None)`` freezes K and D at the step's start, so its derivative would need
their derivatives (third derivatives of the energy): gradients refuse it.

The forward run stores its states; with ``checkpoint_every = k`` it stores every k-th, and the backward
sweep runs each stretch of k steps forward again from its checkpoint (Griewank & Walther, *Evaluating
Derivatives*), at the cost of a second forward run. Every stored checkpoint calls
:meth:`ParticleSystem.restart`, so the stretch run again computes the same bits.
"""

from __future__ import annotations

import numbers
from dataclasses import dataclass

import numpy as np
import scipy.linalg as la
import scipy.sparse as sp
import scipy.sparse.linalg as spla

from ..errors import SolverError
from ..integrators.implicit import BANDED_WORK_LIMIT, ImplicitEuler, _half_bandwidth
from ..simulator import Simulator
from .loss import Loss
from .parameters import StepAdjoint, resolve


def gradients(
    simulator: Simulator, steps: int, loss: Loss, parameters, checkpoint_every: int | None = None
) -> list[np.ndarray]:
    """The exact gradient of a loss of a simulated motion with respect to each of ``parameters``.

    Runs ``simulator`` forward from its current state for ``steps`` steps, evaluating ``loss`` at its
    instants, then back through the discrete adjoint of every converged backward-Euler step (this
    module's docstring). The simulator is left at the end of the run, as :meth:`Simulator.run` leaves
    it (its state, time and step count).

    Parameters
    ----------
    simulator : Simulator
        With ``integrator=pt.ImplicitEuler(newton_tol=...)``; the gradients are those of the converged
        steps, to about newton_tol relative (1e-10 gives about 8 digits).
    steps : int
        Steps to run, >= the loss's last instant (``loss.steps()[-1]``).
    loss : Loss
        For instance :class:`PositionLoss`.
    parameters : list
        Each entry one of: ``"positions"``, ``"velocities"`` (the initial state, (n, 3), per m and per
        m/s), ``"masses"`` ((n,), per kg); ``(term, name)`` for one of ``term.parameters``
        (:meth:`Term.parameter_derivatives`); ``(material, name)`` for a field of the
        :class:`StrandMaterial` that built the system through :func:`potentia.strands`;
        ``(motion, "translations")`` or ``(motion, "rotations")`` of a :class:`RigidMotion` that drives
        particles or moves a collider ((K, 3), per m and per rad).
    checkpoint_every : int or None
        None (default): keep every state of the run (2 n 3 floats a step). k >= 1: keep every k-th and
        run the steps between again in the backward sweep (memory of about steps / k + k states).

    Returns
    -------
    list of ndarray
        dL/dθ for each entry of ``parameters``, shaped like it (units of L per unit of θ).

    Raises
    ------
    ValueError
        A parameter the system or the term does not have, a loss whose gradient has the wrong shape,
        a simulator whose integrator is not ``ImplicitEuler(newton_tol=...)``, or bad counts; one line
        naming the argument.
    SimulationError
        If a step fails (Newton's method does not converge in ``max_newton`` corrections, say).

    Examples
    --------
    The gradient of where a damped spring's free end is after 20 steps, with respect to its stiffness,
    against a central difference of two runs:

    >>> import numpy as np
    >>> import potentia as pt
    >>> def run(k):
    ...     s = pt.ParticleSystem([[0.0, 0.0, 0.0], [1.3, 0.0, 0.0]], masses=0.2, fixed=[0])
    ...     spring = s.add(pt.Spring([[0, 1]], stiffness=k, damping=0.5, rest_length=1.0))
    ...     return pt.Simulator(s, 0.01, integrator=pt.ImplicitEuler(newton_tol=1e-13)), spring
    >>> loss = pt.PositionLoss(np.zeros((1, 2, 3)), every=20)
    >>> sim, spring = run(40.0)
    >>> (dk,) = pt.gradients(sim, 20, loss, [(spring, "stiffness")])
    >>> def L(k):
    ...     sim, _ = run(k)
    ...     sim.step(20)
    ...     return loss.value(1, sim.system.x, sim.system.v)
    >>> bool(np.isclose(dk[0], (L(40.0 + 1e-4) - L(40.0 - 1e-4)) / 2e-4, rtol=1e-6))
    True
    """
    return value_and_gradients(simulator, steps, loss, parameters, checkpoint_every)[1]


def value_and_gradients(
    simulator: Simulator, steps: int, loss: Loss, parameters, checkpoint_every: int | None = None
) -> tuple[float, list[np.ndarray]]:
    """(L, gradients): the loss of the run and :func:`gradients`, from one forward and one backward sweep.

    Parameters
    ----------
    simulator, steps, loss, parameters, checkpoint_every
        As for :func:`gradients`.

    Returns
    -------
    value : float
        L of the run.
    gradients : list of ndarray
        As :func:`gradients` returns them.

    Raises
    ------
    ValueError, SimulationError
        As for :func:`gradients`.
    """
    sim = _implicit_simulator(simulator)
    steps = _count(steps, "steps", 1)
    if not isinstance(loss, Loss):
        raise ValueError(f"gradients: loss must be a potentia.Loss (PositionLoss, or a subclass), got "
                         f"{type(loss).__name__}")  # fmt: skip
    instants = loss.steps()
    if instants[-1] > steps:
        raise ValueError(f"gradients: steps = {steps} ends before the loss's last instant, step {instants[-1]} "
                         f"({loss.count} instants every {loss.every} steps)")  # fmt: skip
    instant_of = {int(j): k + 1 for k, j in enumerate(instants)}
    every = steps if checkpoint_every is None else _count(checkpoint_every, "checkpoint_every", 1)
    keep_all = checkpoint_every is None
    system = sim.system
    params = resolve(system, parameters)
    start = _snapshot(sim)
    run = _Run(sim, keep_all, every)
    value = 0.0
    with sim.stepping():
        run.store(0)
        for j in range(1, steps + 1):
            sim.step(1)
            run.store(j)
            if j in instant_of:
                value += float(loss.value(instant_of[j], system.x, system.v))
        end = _snapshot(sim)
        lam_x, lam_v = np.zeros((system.n, 3)), np.zeros((system.n, 3))
        for first in reversed(range(0, steps, every)):
            last = min(first + every, steps)
            states = run.stretch(first, last, start)
            for j in range(last, first, -1):
                x1, v1 = states[j - first]
                if j in instant_of:
                    dx, dv = _loss_gradient(loss, instant_of[j], x1, v1, system.n)
                    lam_x += dx
                    lam_v += dv
                x0, v0 = states[j - first - 1]
                t1 = (start.step_count + j) * sim.dt
                lam_x, lam_v = _back(sim, params, t1, x0, v0, x1, v1, lam_x, lam_v)
        for p in params:
            p.start(lam_x, lam_v)
    _restore(sim, end)
    return value, [p.gradient for p in params]


class _Run:
    """The states of the forward run: all of them, or every ``every``-th and the stretches run again."""

    def __init__(self, sim: Simulator, keep_all: bool, every: int) -> None:
        self.sim, self.keep_all, self.every = sim, keep_all, every
        self.states: dict[int, tuple] = {}

    def store(self, j: int) -> None:
        if self.keep_all:
            self.states[j] = self.sim.system.get_state()
        elif j % self.every == 0:
            self.sim.system.restart()  # the stretch run again from here computes the same bits
            self.states[j] = _snapshot(self.sim)

    def stretch(self, first: int, last: int, start) -> list[tuple[np.ndarray, np.ndarray]]:
        """The states first … last, run again from the checkpoint at ``first`` when only checkpoints are kept."""
        if self.keep_all:
            return [self.states[j] for j in range(first, last + 1)]
        sim = self.sim
        _restore(sim, self.states[first])
        sim.system.restart()
        out = [sim.system.get_state()]
        for _ in range(first, last):
            sim.step(1)
            out.append(sim.system.get_state())
        return out


def _back(sim, params, t1, x0, v0, x1, v1, lam_x, lam_v):
    """The adjoints (dL/dx0, dL/dv0) of one step, its parameters' shares added (the module docstring)."""
    s, h = sim.system, sim.dt
    s.time = t1
    K, D = s.jacobians(x1, v1, definite=False)
    fixed = np.repeat(s.fixed, 3)
    g = (lam_v + h * lam_x).reshape(-1)
    g[fixed] = 0.0
    mu = _transposed_solve(_step_matrix(K, D, np.repeat(s.masses, 3), fixed, h), g)
    mu[fixed] = 0.0
    KT_mu, DT_mu = (K.T @ mu).reshape(-1, 3), (D.T @ mu).reshape(-1, 3)
    del K, D
    mu = mu.reshape(-1, 3)
    a = StepAdjoint(s, h, t1, x0, v0, x1, v1, lam_x, lam_v, mu, KT_mu, DT_mu)
    for p in params:
        p.step(a)
    new_x = lam_x + h * KT_mu
    new_x[s.driven] = 0.0  # a driven particle's x1 is its motion's, whatever its x0
    new_v = s.masses[:, None] * mu
    return new_x, new_v


def _step_matrix(K, D, m3: np.ndarray, fixed: np.ndarray, h: float) -> sp.csr_array:
    """A = M − h D − h² K with the fixed rows and columns replaced by the identity, on K's pattern when D shares it.

    ``ParticleSystem.jacobians`` returns K and D on one pattern holding the diagonal, so A is one new data
    array on K's index arrays (a step's memory is then K, D and that array).
    """
    N = K.shape[0]
    if K.indptr is D.indptr and K.has_canonical_format and D.has_canonical_format:
        pattern, data = K, -(h * h) * K.data - h * D.data
        add_masses = True
    else:  # patterns of their own: the sum's
        pattern = (sp.diags_array(m3) - h * D - (h * h) * K).tocsr()
        pattern.sum_duplicates()
        data, add_masses = pattern.data.copy(), False
    rows = np.repeat(np.arange(N), np.diff(pattern.indptr))
    diagonal = rows == pattern.indices
    if add_masses:
        data[diagonal] += m3[rows[diagonal]]
    data[fixed[rows] | fixed[pattern.indices]] = 0.0
    data[diagonal & fixed[rows]] = 1.0
    A = sp.csr_array((data, pattern.indices, pattern.indptr), shape=K.shape)
    missing = np.setdiff1d(np.arange(N), rows[diagonal])  # rows without a stored diagonal (no term touches them)
    if len(missing):
        A = (A + sp.csr_array((np.where(fixed[missing], 1.0, m3[missing]), (missing, missing)), shape=K.shape)).tocsr()
    return A


def _transposed_solve(A: sp.csr_array, g: np.ndarray) -> np.ndarray:
    """μ with Aᵀ μ = g: banded LU (LAPACK gbsv) while the band is narrow, else SuperLU; A may be indefinite.

    A's CSR arrays read as CSC are Aᵀ, so neither path forms the transpose.
    """
    N = A.shape[0]
    band = _half_bandwidth(A)
    try:
        if N * band**2 <= BANDED_WORK_LIMIT:
            rows = np.repeat(np.arange(N), np.diff(A.indptr))
            ab = np.zeros((2 * band + 1, N))
            ab[band + A.indices - rows, rows] = A.data  # Aᵀ[c, r] = A[r, c] in LAPACK's general band storage
            del rows
            mu = la.solve_banded((band, band), ab, g, check_finite=False)
        else:
            AT = sp.csc_array((A.data, A.indices, A.indptr), shape=A.shape)
            mu = spla.splu(AT, permc_spec="MMD_AT_PLUS_A").solve(g)
    except (la.LinAlgError, RuntimeError) as exc:
        raise SolverError(f"the adjoint's matrix M − h D − h² K is singular ({exc})") from None
    if not np.isfinite(mu).all():
        raise SolverError("the adjoint's solve gave non-finite values: a force or stiffness overflowed")
    return mu


def _loss_gradient(loss: Loss, k: int, x, v, n: int) -> tuple[np.ndarray, np.ndarray]:
    """loss.gradient(k, x, v), checked: two finite (n, 3) arrays, or a ValueError naming the loss."""
    name = type(loss).__name__
    try:
        dx, dv = loss.gradient(k, x, v)
    except (TypeError, ValueError) as exc:
        raise ValueError(f"gradients: loss: {name}.gradient(k, x, v) must return (dL/dx, dL/dv): {exc}") from None
    out = []
    for label, a in (("dL/dx", dx), ("dL/dv", dv)):
        a = np.asarray(a, dtype=np.float64)
        if a.shape != (n, 3):
            raise ValueError(f"gradients: loss: {name}.gradient({k}, x, v) returned {label} of shape {a.shape}; "
                             f"expected ({n}, 3), like x")  # fmt: skip
        if not np.isfinite(a).all():
            raise ValueError(f"gradients: loss: {name}.gradient({k}, x, v) returned a non-finite {label}")
        out.append(a)
    return out[0], out[1]


def _implicit_simulator(sim) -> Simulator:
    if not isinstance(sim, Simulator):
        raise ValueError(f"gradients: simulator must be a potentia.Simulator, got {type(sim).__name__}")
    integrator = sim.integrator
    if not isinstance(integrator, ImplicitEuler):
        name = integrator.name or type(integrator).__name__
        raise ValueError(f"gradients: simulator: its integrator is {name!r}; gradients differentiate converged "
                         "implicit steps: use integrator=pt.ImplicitEuler(newton_tol=1e-10)")  # fmt: skip
    if integrator.newton_tol is None:
        raise ValueError("gradients: simulator: its ImplicitEuler has no newton_tol: the linearised step freezes "
                         "K and D at the step's start, so its exact derivative needs their derivatives (third "
                         "derivatives of the energy), which the adjoint does not have; use "
                         "pt.ImplicitEuler(newton_tol=1e-10)")  # fmt: skip
    return sim


@dataclass
class _State:
    """A simulator's state: x, v (n, 3), time (s), step count and periodic images (n, 3)."""

    x: np.ndarray
    v: np.ndarray
    time: float
    step_count: int
    images: np.ndarray


def _snapshot(sim: Simulator) -> _State:
    s = sim.system
    return _State(s.x.copy(), s.v.copy(), sim.time, sim.step_count, s.images.copy())


def _restore(sim: Simulator, state: _State) -> None:
    s = sim.system
    s.x, s.v = state.x, state.v
    s.images[...] = state.images
    sim.step_count = state.step_count
    sim.time = state.time


def _count(value, name: str, minimum: int) -> int:
    if isinstance(value, bool) or not isinstance(value, numbers.Integral) or value < minimum:
        raise ValueError(f"gradients: {name} must be an integer >= {minimum}, got {value!r}")
    return int(value)
