"""One-sided penalty colliders: a plane (a floor) and a sphere (a head, a ball), static or moving.

Each is Witkin's constraint force (note §5) with a scalar C per particle,
active only while C < 0 (penetration)::

    U = ks/2 min(0, C)²,   f = −∇C (ks C + kd dC/dt)   while C < 0

Both act on every particle of the system. Given ``motion=`` (a
:class:`~potentia.motion.RigidMotion`), the collider's rest geometry is carried
by the motion at the system's time t (``system.time``): a rest point g0 is at
g(t) = c + T + R (g0 − c), and the surface moves with the rigid velocity field
v_s(p) = V + ω × (p − c − T) (see :mod:`potentia.motion`). C then depends on t,
and dC/dt = ∂C/∂t + ∇C·v = ∇C·(v − v_s(p)): the damping acts on the velocity
relative to the surface, so a particle carried along with it is not damped.
Since v_s depends on p through ω × p, the exact ∂f/∂p gains −(∂f/∂v) [ω]×.
"""

from __future__ import annotations

import numpy as np

from .. import _validate as check
from ..motion import RigidMotion, carry_points, rotate_vectors, surface_velocities
from . import _kernels as kern
from .base import ElementPartition, Term
from .elements import PlaneContact, SphereContact
from .parameters import SCALAR, PenaltyCoefficients, derivatives_doc, setter_doc, validated, whole


def _motion(value, owner: str) -> RigidMotion | None:
    if value is None or isinstance(value, RigidMotion):
        return value
    raise ValueError(f"{owner}: motion must be a potentia.RigidMotion or None, got {type(value).__name__}")


def _cross_matrix(w: np.ndarray) -> np.ndarray:
    """[w]×, the (3, 3) matrix of v ↦ w × v."""
    return np.array([[0.0, -w[2], w[1]], [w[2], 0.0, -w[0]], [-w[1], w[0], 0.0]])


class _Collider(PenaltyCoefficients, Term):
    """What the two colliders share: coefficients (parameters ``stiffness``, ``damping``), the motion and the clock."""

    _system = None

    def _coefficients(self, stiffness, damping, motion) -> None:
        name = type(self).__name__
        self.stiffness = check.scalar(stiffness, f"{name}: stiffness")
        self.damping = check.scalar(damping, f"{name}: damping")
        for key in ("stiffness", "damping"):
            if getattr(self, key) < 0:
                raise ValueError(f"{name}: {key} = {getattr(self, key):g} must be >= 0")
        #: The :class:`~potentia.motion.RigidMotion` carrying the collider, or None (static).
        self.motion = _motion(motion, name)

    @property
    def has_potential(self) -> bool:
        """False for a damped moving collider: its force at v = 0 damps the surface's own motion, not −∇U."""
        return self.motion is None or self.damping == 0.0

    def _now(self) -> float:
        """The time t (s) to evaluate at: the system's ``time`` (0 before the collider is added to one)."""
        return 0.0 if self._system is None else float(self._system.time)

    def _surface_velocity(self, x: np.ndarray, pose) -> np.ndarray:
        """v_s(p) = V + ω × (p − c − T) of every particle, shape (n, 3), at the pose (R, T, ω, V)."""
        return surface_velocities(x, pose, self.motion.center)


