"""One-sided penalty colliders: a plane (a floor) and a sphere (a head, a ball).

Each is Witkin's constraint force (note §5) with a scalar C per particle,
active only while C < 0 (penetration)::

    U = ks/2 min(0, C)²,   f = −∇C (ks C + kd dC/dt)   while C < 0

Both act on every particle of the system.
"""

from __future__ import annotations

import numpy as np

from .. import _validate as check
from . import _kernels as kern
from .base import ElementPartition, Term


class Plane(Term):
    """Half-space collider: C = n·(p − point), pushing particles to the side n points to.

    f = −(ks C + kd n·v) n while C < 0;  ∂f/∂p = −ks n nᵀ,  ∂f/∂v = −kd n nᵀ.

    Parameters
    ----------
    point : (3,) array, a point on the plane (m)
    normal : (3,) array, its normal (normalised here; must be non-zero)
    stiffness : float, ks >= 0 (N/m)
    damping : float, kd >= 0 (N s/m)
    """

    def __init__(self, point, normal, stiffness, damping=0.0) -> None:
        self.point = check.vector3(point, "Plane: point")
        normal = check.vector3(normal, "Plane: normal")
        length = np.linalg.norm(normal)
        if length == 0.0:
            raise ValueError("Plane: normal must be non-zero")
        self.normal = normal / length
        self.stiffness = check.scalar(stiffness, "Plane: stiffness")
        self.damping = check.scalar(damping, "Plane: damping")
        for name in ("stiffness", "damping"):
            if getattr(self, name) < 0:
                raise ValueError(f"Plane: {name} = {getattr(self, name):g} must be >= 0")

    def bind(self, system) -> None:
        self._all = np.arange(system.n)

    def gap(self, x: np.ndarray) -> np.ndarray:
        """C = n·(p − point) of every particle, shape (n,); negative inside."""
        return (x - self.point) @ self.normal

    def energy(self, x, v) -> float:
        C = np.minimum(self.gap(x), 0.0)
        return float(0.5 * self.stiffness * np.dot(C, C))

    def add_forces(self, x, v, f) -> None:
        kern.plane_forces(x, v, self.point, self.normal, self.stiffness, self.damping, f)

    def add_jacobians(self, x, v, jac, definite) -> None:
        K = np.empty((len(x), 3, 3))
        D = np.empty((len(x), 3, 3))
        kern.plane_blocks(x, v, self.point, self.normal, self.stiffness, self.damping, K, D)
        jac.add_particle_blocks(self._all, dfdx=K, dfdv=D if self.damping else None)


class Sphere(Term):
    """Sphere collider keeping particles outside: C = |p − center| − radius.

    The elastic part is the radial potential φ(r) = ks/2 (r − R)² of
    :class:`~potentia.terms.pair.RadialPair`, against the fixed centre, and
    it shares that kernel (a spring of rest length R, pushing only)::

        f = −(ks (r − R) + kd u·v) u,   u = (p − center)/r,   while r < R

    A particle exactly at the centre feels no force (undefined direction).

    Parameters
    ----------
    center : (3,) array (m)
    radius : float, R > 0 (m)
    stiffness : float, ks >= 0 (N/m)
    damping : float, kd >= 0 (N s/m)
    """

    def __init__(self, center, radius, stiffness, damping=0.0) -> None:
        self.center = check.vector3(center, "Sphere: center")
        self.radius = check.scalar(radius, "Sphere: radius", positive=True)
        self.stiffness = check.scalar(stiffness, "Sphere: stiffness")
        self.damping = check.scalar(damping, "Sphere: damping")
        for name in ("stiffness", "damping"):
            if getattr(self, name) < 0:
                raise ValueError(f"Sphere: {name} = {getattr(self, name):g} must be >= 0")
        self._c = self.center.reshape(1, 3)
        self._vc = np.zeros((1, 3))

    def bind(self, system) -> None:
        n = system.n
        self._all = np.arange(n)
        self._zero = np.zeros(n, dtype=np.int64)
        # profile CONTACT: φ = ks/2 min(r − R, 0)², damping only while inside
        self._p0, self._p1 = np.full(n, self.stiffness), np.full(n, self.radius)
        self._kd = np.full(n, self.damping)
        self._partition = ElementPartition(np.stack([self._all, np.full(n, -1)], axis=1), n)
        self._no_anchor_force = np.zeros((1, 3))

    def _kernel_args(self, x, v):
        return x, v, self._all, self._c, self._vc, self._zero, kern.CONTACT, self._p0, self._p1, self._kd

    def distance(self, x: np.ndarray) -> np.ndarray:
        """r = |p − center| of every particle, shape (n,)."""
        out = np.empty(len(x))
        kern.element_lengths(x, self._all, self._c, self._zero, out)
        return out

    def energy(self, x, v) -> float:
        return kern.radial_energy(x, self._all, self._c, self._zero, kern.CONTACT, self._p0, self._p1)

    def add_forces(self, x, v, f) -> None:
        part = self._partition
        kern.axial_forces(*self._kernel_args(x, v), part.order, part.starts, f, self._no_anchor_force, False)

    def add_jacobians(self, x, v, jac, definite) -> None:
        K = np.empty((len(x), 3, 3))
        D = np.empty((len(x), 3, 3))
        kern.axial_blocks(*self._kernel_args(x, v), definite, K, D)
        jac.add_particle_blocks(self._all, dfdx=K, dfdv=D if self.damping else None)
