"""The particle system: state, masses, and the registry of force terms."""

from __future__ import annotations

import numpy as np
import scipy.sparse as sp

from . import _validate as check
from .assembly import JacobianAccumulator
from .motion import RigidMotion
from .terms import _kernels as kern
from .terms.base import Term
from .terms.parameters import derived_parameters


class ParticleSystem:
    """Particles, their state, and the terms acting on them.

    The state is the note's flat vector p (§2) held as an (n, 3) array:
    ``s.x.reshape(-1)`` is p itself, a view. Every evaluation method takes
    optional ``x=`` and ``v=`` to evaluate at another state without
    changing the system.

    Parameters
    ----------
    positions : (n, 3) array of float (m)
    velocities : (n, 3) array or None (zeros) (m/s)
    masses : float or (n,) array (kg)
        Must be > 0 for every particle that is not fixed.
    fixed : None, (n,) bool mask, or array of indices
        Fixed particles never move: their velocity is held at zero and the
        integrators leave their positions unchanged. They are the driven
        particles (:meth:`drive`) that stand still.
    box : None or (3,) array of float
        (Lx, Ly, Lz) (m) of an orthorhombic periodic box [0, L) with its corner
        at the origin; None (default): open space. Particles that leave the
        box are wrapped back in after each step, and :attr:`images` counts the
        box lengths each has been moved by, so that x + images·L is the
        unwrapped position. Every pair and triple term measures its
        separations by minimum image (``terms._kernels.separation``);
        colliders and fields are in open space, and HairInteraction
        refuses a box.

    Attributes
    ----------
    x, v : (n, 3) float64 arrays, the state.
    masses : (n,) float64
    fixed : (n,) bool
        The particles whose motion is prescribed, not integrated: those fixed
        at construction and those given to :meth:`drive`.
    driven : (n,) bool
        The particles given to :meth:`drive` (a subset of ``fixed``).
    box : None or (3,) float64 (read-only)
    images : (n, 3) int64
        Box lengths each particle has been wrapped by (zeros without a box).
    terms : list of :class:`~potentia.Term`
    time : float
        Simulated time t (s) at which the terms are evaluated, 0 to start
        with. The :class:`~potentia.Simulator` advances it, and an integrator
        sets it to the time of each of its evaluations (t + h/2 for a Runge–Kutta
        stage, t + h for implicit Euler). Time-dependent terms (moving
        colliders, wind gusts) keep the system they are bound to and read it.
    """

    def __init__(self, positions, velocities=None, masses=1.0, fixed=None, box=None) -> None:
        x = check.vectors(positions, "positions")
        n = x.shape[0]
        if n == 0:
            raise ValueError("positions must hold at least one particle, got shape (0, 3)")
        v = np.zeros_like(x) if velocities is None else check.vectors(velocities, "velocities", count=n)
        self._x, self._v = x, v.copy()
        self.masses = check.coefficient(masses, "masses", n)
        self.fixed = _fixed_mask(fixed, n)
        light = (self.masses <= 0) & ~self.fixed
        if light.any():
            i = int(np.argmax(light))
            raise ValueError(f"masses[{i}] = {self.masses[i]:g} must be > 0 for a particle that is not fixed")
        self._v[self.fixed] = 0.0
        self.masses.flags.writeable = False  # terms and integrators keep what they derive from it
        self.fixed.flags.writeable = False
        self._set_inverse_masses()
        self.driven = np.zeros(n, dtype=bool)
        self.driven.flags.writeable = False
        self._drives: list[tuple[np.ndarray, object]] = []
        self._rigid_drives: list[tuple[np.ndarray, RigidMotion, np.ndarray]] = []
        self.terms: list[Term] = []
        self._pattern_cache: dict = {}
        self.time = 0.0
        self.box = None if box is None else _box(box)
        self.images = np.zeros((n, 3), dtype=np.int64)
        if self.box is not None:
            self.wrap()

    # -- state ---------------------------------------------------------------------
    @property
    def n(self) -> int:
        """Number of particles."""
        return self._x.shape[0]

    @property
    def x(self) -> np.ndarray:
        """Positions (n, 3); assigning copies into the same buffer."""
        return self._x

    @x.setter
    def x(self, value) -> None:
        self._x[...] = check.vectors(value, "x", count=self.n)

    @property
    def v(self) -> np.ndarray:
        """Velocities (n, 3); assigning copies into the same buffer (fixed rows stay 0)."""
        return self._v

    @v.setter
    def v(self, value) -> None:
        self._v[...] = check.vectors(value, "v", count=self.n)
        self._v[self.fixed & ~self.driven] = 0.0

    def get_state(self) -> tuple[np.ndarray, np.ndarray]:
        """Copies of (x, v)."""
        return self._x.copy(), self._v.copy()

    def set_state(self, x, v) -> None:
        """Set positions and velocities (copied)."""
        self.x, self.v = x, v

    def _commit(self, x: np.ndarray, v: np.ndarray) -> None:
        """Copy an integrator's (n, 3) float64 result into the state, unchecked (no allocation)."""
        kern.copy_state(self._x, self._v, x, v)

    def wrap(self) -> None:
        """Move particles outside the periodic box back into [0, L), counting the move in :attr:`images`."""
        if self.box is None:
            return
        kern.wrap_positions(self._x, self.box, self.images)  # x − ⌊x / L⌋ L, never L itself (``_kernels.wrap``)

    def unwrapped(self) -> np.ndarray:
        """x + images · L, (n, 3): the positions as if never wrapped (a copy of x without a box)."""
        return unwrap(self._x, self.images, self.box) if self.box is not None else self._x.copy()

    def restart(self) -> None:
        """Make every term forget what earlier evaluations left (:meth:`Term.restart`): neighbour lists, caches.

        The state (x, v, time, images) is untouched. Call it where a run may later be
        resumed from (the CLI does at every frame it records): from there, the run and a
        run resumed from that state compute the same bits.
        """
        for term in self.terms:
            term.restart()

    # -- driven particles ---------------------------------------------------------------
    def drive(self, indices, motion) -> None:
        """Make the particles ``indices`` follow a prescribed motion exactly, under every integrator.

        Parameters
        ----------
        indices : (k,) int array
            The particles, each driven at most once (fixed particles may be driven).
        motion : RigidMotion or callable
            A :class:`~potentia.RigidMotion`: each particle's position at time t is
            the motion's transform at t applied to where it was when ``drive`` was
            called. Or any callable ``motion(t) -> (positions (k, 3), velocities (k, 3))``.

        The particles are set to the motion at the system's :attr:`time` at once.
        Integrators do not integrate them: after each step they are where the
        motion puts them, and implicit Euler moves their prescribed change of
        velocity to the right-hand side of its linear system, so that the
        particles they pull on feel it within the step.
        """
        idx = np.asarray(indices)
        if idx.ndim != 1 or idx.size == 0 or idx.dtype.kind not in "iu":
            raise ValueError(f"drive: indices must be a non-empty 1-d array of particle indices, got {indices!r}")
        idx = idx.astype(np.int64)
        check.indices_in_range(idx, "drive: indices", self.n)
        unique, counts = np.unique(idx, return_counts=True)
        if (counts > 1).any():
            raise ValueError(f"drive: particle {int(unique[np.argmax(counts > 1)])} is listed twice")
        again = self.driven[idx]
        if again.any():
            raise ValueError(f"drive: particle {int(idx[np.argmax(again)])} is already driven")
        if isinstance(motion, RigidMotion):
            reference = self._x[idx].copy()
            rigid = motion

            def follow(t, reference=reference, rigid=rigid):
                return rigid.apply(reference, t)

            prescribed = follow
            rigid_record = [(idx, rigid, reference)]
        elif callable(motion):
            prescribed = motion
            rigid_record = []
        else:
            raise ValueError("drive: motion must be a potentia.RigidMotion or a callable t -> (positions, "
                             f"velocities), got {type(motion).__name__}")  # fmt: skip
        x, v = _prescribed(prescribed, self.time, len(idx))
        self._x[idx], self._v[idx] = x, v
        self._drives.append((idx, prescribed))
        self._rigid_drives += rigid_record
        driven = self.driven.copy()
        driven[idx] = True
        fixed = self.fixed | driven
        for a in (driven, fixed):
            a.flags.writeable = False
        self.driven, self.fixed = driven, fixed  # new arrays: caches keyed by the old ones are not reused
        self._set_inverse_masses()

    def prescribe(self, x: np.ndarray, v: np.ndarray, t: float) -> None:
        """Write the driven particles' positions and velocities at time ``t`` into the (n, 3) arrays x, v."""
        for idx, motion in self._drives:
            x[idx], v[idx] = _prescribed(motion, t, len(idx))

    @property
    def rigid_drives(self) -> list[tuple[np.ndarray, RigidMotion, np.ndarray]]:
        """(indices, motion, reference positions (k, 3)) of each :meth:`drive` by a :class:`~potentia.RigidMotion`."""
        return list(self._rigid_drives)

    @property
    def has_drives(self) -> bool:
        """Whether some particles are driven (:meth:`drive`)."""
        return bool(self._drives)

    def _set_inverse_masses(self) -> None:
        inverse = np.zeros(self.n)
        inverse[~self.fixed] = 1.0 / self.masses[~self.fixed]
        inverse.flags.writeable = False
        self._inverse_masses = inverse

    # -- terms -----------------------------------------------------------------------
    def add(self, term: Term) -> Term:
        """Add a term, validating it against this system, and return it."""
        if not isinstance(term, Term):
            raise ValueError(
                f"ParticleSystem.add expects a potentia.Term, got {type(term).__name__}; "
                "a term of your own derives from potentia.Term (see its docstring)"
            )
        term.bind(self)
        self.terms.append(term)
        return term

    # -- evaluation ------------------------------------------------------------------
    def _state(self, x, v):
        return self._as_state(x, self._x), self._as_state(v, self._v)

    def _as_state(self, a, default: np.ndarray) -> np.ndarray:
        """``a`` as an (n, 3) float64 array, used as it is when it already is one; None: ``default``."""
        if a is None:
            return default
        if isinstance(a, np.ndarray) and a.dtype == np.float64 and a.shape == (self.n, 3) and a.flags.c_contiguous:
            return a
        return np.ascontiguousarray(a, dtype=np.float64).reshape(self.n, 3)

    def potential_energy(self, x=None, v=None, *, terms=None) -> float:
        """U = Σ over terms of their potentials (J)."""
        x, v = self._state(x, v)
        return float(sum(t.energy(x, v) for t in self._terms(terms)))

    def kinetic_energy(self, x=None, v=None) -> float:
        """T = ½ Σ m_i |v_i|² (J)."""
        _, v = self._state(x, v)
        return float(0.5 * np.dot(self.masses, np.einsum("ij,ij->i", v, v)))

    def forces(self, x=None, v=None, *, terms=None, out: np.ndarray | None = None) -> np.ndarray:
        """f = −(∂U/∂p)ᵀ plus every dissipative force, shape (n, 3) (N).

        Includes the forces on fixed particles (the integrators ignore them).
        ``out``, an (n, 3) float64 array, receives the result without allocating.
        """
        x, v = self._state(x, v)
        if out is None:
            f = np.zeros((self.n, 3))
        else:
            f = out
            f.fill(0.0)
        for t in self._terms(terms):
            t.add_forces(x, v, f)
        return f

    def jacobians(self, x=None, v=None, *, definite: bool = False, terms=None):
        """(∂f/∂x, ∂f/∂v) as scipy.sparse CSR arrays of shape (3n, 3n).

        Parameters
        ----------
        definite : bool
            False (default): the exact derivatives. True: the negative
            semi-definite approximations that implicit integrators want
            (compressed springs clamped, non-symmetric damping blocks dropped,
            see each term).
        """
        x, v = self._state(x, v)
        jac = JacobianAccumulator(self.n)
        for t in self._terms(terms):
            t.add_jacobians(x, v, jac, definite)
        cache = self._pattern_cache if terms is None else {}
        return jac.assemble(cache)

    def accelerations(self, x=None, v=None, *, out: np.ndarray | None = None) -> np.ndarray:
        """a = f / m, zero for fixed particles: the derivative evaluation integrators use.

        ``out``, an (n, 3) float64 array, receives the result without allocating.
        """
        f = self.forces(x, v, out=out)
        kern.scale_rows(f, self._inverse_masses)
        return f

    @property
    def inverse_masses(self) -> np.ndarray:
        """1/m per particle, 0 for fixed particles, shape (n,) (read-only)."""
        return self._inverse_masses

    def mass_matrix(self) -> sp.dia_array:
        """M = diag(m_1, m_1, m_1, m_2, ...), shape (3n, 3n)."""
        return sp.diags_array(np.repeat(self.masses, 3))

    # -- parameters derived from objects outside the system ----------------------------------------
    def derived_parameters(self, source, field: str) -> list[tuple[Term | None, str, np.ndarray]]:
        """How the terms' parameters and the masses depend on ``field`` of ``source``, an object they were made from.

        The terms' ``derivations`` (:class:`~potentia.terms.parameters.Derivation`, which :func:`potentia.strands`
        records for the :class:`~potentia.StrandMaterial` it builds from) for that source and field: the source
        itself, or else one equal to it (:func:`potentia.terms.parameters.derived_parameters`). A gradient with
        respect to ``(source, field)`` is Σ ⟨∂L/∂θ, dθ/d(field)⟩ over the entries.

        Parameters
        ----------
        source : object
            The object (a StrandMaterial).
        field : str
            One of its fields (``"young_modulus"``, ...).

        Returns
        -------
        list of (Term or None, str, ndarray)
            (term, parameter name, dθ/d(field) shaped like the parameter); (None, ``"masses"``, dm/d(field) (n,))
            for the masses. Empty where nothing depends on the field (G of strands without twist).

        Raises
        ------
        ValueError
            If no term of the system was made from ``source``, ``source`` has no field ``field``, or the dependence
            cannot be differentiated (the line says why).
        """
        return derived_parameters(self.terms, source, field)

    def _terms(self, terms):
        return self.terms if terms is None else terms

    def __repr__(self) -> str:
        names = ", ".join(repr(t) for t in self.terms) or "no terms"
        return f"ParticleSystem({self.n} particles, {int(self.fixed.sum())} fixed; {names})"


