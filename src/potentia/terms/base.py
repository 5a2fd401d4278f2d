"""The extension point of potentia: the :class:`Term` base class."""

from __future__ import annotations

from typing import TYPE_CHECKING

import numba
import numpy as np

from . import _kernels as kern

if TYPE_CHECKING:
    from ..assembly import JacobianAccumulator
    from ..system import ParticleSystem
    from .elements import Elements


class Term:
    """Base class of every force term (potentials, dampers, fields, colliders).

    A term is one family of forces acting on a :class:`~potentia.ParticleSystem`.
    It never owns the state: every method receives the positions ``x`` and
    velocities ``v`` (both ``(n, 3)`` float64) and adds its contribution into
    an accumulator, as the force objects of Witkin & Baraff's course notes do.
    The system sums the terms; integrators see only the system.

    **Writing a term of your own.** Derive from :class:`Term` and override:

    ``energy(x, v) -> float``
        The potential U of the term (0.0 for a purely dissipative term, in
        which case also set the class attribute ``has_potential = False``).
    ``add_forces(x, v, f) -> None``
        Add f = −(∂U/∂p)ᵀ plus any dissipative force into ``f`` (n, 3), in place.
    ``add_jacobians(x, v, jac, definite) -> None``
        Add the 3x3 blocks of ∂f/∂x and ∂f/∂v through ``jac``
        (:class:`~potentia.assembly.JacobianAccumulator`: ``add_blocks``,
        ``add_pair_blocks``, ``add_particle_blocks``). With ``definite``
        the term may give a negative semi-definite approximation of ∂f/∂x
        (implicit integrators ask for it); otherwise it gives the exact one.
        The default adds nothing, which is right only for forces that depend
        on neither x nor v.
    ``bind(system) -> None`` (optional)
        Called by ``ParticleSystem.add``: validate indices against the system
        and keep what the term needs of it (masses, say). Call ``super().bind``.
    ``restart() -> None`` (optional, for a term that carries state between evaluations)
        Forget what earlier evaluations left (a neighbour list, cached forces),
        so that the next evaluation is the one a new term bound to the same
        system would make. Runs call it at each frame they record
        (:meth:`ParticleSystem.restart`), which is what makes a run resumed from
        that frame continue bit for bit. A term whose forces depend on the state
        alone needs none.

    ``parameters``, ``parameter_derivatives(name, x, v)``, ``set_parameter(name, values)`` (optional: gradients)
        List the names of the attributes that :func:`potentia.gradients` may differentiate with respect to
        in the class attribute ``parameters``, and give their exact ∂f/∂θ entry by entry
        (:meth:`parameter_derivatives`) and a way to change them that every solver sees
        (:meth:`set_parameter`); :meth:`get_parameter` reads the attribute. :mod:`potentia.terms.parameters`
        has what the built-in terms use: ``element_forces`` (a linear coefficient's derivative by the
        term's own force kernel), ``whole`` and ``per_particle`` (layouts), ``validated`` (the checks and
        one-line errors). :func:`potentia.check_term` compares them with differences. A term whose forces
        read the system's masses sets ``uses_masses = True`` and overrides :meth:`mass_derivatives`.
    ``elements(x) -> tuple[Elements, ...] | None`` (optional: the solvers' protocol)
        Describe the term to solvers that evaluate elements in their own
        compiled pass, as records of :mod:`potentia.terms.elements`
        (:class:`~potentia.terms.elements.RadialPairs`,
        :class:`~potentia.terms.elements.BendTriples`, colliders, fields),
        holding the term's own arrays as live views. Solvers ask on every
        step and use nothing else of the term: a term of your own that returns
        a record takes the path a built-in one takes. The records' forces and
        blocks must be those of ``add_forces`` and ``add_jacobians``; a
        subclass that overrides either of those without overriding
        ``elements`` is evaluated through its own methods. The default, None,
        means "use my methods".

    Pass the same index arrays to ``jac`` on every call: the sparsity pattern
    is cached by their identity. Implicit Euler's strand solver
    (:mod:`potentia.integrators.strands`) adds the forces of a term without
    elements before its pass and its blocks into each strand's band, when the
    blocks are symmetric and every element lies within one strand; otherwise it
    warns once, naming the term and element, and the general path solves the
    step. Check a new term with :func:`potentia.check_term`, which compares its
    derivatives against central differences, its definite blocks, its elements
    and its step on every path (:func:`potentia.check_derivatives` checks a
    whole system's derivatives).

    Examples
    --------
    A uniform wind pushing every particle (no potential, no derivatives):

    >>> import numpy as np
    >>> import potentia as pt
    >>> class Wind(pt.Term):
    ...     has_potential = False
    ...     def __init__(self, force):
    ...         self.force = np.asarray(force, dtype=float)
    ...     def energy(self, x, v):
    ...         return 0.0
    ...     def add_forces(self, x, v, f):
    ...         f += self.force
    >>> s = pt.ParticleSystem(np.zeros((2, 3)))
    >>> _ = s.add(Wind([1.0, 0.0, 0.0]))
    >>> s.forces()[0]
    array([1., 0., 0.])

    An anchor spring U = k/2 |p_i − c|², with its exact Jacobian:

    >>> class Anchor(pt.Term):
    ...     def __init__(self, i, c, k):
    ...         self.i, self.c, self.k = np.array([i]), np.asarray(c, float), k
    ...     def energy(self, x, v):
    ...         return 0.5 * self.k * np.sum((x[self.i] - self.c) ** 2)
    ...     def add_forces(self, x, v, f):
    ...         f[self.i] -= self.k * (x[self.i] - self.c)
    ...     def add_jacobians(self, x, v, jac, definite):
    ...         jac.add_particle_blocks(self.i, dfdx=-self.k * np.eye(3)[None])
    >>> _ = s.add(Anchor(1, [0.0, 0.0, 1.0], 10.0))
    >>> pt.check_derivatives(s).ok
    True
    """

    #: False for terms with forces that are not −∇U (drag, wind): the
    #: derivative check then skips the comparison of forces with −∇U.
    has_potential: bool = True
    #: True for terms whose energy and forces depend only on the particles' relative positions and
    #: velocities (pairs, bends): a rotation and a translation of the whole state leaves the energy as it
    #: is and turns the forces with it. :func:`potentia.check_term` checks what a term declares.
    rigid_invariant: bool = False
    #: The names of the term's rest parameters (arrays of one entry per element: rest lengths, angles,
    #: twists) that :func:`potentia.sag_free` may change; a term that lists one also overrides
    #: :meth:`rest_derivatives` and :meth:`set_rest`.
    rest_parameters: tuple[str, ...] = ()

    def rest_derivatives(self, name: str, x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The exact derivatives of the forces with respect to one rest parameter, element by element.

        Parameters
        ----------
        name : str
            One of :attr:`rest_parameters`.
        x : (n, 3) float64
            Positions (m), at rest (zero velocities).

        Returns
        -------
        elements : (m, q) int64
            The particles of each element (entry e of the parameter belongs to element e).
        D : (m, q, 3) float64
            D[e, α] = ∂f_{elements[e, α]} / ∂name[e] (N per unit of the parameter).
        """
        raise NotImplementedError(f"{type(self).__name__} lists rest parameters but does not override "
                                  "rest_derivatives(name, x) (see potentia.Term)")  # fmt: skip

    def set_rest(self, name: str, values: np.ndarray) -> None:
        """Set the rest parameter ``name`` (one of :attr:`rest_parameters`) to ``values`` (m,)."""
        raise NotImplementedError(f"{type(self).__name__} lists rest parameters but does not override "
                                  "set_rest(name, values) (see potentia.Term)")  # fmt: skip

    #: The names of the term's parameters that :func:`potentia.gradients` can differentiate with respect to
    #: (``stiffness``, ``damping``, ``rest_length``, ``epsilon``, ...). A term that lists one also overrides
    #: :meth:`parameter_derivatives` and :meth:`set_parameter`; :meth:`get_parameter` reads the attribute of
    #: the same name.
    parameters: tuple[str, ...] = ()

    def get_parameter(self, name: str) -> np.ndarray:
        """A copy of the parameter ``name`` (one of :attr:`parameters`), in its own shape and units.

        Parameters
        ----------
        name : str
            One of :attr:`parameters`.

        Returns
        -------
        ndarray
            The parameter's values, shaped as the term holds them (a scalar gives shape ``()``).

        Raises
        ------
        ValueError
            If the term has no parameter ``name``, or it is not known before the term is added to a system.
        """
        self._check_parameter(name)
        value = getattr(self, name, None)  # None, or an AttributeError: set when the term is bound
        if value is None:
            raise ValueError(f"{self.label}: {name} is not known until the term is added to a system")
        return np.array(value, dtype=float)

    def parameter_derivatives(self, name: str, x: np.ndarray, v: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The exact derivatives of the term's forces with respect to one parameter, entry by entry.

        Entry e of the flattened parameter (C order, p entries) moves the forces on the particles
        ``elements[e]`` only; a parameter that moves every particle (a scalar ε) has one row listing them all.

        Parameters
        ----------
        name : str
            One of :attr:`parameters`.
        x : (n, 3) float64
            Positions (m).
        v : (n, 3) float64
            Velocities (m/s).

        Returns
        -------
        elements : (p, q) int64
            The particles whose forces entry e moves; a negative index means "no particle".
        D : (p, q, 3) float64
            D[e, α] = ∂f_{elements[e, α]} / ∂θ_e (N per unit of the parameter).

        Raises
        ------
        ValueError
            If the term has no parameter ``name``.
        """
        self._check_parameter(name)
        raise NotImplementedError(f"{type(self).__name__} lists the parameter {name!r} but does not override "
                                  "parameter_derivatives(name, x, v) (see potentia.Term)")  # fmt: skip

    def set_parameter(self, name: str, values) -> None:
        """Set the parameter ``name`` (one of :attr:`parameters`) to ``values``, shaped as :meth:`get_parameter`.

        Parameters
        ----------
        name : str
            One of :attr:`parameters`.
        values : array_like
            The new values, in the parameter's units; every solver reads them afresh.

        Raises
        ------
        ValueError
            If the term has no parameter ``name`` or the values are of the wrong shape or not finite.
        """
        self._check_parameter(name)
        raise NotImplementedError(f"{type(self).__name__} lists the parameter {name!r} but does not override "
                                  "set_parameter(name, values) (see potentia.Term)")  # fmt: skip

    #: How the term's parameters depend on fields of objects it was made from (a StrandMaterial's, recorded by
    #: :func:`potentia.strands`): :class:`~potentia.terms.parameters.Derivation` records, which
    #: :meth:`ParticleSystem.derived_parameters <potentia.ParticleSystem.derived_parameters>` collects.
    derivations: tuple = ()

    #: True for terms whose forces depend on the system's masses (:class:`~potentia.Gravity`'s m g, the grid of
    #: :class:`~potentia.HairInteraction`): a gradient with respect to ``"masses"`` adds their
    #: :meth:`mass_derivatives` to the masses' part in the equations of motion. A term of your own that reads
    #: ``system.masses`` sets it and overrides :meth:`mass_derivatives`.
    uses_masses: bool = False

    def mass_derivatives(self, x: np.ndarray, v: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The exact derivatives of the term's forces with respect to the particles' masses, particle by particle.

        Entry j is the mass m_j of particle j (the system's ``masses``), laid out as
        :meth:`parameter_derivatives` lays out a parameter's entries. A term that does not read the masses
        (``uses_masses`` False) gives no particles: elements of shape (n, 0).

        Parameters
        ----------
        x : (n, 3) float64
            Positions (m).
        v : (n, 3) float64
            Velocities (m/s).

        Returns
        -------
        elements : (n, q) int64
            The particles whose forces m_j moves; a negative index means "no particle".
        D : (n, q, 3) float64
            D[j, α] = ∂f_{elements[j, α]} / ∂m_j (N/kg).

        Raises
        ------
        NotImplementedError
            For a term that declares ``uses_masses`` and does not override this method.
        """
        if self.uses_masses:
            raise NotImplementedError(f"{type(self).__name__} declares uses_masses but does not override "
                                      "mass_derivatives(x, v) (see potentia.Term)")  # fmt: skip
        n = x.shape[0]
        return np.zeros((n, 0), dtype=np.int64), np.zeros((n, 0, 3))

    def _check_parameter(self, name: str) -> None:
        if name not in self.parameters:
            has = f"it has {', '.join(self.parameters)}" if self.parameters else "it has none"
            raise ValueError(f"{self.label}: no parameter {name!r} to differentiate; {has}")

    def bind(self, system: ParticleSystem) -> None:
        """Validate the term against ``system``; called by ``ParticleSystem.add``."""

    def restart(self) -> None:
        """Forget the state carried from earlier evaluations (none here); see the class docstring."""

    def energy(self, x: np.ndarray, v: np.ndarray) -> float:
        """Potential energy of the term at state (x, v)."""
        raise NotImplementedError(f"{type(self).__name__} must override energy(x, v) -> float (see potentia.Term)")

    def add_forces(self, x: np.ndarray, v: np.ndarray, f: np.ndarray) -> None:
        """Add the term's forces at (x, v) into ``f`` (n, 3), in place."""
        raise NotImplementedError(f"{type(self).__name__} must override add_forces(x, v, f) (see potentia.Term)")

    def add_jacobians(self, x: np.ndarray, v: np.ndarray, jac: JacobianAccumulator, definite: bool) -> None:
        """Add the term's blocks of ∂f/∂x and ∂f/∂v at (x, v) through ``jac``."""

    def elements(self, x: np.ndarray) -> tuple[Elements, ...] | None:
        """The term's elements for solvers with a compiled pass of their own, or None (use the methods).

        Parameters
        ----------
        x : (n, 3) float64
            Positions (m): a record whose parameters depend on the state (a NumPy
            radial profile) is made for them.

        Returns
        -------
        tuple of Elements, or None
            Records of :mod:`potentia.terms.elements` describing every force and
            block of the term, holding its arrays as live views; None (the default)
            when the term is evaluated through ``add_forces`` and ``add_jacobians``.
        """
        return None

    @property
    def label(self) -> str:
        """Name of the term in reports: its class name."""
        return type(self).__name__

    def __repr__(self) -> str:
        m = getattr(self, "size", None)
        return f"{self.label}({m} elements)" if m is not None else f"{self.label}()"


class ElementPartition:
    """The elements of a term ordered for race-free parallel force kernels.

    See ``_kernels.partition``: ``order`` lists the elements block by block,
    then the boundary ones; ``starts`` delimits them. Built once, when the term
    is added to a system.

    Parameters
    ----------
    elements : (m, q) int array; a negative index means "no particle" (a fixed point).
    n : int, the number of particles.
    """

    def __init__(self, elements: np.ndarray, n: int) -> None:
        blocks = max(1, numba.get_num_threads())
        self.order, self.starts = kern.partition(np.ascontiguousarray(elements, dtype=np.int64), n, blocks)
