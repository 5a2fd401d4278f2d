"""The hair bend spring of the note's §6, with rest angles."""

from __future__ import annotations

import numpy as np

from .. import _validate as check
from . import _bend_kernels as bk
from . import _kernels as kern
from .base import ElementPartition, Term
from .elements import BendTriples
from .parameters import derivatives_doc, element_forces, setter_doc, validated

#: The layout of every triple term's parameter derivatives.
TRIPLES = ("(m, 3) int64", "The triples (p0, p1, p2).")


class TripleTerm(Term):
    """Common base of three-particle terms: holds and validates ``triples`` (m, 3), (p0, p1, p2) with p1 the middle.

    Each triple's segments a = p1 − p0 and b = p2 − p1 are minimum images in a periodic box
    (``ParticleSystem(..., box=...)``; ``_kernels.separation``).
    """

    rigid_invariant = True
    _box = kern.OPEN_SPACE

    def __init__(self, triples) -> None:
        self.triples = check.index_tuples(triples, f"{type(self).__name__}: triples", 3)
        self._i = [np.ascontiguousarray(self.triples[:, a]) for a in range(3)]

    @property
    def size(self) -> int:
        """Number of triples m."""
        return self.triples.shape[0]

    def bind(self, system) -> None:
        check.indices_in_range(self.triples, f"{self.label}: triples", system.n)
        self._partition = ElementPartition(self.triples, system.n)
        self._box = kern.image_box(system.box)


