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

    A complete worked example: anchor springs U = k/2 Σ_i ‖p_i − c‖² pulling particles to a fixed
    point c. The force is f_i = −k (p_i − c), and its only Jacobian block, ∂f_i/∂p_i = −k I, is the
    same at every state, so ``bind`` (which also validates the indices against the system) builds
    the blocks once and ``add_jacobians`` passes the same arrays on every call:

    >>> class Anchor(pt.Term):
    ...     # U = k/2 Σ_i ‖p_i − c‖² over the particles ``indices`` (k in N/m, c in m)
    ...     def __init__(self, indices, center, k):
    ...         self.indices = np.asarray(indices, dtype=np.int64)
    ...         self.center = np.asarray(center, dtype=float)
    ...         self.k = float(k)
    ...
    ...     def bind(self, system):
    ...         super().bind(system)
    ...         if self.indices.max() >= system.n:
    ...             raise ValueError(f"Anchor: particle {self.indices.max()} is not in the system")
    ...         self._K = np.broadcast_to(-self.k * np.eye(3), (len(self.indices), 3, 3))
    ...
    ...     def energy(self, x, v):
    ...         return 0.5 * self.k * float(np.sum((x[self.indices] - self.center) ** 2))
    ...
    ...     def add_forces(self, x, v, f):
    ...         f[self.indices] -= self.k * (x[self.indices] - self.center)
    ...
    ...     def add_jacobians(self, x, v, jac, definite):
    ...         jac.add_particle_blocks(self.indices, dfdx=self._K)

    :func:`~potentia.check_term` compares the forces with −∇U and the blocks with central
    differences, checks that the definite blocks are negative semi-definite, and takes a step on
    every solver path:

    >>> s = pt.ParticleSystem([[1.0, 0.0, 0.0]], velocities=[[0.0, 0.5, 0.0]], masses=0.5)
    >>> trap = s.add(Anchor([0], [0.0, 0.0, 0.0], k=2.0))
    >>> pt.check_term(trap, s).ok
    True

    The particle, of mass m = 0.5 kg on a spring of k = 2 N/m, moves on an ellipse of angular
    frequency ω = √(k/m) = 2 rad/s: after one period, π s, it is back where it started, and velocity
    Verlet keeps its energy to O(h²):

    >>> sim = pt.Simulator(s, dt=np.pi / 1000, integrator="verlet")
    >>> traj = sim.run(1000, record_every=10)
    >>> bool(np.allclose(s.x, [[1.0, 0.0, 0.0]], atol=1e-5))
    True
    >>> bool(np.ptp(traj.total_energy) < 1e-5 * traj.total_energy[0])
    True

    A term that refuses a system says so when it is added:

    >>> pt.ParticleSystem(np.zeros((1, 3))).add(Anchor([3], [0.0, 0.0, 0.0], k=2.0))
    Traceback (most recent call last):
    ...
    ValueError: Anchor: particle 3 is not in the system
    """

    #: False for terms with forces that are not −∇U (drag, wind): the
    #: derivative check then skips the comparison of forces with −∇U.
    has_potential: bool = True
    #: True for terms whose energy and forces depend only on the particles' relative positions and
    #: velocities (pairs, bends): a rotation and a translation of the whole state leaves the energy as it
    #: is and turns the forces with it. :func:`potentia.check_term` checks what a term declares.
    rigid_invariant: bool = False
    #: The names of the term's rest parameters (arrays of one entry per element: rest lengths, angles,
    #: twists) that :func:`potentia.sag_free` may change; each is also one of :attr:`parameters`, which
    #: :meth:`rest_derivatives` and :meth:`set_rest` go through.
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

        Raises
        ------
        ValueError
            If ``name`` is not a rest parameter of the term.

        Notes
        -----
        :meth:`parameter_derivatives` at zero velocities.
        """
        self._check_rest(name)
        return self.parameter_derivatives(name, x, np.zeros_like(x))

    def set_rest(self, name: str, values: np.ndarray) -> None:
        """Set the rest parameter ``name`` (one of :attr:`rest_parameters`) to ``values``.

        Parameters
        ----------
        name : str
            One of :attr:`rest_parameters`.
        values : (m,) array of float
            One value per element, in the parameter's units (rest lengths in m, angles and twists in
            rad); every solver reads them afresh.

        Raises
        ------
        ValueError
            If ``name`` is not a rest parameter of the term or ``values`` is of the wrong shape or range.

        Notes
        -----
        :meth:`set_parameter` of the same name.
        """
        self._check_rest(name)
        self.set_parameter(name, values)

    def _check_rest(self, name: str) -> None:
        if name not in self.rest_parameters:
            has = f"it has {', '.join(self.rest_parameters)}" if self.rest_parameters else "it has none"
            raise ValueError(f"{self.label}: no rest parameter {name!r}; {has}")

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
        """Validate the term against ``system`` and keep what it needs of it; called by ``ParticleSystem.add``.

        A subclass that overrides it calls ``super().bind(system)``.

        Parameters
        ----------
        system : ParticleSystem
            The system the term is added to.

        Raises
        ------
        ValueError
            If the term does not fit the system (an index out of range, arrays of the wrong length).
        """

    def restart(self) -> None:
        """Forget the state carried from earlier evaluations (none here); see the class docstring."""

    def energy(self, x: np.ndarray, v: np.ndarray) -> float:
        """Potential energy of the term at the state (x, v).

        Parameters
        ----------
        x : (n, 3) float64
            Positions (m).
        v : (n, 3) float64
            Velocities (m/s); a potential ignores them.

        Returns
        -------
        float
            U (J); 0.0 for a term without a potential (``has_potential = False``).
        """
        raise NotImplementedError(f"{type(self).__name__} must override energy(x, v) -> float (see potentia.Term)")

    def add_forces(self, x: np.ndarray, v: np.ndarray, f: np.ndarray) -> None:
        """Add the term's forces at the state (x, v) into ``f``, in place.

        Parameters
        ----------
        x : (n, 3) float64
            Positions (m).
        v : (n, 3) float64
            Velocities (m/s).
        f : (n, 3) float64
            The forces (N) summed so far, to which the term adds f = −(∂U/∂p)ᵀ plus its dissipative forces.
        """
        raise NotImplementedError(f"{type(self).__name__} must override add_forces(x, v, f) (see potentia.Term)")

    def add_jacobians(self, x: np.ndarray, v: np.ndarray, jac: JacobianAccumulator, definite: bool) -> None:
        """Add the term's 3x3 blocks of ∂f/∂x and ∂f/∂v at the state (x, v) through ``jac``.

        The default adds nothing, which is right only for forces that depend on neither x nor v (gravity).

        Parameters
        ----------
        x : (n, 3) float64
            Positions (m).
        v : (n, 3) float64
            Velocities (m/s).
        jac : JacobianAccumulator
            Takes the blocks (∂f/∂x in N/m, ∂f/∂v in N s/m) through its ``add_blocks``,
            ``add_pair_blocks`` and ``add_particle_blocks``; pass the same index arrays on every call.
        definite : bool
            True: the term may give a negative semi-definite approximation of ∂f/∂x (implicit
            integrators ask for it); False: the exact blocks.
        """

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
