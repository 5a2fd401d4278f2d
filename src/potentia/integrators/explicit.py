"""Explicit integrators: Euler, symplectic Euler, velocity Verlet, RK4.

All are written for ẋ = v, v̇ = a(x, v, t) = f(x, v, t) / m, in buffers kept
between steps (``out = y + c a`` is :func:`~potentia.integrators.base.axpy`).
An evaluation after the first is made at its own time, with the driven
particles where their motion puts them then (:func:`~potentia.integrators.base.at`).
"""

from __future__ import annotations

from .base import Integrator, at, axpy


class ExplicitEuler(Integrator):
    """Forward Euler: x1 = x0 + h v0, v1 = v0 + h a(x0, v0).

    First order; gains energy on an oscillator (the modulus of 1 + iωh exceeds 1).
    """

    name = "explicit_euler"

    def advance(self, system, dt):
        x, v, n = system.x, system.v, system.n
        a = system.accelerations(x, v, out=self.buffer("a", n))
        x1, v1 = self.buffer("x1", n), self.buffer("v1", n)
        axpy(x1, x, v, dt)
        axpy(v1, v, a, dt)
        return x1, v1


class SymplecticEuler(Integrator):
    """Semi-implicit (symplectic) Euler: v1 = v0 + h a(x0, v0), x1 = x0 + h v1.

    First order, symplectic: energy stays bounded for conservative forces.
    """

    name = "symplectic_euler"

    # The same two updates as ExplicitEuler's, in the other order (x from v1, not v0): that order is the method.

    def advance(self, system, dt):
        x, v, n = system.x, system.v, system.n
        a = system.accelerations(x, v, out=self.buffer("a", n))
        x1, v1 = self.buffer("x1", n), self.buffer("v1", n)
        axpy(v1, v, a, dt)
        axpy(x1, x, v1, dt)
        return x1, v1


class VelocityVerlet(Integrator):
    """Velocity Verlet (second order, symplectic, time-reversible)::

        v½ = v0 + h/2 a(x0, v0),   x1 = x0 + h v½,   v1 = v½ + h/2 a(x1, v½)

    For velocity-dependent forces the second evaluation uses v½.
    """

    name = "verlet"

    def advance(self, system, dt):
        x, v, n = system.x, system.v, system.n
        a = self.buffer("a", n)
        x1, v1 = self.buffer("x1", n), self.buffer("v1", n)
        axpy(v1, v, system.accelerations(x, v, out=a), 0.5 * dt)  # v½, in v1
        axpy(x1, x, v1, dt)
        at(system, x1, v1, system.time + dt)
        axpy(v1, v1, system.accelerations(x1, v1, out=a), 0.5 * dt)
        return x1, v1


class RK4(Integrator):
    """The classical fourth-order Runge–Kutta method.

    On y = (x, v), with F(y) = (v, a(x, v)), a step of h is::

        k1 = F(y),  k2 = F(y + h/2 k1),  k3 = F(y + h/2 k2),  k4 = F(y + h k3)
        y1 = y + h/6 (k1 + 2 k2 + 2 k3 + k4)
    """

    name = "rk4"

    def advance(self, system, dt):
        x, v, n = system.x, system.v, system.n
        acc = system.accelerations
        t0 = system.time
        xs, vs, a = self.buffer("xs", n), self.buffer("vs", n), self.buffer("a", n)
        x1, v1 = self.buffer("x1", n), self.buffer("v1", n)
        # stage 1: k1 = (v, a(x, v)); accumulate y1 = y + h/6 k1 as we go
        acc(x, v, out=a)
        axpy(x1, x, v, dt / 6.0)
        axpy(v1, v, a, dt / 6.0)
        # stage 2: y + h/2 k1
        axpy(xs, x, v, 0.5 * dt)
        axpy(vs, v, a, 0.5 * dt)
        at(system, xs, vs, t0 + 0.5 * dt)
        acc(xs, vs, out=a)
        axpy(x1, x1, vs, dt / 3.0)
        axpy(v1, v1, a, dt / 3.0)
        # stage 3: y + h/2 k2, with k2 = (vs, a)
        axpy(xs, x, vs, 0.5 * dt)
        axpy(vs, v, a, 0.5 * dt)
        at(system, xs, vs, t0 + 0.5 * dt)
        acc(xs, vs, out=a)
        axpy(x1, x1, vs, dt / 3.0)
        axpy(v1, v1, a, dt / 3.0)
        # stage 4: y + h k3
        axpy(xs, x, vs, dt)
        axpy(vs, v, a, dt)
        at(system, xs, vs, t0 + dt)
        acc(xs, vs, out=a)
        axpy(x1, x1, vs, dt / 6.0)
        axpy(v1, v1, a, dt / 6.0)
        return x1, v1