class Plane(_Collider):
    """Half-space collider: C = n·(p − point), pushing particles to the side n points to.

    Static (``motion=None``)::

        f = −(ks C + kd n·v) n   while C < 0;   ∂f/∂p = −ks n nᵀ,   ∂f/∂v = −kd n nᵀ

    Moving: the plane's point and normal are carried by the motion, q(t) = c + T
    + R (point − c) and n(t) = R normal, and the damping acts on the velocity
    relative to the plane's rigid velocity field v_s(p) = V + ω × (p − c − T)::

        C = n·(p − q),   dC/dt = n·(v − v_s(p)),   f = −(ks C + kd dC/dt) n
        ∂f/∂v = −kd n nᵀ,   ∂f/∂p = −ks n nᵀ + kd n (n × ω)ᵀ       while C < 0

    The second term of ∂f/∂p is not symmetric; with ``definite`` it is dropped
    (as the Spring's damping block is), leaving −ks n nᵀ, negative semi-definite.

    Parameters
    ----------
    point : (3,) array, a point on the plane (m), at rest (in the motion's reference frame)
    normal : (3,) array, its normal (normalised here; must be non-zero)
    stiffness : float, ks >= 0 (N/m)
    damping : float, kd >= 0 (N s/m)
    motion : RigidMotion or None
        The plane's prescribed motion, read at the system's ``time``; None: static.

    Attributes
    ----------
    point, normal : (3,) float64, the rest geometry (the geometry itself when static)
    stiffness, damping : float
    motion : RigidMotion or None
    """

    def __init__(self, point, normal, stiffness, damping=0.0, motion=None) -> None:
        self.point = check.vector3(point, "Plane: point")
        normal = check.vector3(normal, "Plane: normal")
        length = np.linalg.norm(normal)
        if length == 0.0:
            raise ValueError("Plane: normal must be non-zero")
        self.normal = normal / length
        self._coefficients(stiffness, damping, motion)

    def bind(self, system) -> None:
        self._all = np.arange(system.n)
        self._system = system

    def _placed(self, pose) -> tuple[np.ndarray, np.ndarray]:
        """The moving plane's point q = c + T + R (point − c) and normal R normal at the pose (R, T, ω, V)."""
        q, _ = carry_points(self.point[None], pose, self.motion.center)  # RigidMotion.apply's arithmetic
        return q[0], rotate_vectors(pose[0], self.normal[None])[0]

    def gap(self, x: np.ndarray) -> np.ndarray:
        """C = n·(p − point) of every particle, shape (n,); negative inside (moving: at the system's time)."""
        if self.motion is None:
            return (x - self.point) @ self.normal
        q, nrm = self._placed(self.motion.at(self._now()))
        return (x - q) @ nrm

    def energy(self, x, v) -> float:
        C = np.minimum(self.gap(x), 0.0)
        return float(0.5 * self.stiffness * np.dot(C, C))

    def add_forces(self, x, v, f) -> None:
        self._penalty_forces(x, v, self.stiffness, self.damping, f)

    def _penalty_forces(self, x, v, ks, kd, f) -> None:
        """The forces at the coefficients (ks, kd), added into f (``_kernels.plane_forces``)."""
        if self.motion is None:
            kern.plane_forces(x, v, self.point, self.normal, ks, kd, f)
            return
        pose = self.motion.at(self._now())
        q, nrm = self._placed(pose)
        kern.plane_forces(x, v - self._surface_velocity(x, pose), q, nrm, ks, kd, f)

    def _coefficients_changed(self) -> None:
        """Nothing is derived from the coefficients: the kernels read them."""

    def add_jacobians(self, x, v, jac, definite) -> None:
        K = np.empty((len(x), 3, 3))
        D = np.empty((len(x), 3, 3))
        if self.motion is None:
            kern.plane_blocks(x, v, self.point, self.normal, self.stiffness, self.damping, K, D)
        else:
            pose = self.motion.at(self._now())
            q, nrm = self._placed(pose)
            kern.plane_blocks(x, v - self._surface_velocity(x, pose), q, nrm, self.stiffness, self.damping, K, D)
            omega = pose[2]
            if not definite and self.damping and omega.any():
                K -= D @ _cross_matrix(omega)  # f(p, v − v_s(p)): ∂v_s/∂p = [ω]×
        jac.add_particle_blocks(self._all, dfdx=K, dfdv=D if self.damping else None)

    def elements(self, x) -> tuple[PlaneContact] | None:
        """A static plane as :class:`~potentia.terms.elements.PlaneContact`; None when it moves.

        A moving plane's surface velocity varies over the plane (ω × r), which the record does not carry:
        solvers then use its ``add_forces`` and ``add_jacobians``.
        """
        if self.motion is not None:
            return None
        return (PlaneContact(self.point, self.normal, float(self.stiffness), float(self.damping)),)