class BendSpring(TripleTerm):
    """Bend spring U = k/2 (1 − cos(θ − θ0)) on triples, a = p1 − p0, b = p2 − p1 (note §6).

    θ is the angle between the segments, cos θ = â·b̂ and sin θ = ‖â × b̂‖.
    With the default θ0 = 0 this is the note's §6 hair bend spring
    U = k/2 (1 − â·b̂) ≈ k θ²/4 near straight, so the angular stiffness is
    k/2 per radian² there (see the Theory page, :doc:`/theory/bending`), and the forces are the note's::

        f0 = −k/(2‖a‖) (b̂ − (â·b̂) â),   f2 = k/(2‖b‖) (â − (â·b̂) b̂),   f1 = −f0 − f2

    A rest angle θ0 > 0 (a curly strand's rest shape, see :meth:`at_rest`)
    writes U = k/2 (1 − cos θ cos θ0 − sin θ sin θ0), a function of c = â·b̂
    alone; forces and Jacobian follow from dU/dc and d²U/dc² by the chain
    rule (``_bend_kernels.bend_weights``). Only the angle is held, not the plane
    of the bend: turning the triple about a segment costs nothing. For
    θ0 > 0 the energy has a cone at θ = 0 and θ = π, where its gradient has
    no direction; there (sin θ <= 1e-8) the sin θ0 part is dropped.

    The Jacobian is the exact Hessian (``_bend_kernels.bend_blocks``), indefinite
    for a triple away from its rest angle. With ``definite=True`` it is the
    Gauss–Newton part of U written as a sum of squares
    (``_bend_kernels.bend_blocks_gauss_newton``): negative semi-definite, and exact
    at the rest angle. A triple with a zero-length segment exerts no force.

    Parameters
    ----------
    triples : (m, 3) int array
        (p0, p1, p2) of each bend element; p1 is the middle point.
    stiffness : float or (m,) array
        k >= 0 (J); the angular stiffness near straight is k/2 per rad².
    rest_angles : float or (m,) array, optional
        θ0 in [0, π] (rad), default 0 (straight).

    Raises
    ------
    ValueError
        If ``triples`` is not an (m, 3) array of indices, ``stiffness`` is negative or not finite, or a
        rest angle is outside [0, π].

    Examples
    --------
    A triple bent by 90° at rest exerts no force there:

    >>> import potentia as pt
    >>> x = [[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [1.0, 1.0, 0.0]]
    >>> s = pt.ParticleSystem(x)
    >>> bend = s.add(pt.BendSpring.at_rest([[0, 1, 2]], 1.0, x))
    >>> float(bend.rest_angles[0].round(6)), float(abs(s.forces()).max()) < 1e-15
    (1.570796, True)
    """

    rest_parameters = ("rest_angles",)
    parameters = ("stiffness", "rest_angles")

    def __init__(self, triples, stiffness, rest_angles=0.0) -> None:
        super().__init__(triples)
        self.stiffness = check.coefficient(stiffness, "BendSpring: stiffness", self.size)
        self._set_angles(rest_angles)

    def _set_angles(self, rest_angles) -> None:
        theta0 = check.coefficient(rest_angles, "BendSpring: rest_angles", self.size)
        above = theta0 > np.pi
        if above.any():
            i = int(np.argmax(above))
            raise ValueError(f"BendSpring: rest_angles[{i}] = {theta0[i]:g} must be in [0, π] (radians)")
        self.rest_angles = theta0
        self._cos0 = np.cos(theta0)
        self._sin0 = np.where(theta0 == 0.0, 0.0, np.sin(theta0))  # exactly 0 selects the §6 form
        for a in (self.rest_angles, self._cos0, self._sin0):
            a.flags.writeable = False

    @classmethod
    def at_rest(cls, triples, stiffness, positions) -> BendSpring:
        """A bend spring whose rest angles are those of ``positions``: its rest shape.

        Parameters
        ----------
        triples : (m, 3) int array
            (p0, p1, p2) of each bend element; p1 is the middle point.
        stiffness : float or (m,) array
            k >= 0 (J).
        positions : (n, 3) array of float
            The rest shape (m); the rest angle of each triple is its angle there.

        Returns
        -------
        BendSpring
            The spring, at rest in ``positions``.

        Raises
        ------
        ValueError
            If an argument is of the wrong shape, an index is out of range, or ``stiffness`` is negative.
        """
        triples = check.index_tuples(triples, "BendSpring: triples", 3)
        x = check.vectors(positions, "BendSpring: positions")
        check.indices_in_range(triples, "BendSpring: triples", len(x))
        c, s = np.empty(len(triples)), np.empty(len(triples))
        bk.bend_angles(x, *[np.ascontiguousarray(triples[:, a]) for a in range(3)], kern.OPEN_SPACE, c, s)
        return cls(triples, stiffness, np.arctan2(s, c))

    @derivatives_doc(
        """∂f/∂k or ∂f/∂θ0 of every triple (note §6).

        The forces f = k/2 (cos θ0 ∇c + sin θ0 ∇s) are linear in k: ∂f/∂k is the triple's own force
        (``_bend_kernels.bend_forces``) at k = 1; ∂f/∂θ0 is ``_bend_kernels.bend_rest_derivatives``.""",
        ('name : {"stiffness", "rest_angles"}', "k (J) or θ0 (rad)."),
        TRIPLES,
        ("(m, 3, 3) float64", "D[e, α] = ∂f_α/∂θ_e on the triple's particles (N/J or N/rad)."),
    )
    def parameter_derivatives(self, name: str, x: np.ndarray, v: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        self._check_parameter(name)
        if name == "stiffness":
            one = np.ones(self.size)

            def add(xg, vg, cols, order, starts, f):
                bk.bend_forces(xg, *cols, self._box, one, self._cos0, self._sin0, order, starts, f)

            return self.triples, element_forces(self.triples, x, v, add)
        D = np.empty((self.size, 3, 3))
        bk.bend_rest_derivatives(x, *self._i, self._box, self.stiffness, self._cos0, self._sin0, D)
        return self.triples, D

    @setter_doc(
        "Set ``stiffness`` k (J), >= 0, or ``rest_angles`` θ0 (rad) in [0, π].",
        '{"stiffness", "rest_angles"}',
        ("(m,) array_like", "The new values."),
        "negative, not finite or (rest angles) above π",
    )
    def set_parameter(self, name: str, values) -> None:
        self._check_parameter(name)
        if name == "stiffness":
            self.stiffness = validated(self, name, values)
        else:
            self._set_angles(validated(self, name, values))

    def angles(self, x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The cosine and sine of every triple's bend angle θ.

        Parameters
        ----------
        x : (n, 3) float64
            Positions (m).

        Returns
        -------
        cos, sin : (m,) float64
            cos θ = â·b̂ and sin θ = ‖â × b̂‖ (dimensionless).
        """
        c, s = np.empty(self.size), np.empty(self.size)
        bk.bend_angles(x, *self._i, self._box, c, s)
        return c, s

    def energy(self, x, v) -> float:
        c, s = self.angles(x)
        return float(0.5 * np.dot(self.stiffness, 1.0 - c * self._cos0 - s * self._sin0))

    def add_forces(self, x, v, f) -> None:
        p = self._partition
        bk.bend_forces(x, *self._i, self._box, self.stiffness, self._cos0, self._sin0, p.order, p.starts, f)

    def add_jacobians(self, x, v, jac, definite) -> None:
        K = np.empty((self.size, 3, 3, 3, 3))
        blocks = bk.bend_blocks_gauss_newton if definite else bk.bend_blocks
        blocks(x, *self._i, self._box, self.stiffness, self._cos0, self._sin0, K)
        jac.add_blocks(self.triples, dfdx=K)

    def elements(self, x) -> tuple[BendTriples]:
        """The triples as :class:`~potentia.terms.elements.BendTriples`.

        Parameters
        ----------
        x : (n, 3) float64
            Positions (m).

        Returns
        -------
        tuple of BendTriples
            One record holding every triple.
        """
        return (BendTriples(*self._i, self.stiffness, self._cos0, self._sin0),)


class BendDamper(TripleTerm):
    """Viscous damping of the bend angle of triples: R = kd/2 θ̇², f = −∂R/∂v = −kd θ̇ ∇θ.

    θ is the angle of :class:`BendSpring` between a = p1 − p0 and b = p2 − p1
    (note §6), and the force is Witkin's damping force (note §5) with the
    scalar C = θ: f = −kd ∇θ (∇θ · v). With c = â·b̂ and ∇θ = −∇c / sin θ::

        f_α = −kd ċ ∇_α c / sin² θ

    Only the rate of the angle is damped, so a rigid motion of a bent triple
    (a head turning with curly hair attached) is never damped, and the power
    f·v = −kd θ̇² is never positive. Like the spring it sees the angle and not
    the plane of the bend: a change of the bend's plane at a fixed angle is not
    damped. At an exactly straight triple (sin θ <= 1e-8) the direction of ∇θ
    is undefined and the force is 0; near it the force stays bounded. Exact
    Jacobians are in ``_bend_kernels.bend_damping_blocks_at``; with ``definite``
    ∂f/∂p (not symmetric) is dropped and ∂f/∂v is negative semi-definite.

    A Kelvin–Voigt rod, whose bending moment is E I (κ + τ κ̇), has on a triple
    of mean segment length ℓ̄ (κ = θ/ℓ̄) the coefficient kd = E I τ / ℓ̄
    (:func:`potentia.strands` sets it from ``StrandMaterial.bend_damping``).

    Parameters
    ----------
    triples : (m, 3) int array
        (p0, p1, p2) of each element; p1 is the middle point.
    damping : float or (m,) array
        kd >= 0 (J s), per rad² of θ̇² (R = kd/2 θ̇² in W).

    Raises
    ------
    ValueError
        If ``triples`` is not an (m, 3) array of indices, or ``damping`` is negative or not finite.
    """

    has_potential = False
    parameters = ("damping",)

    def __init__(self, triples, damping) -> None:
        super().__init__(triples)
        self.damping = check.coefficient(damping, "BendDamper: damping", self.size)

    @derivatives_doc(
        """∂f/∂kd of every triple: the force f = −kd θ̇ ∇θ is linear in kd, so this is the damper's own force
        (``_bend_kernels.bend_damping_forces``) at kd = 1 (note §5's damping with C = θ, §6's angle).""",
        ('name : {"damping"}', "kd (N m s)."),
        TRIPLES,
        ("(m, 3, 3) float64", "D[e, α] = ∂f_α/∂kd_e = −θ̇ ∇_α θ (N per N m s)."),
    )
    def parameter_derivatives(self, name: str, x: np.ndarray, v: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        self._check_parameter(name)
        one = np.ones(self.size)

        def add(xg, vg, cols, order, starts, f):
            bk.bend_damping_forces(xg, vg, *cols, self._box, one, order, starts, f)

        return self.triples, element_forces(self.triples, x, v, add)

    @setter_doc("Set ``damping`` kd (N m s), >= 0.", '{"damping"}', ("(m,) array_like", "The new values, >= 0."))
    def set_parameter(self, name: str, values) -> None:
        self._check_parameter(name)
        self.damping = validated(self, name, values)

    def energy(self, x, v) -> float:
        return 0.0

    def add_forces(self, x, v, f) -> None:
        p = self._partition
        bk.bend_damping_forces(x, v, *self._i, self._box, self.damping, p.order, p.starts, f)

    def add_jacobians(self, x, v, jac, definite) -> None:
        K = np.empty((self.size, 3, 3, 3, 3))
        D = np.empty((self.size, 3, 3, 3, 3))
        bk.bend_damping_blocks(x, v, *self._i, self._box, self.damping, definite, K, D)
        jac.add_blocks(self.triples, dfdx=None if definite else K, dfdv=D)
