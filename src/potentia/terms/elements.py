"""The element protocol: what a term tells a solver about itself.

A solver that evaluates elements in its own compiled pass (the strand solver,
:mod:`potentia.integrators.strands`) asks each term for them through
:meth:`potentia.Term.elements`, and through nothing else: it reads no private
attribute and recognises no class. A term answers with a tuple of the records
below, each a family of elements that the element kernels of
:mod:`potentia.terms._kernels` evaluate, or with None (the default), in which
case solvers use the term's ``add_forces`` and ``add_jacobians``.

The records hold the term's own arrays, as live views, and its scalars as they
are when asked: a solver asks again on every step, so a stiffness changed
between two steps is seen by the next one on every path. Index arrays are
int64 and parameter arrays float64, one entry per element.

Every record's forces and blocks are exactly those of the kernels named in its
docstring, so a term that returns a record must compute the same forces and
Jacobians in ``add_forces`` and ``add_jacobians`` (the general path).
:func:`potentia.check_term` checks that it does.

Adding a family means adding a record here and its evaluation to the solvers
that take it; a term of the user's own that returns an existing record takes
every path a built-in one takes.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class Elements:
    """Base of the element records.

    Subclasses say which particles each element joins (:meth:`particles`);
    records of elements acting on every particle alone (fields, colliders)
    return None there.
    """

    def particles(self) -> np.ndarray | None:
        """The (m, q) particle indices of the elements, or None for a record acting on every particle.

        Returns
        -------
        (m, q) int64 or None
            Row e lists the particles of element e; None (this base's answer) for a record acting on
            every particle alone.
        """
        return None


@dataclass(frozen=True)
class RadialPairs(Elements):
    """Pairs (k, l) with a radial potential φ(l) and damping along the pair (note §4 and §5).

    With d = p_k − p_l, l = ‖d‖, u = d / l and Δv = v_k − v_l, each pair exerts::

        f_k = −φ'(l) u − kd (u·Δv) u,   f_l = −f_k

    evaluated by ``_kernels.axial_force_at`` and, for its blocks (exact, or with
    ``definite`` the negative semi-definite ones), ``_kernels.axial_blocks_at``.

    Attributes
    ----------
    k, l : (m,) int64
        The particles of each pair.
    profile : int
        The profile of ``_kernels.radial_profile``: ``SPRING`` (p0 = ks, p1 = rest length),
        ``POWER`` (p0 = coefficient, p1 = exponent) or ``TABLE`` (p0 = φ'(l), p1 = φ''(l) at
        the state the record was made for).
    p0, p1 : (m,) float64
        The profile's parameters.
    damping : (m,) float64
        kd (N s/m).
    """

    k: np.ndarray
    l: np.ndarray
    profile: int
    p0: np.ndarray
    p1: np.ndarray
    damping: np.ndarray

    def particles(self) -> np.ndarray:
        """The (m, 2) particle indices of the elements.

        Returns
        -------
        (m, 2) int64
            Row e lists the particles of element e.
        """
        return np.stack([self.k, self.l], axis=1)


@dataclass(frozen=True)
class BendTriples(Elements):
    """Bend triples (p0, p1, p2) of U = k/2 (1 − cos(θ − θ0)) (note §6), a = p1 − p0, b = p2 − p1.

    Forces by ``_bend_kernels.bend_forces_at``; blocks by ``_bend_kernels.bend_blocks_at``
    (exact) or ``_bend_kernels.bend_blocks_gauss_newton_at`` (``definite``).

    Attributes
    ----------
    i0, i1, i2 : (m,) int64
        The triples' particles; i1 is the middle one.
    stiffness : (m,) float64
        k (J).
    cos0, sin0 : (m,) float64
        cos θ0 and sin θ0 of the rest angles (sin θ0 exactly 0 for a straight rest shape).
    """

    i0: np.ndarray
    i1: np.ndarray
    i2: np.ndarray
    stiffness: np.ndarray
    cos0: np.ndarray
    sin0: np.ndarray

    def particles(self) -> np.ndarray:
        """The (m, 3) particle indices of the elements.

        Returns
        -------
        (m, 3) int64
            Row e lists the particles of element e.
        """
        return np.stack([self.i0, self.i1, self.i2], axis=1)


@dataclass(frozen=True)
class SphereContact(Elements):
    """A sphere pushing every particle out: the one-sided spring φ = ks/2 min(r − R, 0)² (note §5).

    r = ‖p − c‖ against the centre c moving at velocity v_c; the damping acts on
    u·(v − v_c). Profile ``CONTACT`` of ``_kernels.axial_force_at`` and ``axial_blocks_at``.

    Attributes
    ----------
    center, velocity : (3,) float64
        c (m) and v_c (m/s) at the system's time.
    radius, stiffness, damping : float
        R (m), ks (N/m), kd (N s/m).
    """

    center: np.ndarray
    velocity: np.ndarray
    radius: float
    stiffness: float
    damping: float


@dataclass(frozen=True)
class PlaneContact(Elements):
    """A static half-space C = n·(p − q) >= 0 pushing every particle: f = −(ks C + kd n·v) n while C < 0.

    Note §5 with a scalar C per particle; ``_kernels.plane_penalty`` and ``plane_element_blocks``.

    Attributes
    ----------
    point, normal : (3,) float64
        q (m) and the unit normal n.
    stiffness, damping : float
        ks (N/m), kd (N s/m).
    """

    point: np.ndarray
    normal: np.ndarray
    stiffness: float
    damping: float


@dataclass(frozen=True)
class ParticleDrag(Elements):
    """Linear drag f_i = −c_i v_i, ∂f_i/∂v_i = −c_i I (``_kernels.drag_at``).

    Attributes
    ----------
    coefficient : (n,) float64
        c_i (kg/s) of every particle.
    """

    coefficient: np.ndarray


@dataclass(frozen=True)
class ParticleForces(Elements):
    """A force on every particle that depends on neither x nor v (uniform gravity's m_i g): no blocks.

    Attributes
    ----------
    force : (n, 3) float64
        f_i (N).
    """

    force: np.ndarray


@dataclass(frozen=True)
class TwistQuads(Elements):
    """Twist quadruples (p0, p1, p2, p3) of U = K/2 r², r = ‖a‖‖b‖ sin(ψ − ψ0) (:class:`~potentia.ElasticRod`).

    a = t0 × t1 and b = t1 × t2 are the curvature binormals at p1 and p2 (t_k the unit
    segments), ψ the dihedral angle from a to b about t1; r = S cos ψ0 − C sin ψ0 with
    C = a·b and S = (a × b)·t1, smooth in the positions. Forces by
    ``_twist_kernels.twist_forces_at``; blocks by ``_twist_kernels.twist_blocks_at``
    (exact, or with ``definite`` the Gauss–Newton blocks −K ∇r ∇rᵀ).

    Attributes
    ----------
    i0, i1, i2, i3 : (m,) int64
        Four consecutive points of a strand.
    stiffness : (m,) float64
        K (J): the twist stiffness per unit r².
    cos0, sin0 : (m,) float64
        cos ψ0 and sin ψ0 of the rest dihedral angles.
    """

    i0: np.ndarray
    i1: np.ndarray
    i2: np.ndarray
    i3: np.ndarray
    stiffness: np.ndarray
    cos0: np.ndarray
    sin0: np.ndarray

    def particles(self) -> np.ndarray:
        """The (m, 4) particle indices of the elements.

        Returns
        -------
        (m, 4) int64
            Row e lists the particles of element e.
        """
        return np.stack([self.i0, self.i1, self.i2, self.i3], axis=1)
