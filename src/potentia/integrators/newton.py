"""Converged backward Euler: Newton's method on the step's own equations.

The linearised step of :class:`~.implicit.ImplicitEuler` (NOTES.md, "Baraff & Witkin 1998, linearised
backward Euler") solves the backward-Euler equations once, linearised at the step's start. With
``newton_tol`` set, the step solves them exactly instead. For the free degrees of freedom F::

    R(v1) = M (v1 − v0) − h f(x1, v1, t1) = 0,    x1 = x0 + h v1

Fixed particles keep x1 = x0, v1 = 0; driven ones are at their motion's state at t1 (where the
simulator puts them after the step). Newton's method starts from the linearised step, which is one
solve, and corrects it with::

    A δ = −R(v1),    A = M − h D − h² K at (x1, v1),    v1 ← v1 + δ,    x1 = x0 + h v1

on F (the fixed rows of A are the identity and their δ is 0), until ‖R_F‖ ≤ newton_tol · (‖M v0‖_F +
h ‖f(x0, v0, t1)‖_F), the step's momentum scale (kg m/s), and raises
:class:`~potentia.errors.SolverError` when ``max_newton`` corrections do not get there.

**Which matrix.** The general path uses the exact Jacobians (``definite=False``), so its iteration is
Newton's and converges quadratically; the matrix may then be indefinite or non-symmetric, and
``ImplicitEuler.solve`` takes the sparse LU factorisation for it. The strand solver needs a symmetric
positive definite band, so where it applies the corrections are made with its definite blocks at the
current iterate (quasi-Newton: the fixed point is the same, the convergence linear at the rate at
which the definite blocks differ from the exact ones, fast when few springs are compressed). The pass
evaluates the residual and the correction together: it solves A δ = h (f(x1, v1) + e) with the extra
force e = −M (v1 − v0) / h and no h K v term (``StrandPlan.step(..., at=, extra_force=)``), so each
iteration costs one linearised step. A correction that shrinks the residual by less than half, or a
strand whose definite matrix fails, hands the rest of the step to the general path's exact Newton.

**Globalised.** Stiff strands at large steps can take the full Newton correction too far; each exact
correction is halved (at most ``HALVINGS`` times) until it lowers ‖R‖, and the residual so evaluated
is the next iteration's.

**Rounding floor.** x1 is known to ε ‖x1‖∞ at best, and the stiffness turns that into a residual of
about ε ‖x1‖∞ ‖(diag A − M) / h‖ (h K times the rounding of x1). For stiff strands nearly at rest
(hair) that exceeds newton_tol times the momentum scale, so the iteration also stops once an exact
correction fails to halve ‖R‖ while ‖R‖ is within ``ROUNDING`` times this floor (estimated from the
last exact correction's matrix): the state is then as converged as double precision lets it be.

**Where it cannot converge.** A damped collider's damping force switches on with a jump where a
particle reaches its surface (the penalty is C¹ in x, but kd u uᵀ Δv is not continuous there), so a
step whose solution would put a particle on the surface while it moves has no exact solution: Newton
then cycles across the surface at the jump's residual and the step raises. Hair coming to rest on a
damped head sphere at dt = 1/240 s does this (``benchmarks/gradients.py``); a smaller dt, an undamped
collider, or the linearised step (``newton_tol=None``) avoids it.
"""

from __future__ import annotations

import numpy as np

from ..errors import SolverError

#: A strand-solver correction that leaves more than this fraction of the residual moves the rest of
#: the step to the general path's exact Newton iteration.
STALL = 0.5
#: The rounding floor of the residual is this many times ε ‖x1‖∞ ‖(diag A − M) / h‖ (see the module docstring).
ROUNDING = 16.0
#: Most halvings of a Newton correction in its backtracking line search on ‖R‖.
HALVINGS = 6