class Sphere(_Collider):
    """Sphere collider keeping particles outside: C = |p − center| − radius.

    The elastic part is the radial potential φ(r) = ks/2 (r − R)² of
    :class:`~potentia.terms.pair.RadialPair`, against the centre, and
    it shares that kernel (a spring of rest length R, pushing only)::

        f = −(ks (r − R) + kd u·(v − v_c)) u,   u = (p − center)/r,   while r < R

    with v_c = 0 when static. Moving, the centre is carried by the motion,
    center(t) = c + T + R (center − c), and the damping acts on the velocity
    relative to the surface, u·(v − v_s(p)) with v_s(p) = V + ω × (p − c − T).
    Since v_s(p) = v_s(center(t)) + ω × (p − center(t)) and u is parallel to
    p − center(t), u·v_s(p) = u·v_c with v_c = v_s(center(t)), the centre's
    velocity: the moving sphere is the static one about a moving anchor, and
    the kernel's blocks (exact, or with ``definite`` the negative semi-definite
    ones without the non-symmetric damping block) are those of the moving sphere.
    A spin of the sphere about its own centre changes neither its surface nor C.

    A particle exactly at the centre feels no force (undefined direction).

    Parameters
    ----------
    center : (3,) array (m), at rest (in the motion's reference frame)
    radius : float, R > 0 (m)
    stiffness : float, ks >= 0 (N/m)
    damping : float, kd >= 0 (N s/m)
    motion : RigidMotion or None
        The sphere's prescribed motion, read at the system's ``time``; None: static.

    Attributes
    ----------
    center : (3,) float64, the rest centre (the centre itself when static)
    radius, stiffness, damping : float
    motion : RigidMotion or None
    """

    def __init__(self, center, radius, stiffness, damping=0.0, motion=None) -> None:
        self.center = check.vector3(center, "Sphere: center")
        self.radius = check.scalar(radius, "Sphere: radius", positive=True)
        self._coefficients(stiffness, damping, motion)
        # the kernels' anchor: the centre and its velocity, (1, 3); a moving sphere's are updated in place
        self._c = self.center.reshape(1, 3) if self.motion is None else self.center.reshape(1, 3).copy()
        self._vc = np.zeros((1, 3))

    def bind(self, system) -> None:
        n = system.n
        self._system = system
        self._all = np.arange(n)
        self._zero = np.zeros(n, dtype=np.int64)
        self._p1 = np.full(n, self.radius)
        self._coefficients_changed()
        self._partition = ElementPartition(np.stack([self._all, np.full(n, -1)], axis=1), n)
        self._no_anchor_force = np.zeros((1, 3))

    def _follow(self) -> None:
        """Move the anchor (centre, velocity) of a moving sphere to the system's time."""
        if self.motion is not None:
            c, vc = self.motion.apply(self.center[None], self._now())
            self._c[...] = c
            self._vc[...] = vc

    def anchor(self) -> tuple[np.ndarray, np.ndarray]:
        """(centre, its velocity), each (3,), at the system's time: the sphere is the static one about them."""
        self._follow()
        return self._c[0], self._vc[0]

    def _coefficients_changed(self) -> None:
        """The kernels' per-particle coefficients (profile CONTACT: φ = ks/2 min(r − R, 0)², damped only inside)."""
        if self._system is not None:
            n = self._system.n
            self._p0, self._kd = np.full(n, self.stiffness), np.full(n, self.damping)

    def _kernel_args(self, x, v, p0=None, kd=None):
        c, vc = self._c, self._vc  # the centre is the collider's own point: no images
        p0 = self._p0 if p0 is None else p0
        kd = self._kd if kd is None else kd
        return x, v, self._all, c, vc, self._zero, kern.OPEN_SPACE, kern.CONTACT, p0, self._p1, kd

    def distance(self, x: np.ndarray) -> np.ndarray:
        """r = |p − center| of every particle, shape (n,) (moving: to the centre at the system's time)."""
        self._follow()
        out = np.empty(len(x))
        kern.element_lengths(x, self._all, self._c, self._zero, kern.OPEN_SPACE, out)
        return out

    def energy(self, x, v) -> float:
        self._follow()
        return kern.radial_energy(x, self._all, self._c, self._zero, kern.OPEN_SPACE, kern.CONTACT, self._p0, self._p1)

    def add_forces(self, x, v, f) -> None:
        self._follow()
        part = self._partition
        kern.axial_forces(*self._kernel_args(x, v), part.order, part.starts, f, self._no_anchor_force, False)

    def _penalty_forces(self, x, v, ks, kd, f) -> None:
        """The forces at the coefficients (ks, kd), added into f (the kernel of :meth:`add_forces`)."""
        self._follow()
        part, n = self._partition, len(x)
        args = self._kernel_args(x, v, np.full(n, ks), np.full(n, kd))
        kern.axial_forces(*args, part.order, part.starts, f, self._no_anchor_force, False)

    def add_jacobians(self, x, v, jac, definite) -> None:
        self._follow()
        K = np.empty((len(x), 3, 3))
        D = np.empty((len(x), 3, 3))
        kern.axial_blocks(*self._kernel_args(x, v), definite, K, D)
        jac.add_particle_blocks(self._all, dfdx=K, dfdv=D if self.damping else None)

    parameters = ("stiffness", "damping", "radius")

    @derivatives_doc(
        """∂f/∂ks, ∂f/∂kd or ∂f/∂R of every particle (note §5, one-sided, C = r − R).

        The stiffness and damping are :class:`~potentia.terms.parameters.PenaltyCoefficients`' (the sphere's own
        force at unit coefficients); while r < R, ∂f/∂R = ks u with u = (p − center)/r, and 0 outside.""",
        ('name : {"stiffness", "damping", "radius"}', "ks (N/m), kd (N s/m) or R (m), scalars."),
        SCALAR,
        ("(1, n, 3) float64", "∂f_i/∂θ (m, m/s or N/m)."),
    )
    def parameter_derivatives(self, name: str, x: np.ndarray, v: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        if name != "radius":
            return super().parameter_derivatives(name, x, v)
        d = x - self.anchor()[0]
        r = np.linalg.norm(d, axis=1)
        inside = (r < self.radius) & (r > kern.COINCIDENT)  # the kernel's CONTACT profile and coincident limit
        return whole(np.where(inside[:, None], self.stiffness * d / np.where(inside, r, 1.0)[:, None], 0.0))

    @setter_doc(
        "Set ``stiffness`` ks (N/m) or ``damping`` kd (N s/m), scalars >= 0, or ``radius`` R (m) > 0.",
        '{"stiffness", "damping", "radius"}',
        ("float", "The new value."),
        "out of range or not finite",
    )
    def set_parameter(self, name: str, values) -> None:
        if name != "radius":
            super().set_parameter(name, values)
            return
        self.radius = float(validated(self, name, values, positive=True))
        if self._system is not None:
            self._p1 = np.full(self._system.n, self.radius)

    def elements(self, x) -> tuple[SphereContact]:
        """The sphere as :class:`~potentia.terms.elements.SphereContact`, about its centre at the system's time."""
        c, vc = self.anchor()
        return (SphereContact(c, vc, float(self.radius), float(self.stiffness), float(self.damping)),)