def unwrap(x: np.ndarray, images: np.ndarray, box: np.ndarray) -> np.ndarray:
    """x + images · L, (n, 3): positions wrapped into a periodic box of edges ``box``, as if never wrapped.

    ``images`` counts the box lengths each particle has been moved by (:attr:`ParticleSystem.images`);
    the one place this sum is formed, for a system and for a trajectory's frames alike.
    """
    return x + images * box


def _box(value) -> np.ndarray:
    """A periodic box (Lx, Ly, Lz): three finite numbers > 0, read-only."""
    box = check.vector3(value, "box")
    small = box <= 0
    if small.any():
        i = int(np.argmax(small))
        raise ValueError(f"box[{i}] = {box[i]:g} must be > 0 (the box's edge lengths, m)")
    box.flags.writeable = False
    return box


def _prescribed(motion, t: float, k: int) -> tuple[np.ndarray, np.ndarray]:
    """``motion(t)`` checked: two finite (k, 3) arrays, or a ValueError naming what is wrong."""
    out = motion(t)
    try:
        x, v = out
    except (TypeError, ValueError) as exc:
        raise ValueError(f"drive: motion(t) must return (positions, velocities), each ({k}, 3): {exc}") from None
    return (check.vectors(x, f"drive: motion({t:g}) positions", count=k),
            check.vectors(v, f"drive: motion({t:g}) velocities", count=k))  # fmt: skip


def _fixed_mask(fixed, n: int) -> np.ndarray:
    mask = np.zeros(n, dtype=bool)
    if fixed is None:
        return mask
    arr = np.asarray(fixed)
    if arr.dtype == bool:
        if arr.shape != (n,):
            raise ValueError(f"fixed as a mask must have shape ({n},), got {arr.shape}")
        return arr.copy()
    if arr.size == 0:
        return mask
    if arr.dtype.kind not in "iu" or arr.ndim != 1:
        raise ValueError(f"fixed must be None, a bool mask of shape ({n},), or a 1-d index array")
    check.indices_in_range(arr, "fixed", n)
    mask[arr] = True
    return mask