def converge(integrator, system, dt: float) -> tuple[np.ndarray, np.ndarray]:
    """(x1, v1) of a converged backward Euler step of ``system`` (see the module docstring).

    Parameters
    ----------
    integrator : ImplicitEuler
        With ``newton_tol`` and ``max_newton`` set; its linearised step is the first iterate.
    system : ParticleSystem
        At the step's start; its ``x`` and ``v`` are not changed, its ``time`` is left at the step's end.
    dt : float
        The step h (s).

    Returns
    -------
    x1, v1 : (n, 3) float64
        The converged state (m, m/s), new arrays.

    Raises
    ------
    SolverError
        If ``max_newton`` corrections leave the relative residual above ``newton_tol``, or a linear
        solve fails.
    """
    x0, v0 = system.x, system.v
    xp, vp = integrator.linearised(system, dt)  # system.time is now t1
    strands = integrator.last_solver == "strands"
    f0 = integrator._plan.f.copy() if strands else system.forces(x0, v0)
    free = ~system.fixed
    m = system.masses[:, None]
    scale = float(np.linalg.norm((m * v0)[free]) + dt * np.linalg.norm(f0[free]))
    tolerance = integrator.newton_tol * scale
    x, v = np.array(xp, dtype=np.float64), np.array(vp, dtype=np.float64)
    if system.has_drives:
        system.prescribe(x, v, system.time)
    previous = np.inf
    residual = np.inf
    R = None  # the residual at (x, v) on the general path, once it is known
    floor = 0.0  # the residual that rounding of x1 leaves, from the last exact correction's matrix
    before = np.inf  # the residual before the last exact correction
    for iteration in range(integrator.max_newton + 1):
        if strands:
            out = integrator._plan.step(system, dt, None, at=(x, v), extra_force=-(m * (v - v0)) / dt)
            if isinstance(out, int):  # a strand whose definite matrix fails here: the exact path takes over
                strands = False
            else:
                residual = dt * float(np.linalg.norm(integrator._plan.f[free]))
                if residual <= tolerance:
                    return _done(integrator, iteration, residual, scale, x, v)
                strands = residual <= STALL * previous
                if iteration == integrator.max_newton:
                    break
                previous = residual
                if strands:
                    v[free] = out[1][free]
                    x[free] = x0[free] + dt * v[free]
                    continue
        if R is None:
            R = _residual(system, x, v, x0, v0, m, free, dt)
            residual = float(np.linalg.norm(R))
        if residual <= tolerance or (residual <= floor and residual > STALL * before):  # converged, or stalled
            return _done(integrator, iteration, residual, scale, x, v)  # at the rounding floor
        if iteration == integrator.max_newton:
            break
        delta, floor = _correction(integrator, system, x, v, R, dt)
        before = residual
        x, v, R, residual = _line_search(system, x, v, delta, R, residual, x0, v0, m, free, dt)
    integrator.last_newton_iterations = integrator.max_newton
    integrator.last_residual = residual / scale if scale else np.inf
    raise SolverError(
        f"Newton's method did not converge in max_newton = {integrator.max_newton} corrections: the relative "
        f"residual is {integrator.last_residual:.2e} > newton_tol = {integrator.newton_tol:g}; try a smaller dt "
        "or a larger max_newton"
    )


def _residual(system, x, v, x0, v0, m, free, dt) -> np.ndarray:
    """R = M (v − v0) − h f(x, v) (n, 3), zero on the fixed rows."""
    R = m * (v - v0) - dt * system.forces(x, v)
    R[~free] = 0.0
    return R


def _line_search(system, x, v, delta, R, residual, x0, v0, m, free, dt):
    """The iterate v + α δ with the first α = 1, 1/2, … (``HALVINGS`` at most) that lowers ‖R‖, and its R."""
    alpha = 1.0
    for halving in range(HALVINGS + 1):
        v_try = v.copy()
        v_try[free] += alpha * delta[free]
        x_try = x.copy()
        x_try[free] = x0[free] + dt * v_try[free]
        R_try = _residual(system, x_try, v_try, x0, v0, m, free, dt)
        r_try = float(np.linalg.norm(R_try))
        if r_try < residual or halving == HALVINGS:
            return x_try, v_try, R_try, r_try
        alpha *= 0.5
    raise AssertionError("unreachable")


def _done(integrator, iteration: int, residual: float, scale: float, x, v):
    integrator.last_newton_iterations = iteration
    integrator.last_residual = residual / scale if scale else 0.0
    return x, v


def _correction(integrator, system, x, v, R, dt) -> np.ndarray:
    """δ (n, 3) of A δ = −R with the exact A = M − h D − h² K at (x, v), zero on the fixed rows; R's rounding floor."""
    K, D = system.jacobians(x, v, definite=False)
    A, diagonal, bandwidth = integrator._matrix(np.repeat(system.masses, 3), K, D, dt, system.fixed)
    del K, D
    b = -R.ravel()
    fixed = np.repeat(system.fixed, 3)
    delta = np.zeros(3 * system.n)
    if diagonal is not None:  # fixed rows decoupled in place: the identity, b = 0 there
        b[fixed] = 0.0
        delta[:] = integrator.solve(A, b, diagonal=diagonal, half_bandwidth=bandwidth)
    else:
        keep = np.flatnonzero(~fixed)
        delta[keep] = integrator.solve(A[keep][:, keep], b[keep])
    delta[fixed] = 0.0
    diagonal = A.diagonal() if diagonal is None else diagonal
    stiffness = np.linalg.norm((diagonal - np.repeat(system.masses, 3))[~fixed]) / dt
    floor = ROUNDING * np.finfo(float).eps * float(np.abs(x).max()) * stiffness
    return delta.reshape(-1, 3), floor
