"""Explicit integrators: Euler, symplectic Euler, velocity Verlet, RK4.

All are written for ẋ = v, v̇ = a(x, v) = f(x, v) / m.
"""

from __future__ import annotations

from .base import Integrator


class ExplicitEuler(Integrator):
    """Forward Euler: x1 = x0 + h v0, v1 = v0 + h a(x0, v0).

    First order; gains energy on an oscillator (|1 + iωh| > 1).
    """

    name = "explicit_euler"

    def advance(self, system, dt):
        x, v = system.x, system.v
        a = system.accelerations(x, v)
        return x + dt * v, v + dt * a


class SymplecticEuler(Integrator):
    """Semi-implicit (symplectic) Euler: v1 = v0 + h a(x0, v0), x1 = x0 + h v1.

    First order, symplectic: energy stays bounded for conservative forces.
    """

    name = "symplectic_euler"

    def advance(self, system, dt):
        x, v = system.x, system.v
        v1 = v + dt * system.accelerations(x, v)
        return x + dt * v1, v1


class VelocityVerlet(Integrator):
    """Velocity Verlet (second order, symplectic, time-reversible)::

        v½ = v0 + h/2 a(x0, v0),   x1 = x0 + h v½,   v1 = v½ + h/2 a(x1, v½)

    For velocity-dependent forces the second evaluation uses v½.
    """

    name = "verlet"

    def advance(self, system, dt):
        x, v = system.x, system.v
        half = v + 0.5 * dt * system.accelerations(x, v)
        x1 = x + dt * half
        return x1, half + 0.5 * dt * system.accelerations(x1, half)


class RK4(Integrator):
    """The classical fourth-order Runge–Kutta method on (x, v)."""

    name = "rk4"

    def advance(self, system, dt):
        acc = system.accelerations
        x, v = system.x, system.v
        k1x, k1v = v, acc(x, v)
        k2x = v + 0.5 * dt * k1v
        k2v = acc(x + 0.5 * dt * k1x, k2x)
        k3x = v + 0.5 * dt * k2v
        k3v = acc(x + 0.5 * dt * k2x, k3x)
        k4x = v + dt * k3v
        k4v = acc(x + dt * k3x, k4x)
        return (
            x + dt / 6.0 * (k1x + 2.0 * k2x + 2.0 * k3x + k4x),
            v + dt / 6.0 * (k1v + 2.0 * k2v + 2.0 * k3v + k4v),
        )
