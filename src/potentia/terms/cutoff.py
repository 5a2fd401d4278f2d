"""Pair potentials with a cutoff: U = Σ_{l_ij < rc} φ(l_ij) over every pair closer than rc.

Molecular dynamics' pair terms. The pairs are found by cell-list Verlet neighbour lists
(:mod:`potentia.terms._neighbours`, walked by the kernels of :mod:`potentia.terms._pair_kernels`),
rebuilt only when a particle has moved more than half the skin, and measured by minimum image when
the system has a periodic box (``ParticleSystem(..., box=...)``). The profile φ(l) is lifted to Jacobian
blocks by the kernel every radial term shares (``_kernels.axial_blocks_at``, note §4), as
:class:`~potentia.RadialPair` lifts it, and to forces by that lifting's f = −φ′(l) u in a vectorised loop
of its own (``_pair_kernels.pair_forces``).

:class:`LennardJones` is the compiled fast path; :class:`CutoffPair` takes any φ, φ′, φ″
written in NumPy.
"""

from __future__ import annotations

from collections.abc import Callable
from contextlib import contextmanager

import numba
import numpy as np

from .. import _validate as check
from . import _kernels as kern
from . import _neighbours as nb
from . import _pair_kernels as pk
from .base import Term
from .parameters import SCALAR, derivatives_doc, setter_doc, validated, whole


@contextmanager
def _threads_for(n: int):
    """One Numba thread for the duration when n < ``_kernels.PARALLEL_MIN_PARTICLES``, the caller's threads otherwise.

    The term's kernels then run serially below the size at which the simulator's steps do, wherever they
    are called from: waking the threads costs more than they save. The bits are the same either way.
    """
    threads = numba.get_num_threads()
    if n >= kern.PARALLEL_MIN_PARTICLES or threads == 1:
        yield
        return
    numba.set_num_threads(1)
    try:
        yield
    finally:
        numba.set_num_threads(threads)


class CutoffPair(Term):
    """A radial pair potential between every two particles closer than the cutoff rc.

    ::

        U = Σ_{i<j, l_ij < rc} [φ(l_ij) − φ(rc) if shift else φ(l_ij)],   l_ij = ‖p_i − p_j‖

    with p_i − p_j the minimum image, d − L rint(d / L), in a periodic box. Forces and
    both Jacobians are those of U as truncated (∂f/∂v = 0), lifted from φ′ and φ″ as
    :class:`~potentia.RadialPair` does (note §4)::

        f_i = −φ′(l) u = −f_j,    ∂f_i/∂p_i = −[φ″(l) u uᵀ + (φ′(l)/l) (I − u uᵀ)],   u = (p_i − p_j)/l

    **At the cutoff.** A pair at l ≥ rc contributes nothing. Unless φ(rc) = 0 the
    unshifted energy jumps there by φ(rc) as a pair crosses rc, and so energy is not
    conserved across crossings; ``shift=True`` subtracts φ(rc) and makes the energy
    continuous (the force, −φ′(rc), still jumps to zero: a force-shifted potential
    would remove that as well). Derivatives are exact everywhere except at l = rc itself,
    so check them (:func:`potentia.check_derivatives`) on configurations with no pair
    within the difference step of rc.

    **A profile of your own**: give ``phi``, ``dphi`` and ``d2phi``, each a function of
    the (m,) array of lengths returning (m,) values, or subclass and override the
    methods :meth:`phi`, :meth:`dphi`, :meth:`d2phi` (as for ``RadialPair``). They are
    evaluated in NumPy over the listed pairs closer than rc, and the lifting is compiled.

    **Neighbour lists.** A half Verlet list of the pairs closer than rc + skin (each pair
    once), built through a cell list in O(n) time and O(n × partners) memory
    (``_neighbours.VerletList``), and rebuilt only when some particle has moved more than
    skin / 2 since the last build (its motion followed through wraps round the box, so that
    wrapping is no move). Counters: :attr:`builds`, :attr:`build_seconds`; the list's
    pairs: :attr:`pairs`. The Jacobian's blocks are those of the listed pairs (zero beyond
    rc), given to the accumulator as one index array per build: the same array between
    builds, so that the sparse pattern is cached, and a new one after each. The kernels run
    in parallel and give the same bits on any number of threads.

    **Implicit Euler.** ``definite=True`` (the integrator's default) clamps φ″ and φ′/l at 0,
    as ``RadialPair`` does, so that −∂f/∂x is positive semi-definite. The pairs couple the
    particles in three dimensions, where banded and direct factorisations fill in: beyond a
    few hundred particles use ``Simulator(s, dt, "implicit_euler", solver="cg")`` (2,048
    atoms of the liquid here: 0.09 s a step with CG, 11 s with the direct solve, 20 s on
    "auto", which treats all of them as one strand).

    **Reuse.** An evaluation at the positions of the previous one, equal or wrapped into
    the box, reuses its forces (and energy, if it was computed): velocity Verlet's first
    evaluation of a step is then free, being the last of the step before.

    Parameters
    ----------
    cutoff : float
        rc > 0 (m), in the positions' unit (σ in reduced units).
    phi, dphi, d2phi : callable (m,) -> (m,), optional
        φ(l) (J), φ′(l) (N), φ″(l) (N/m) of the (m,) lengths l (m); or override the methods of the
        same names.
    shift : bool, optional
        Subtract φ(rc) from every pair's energy (default False).
    exclude : None or (m, 2) int array, optional
        Pairs that never interact (the springs of a strand, say): removed from the lists.
    skin : float, optional
        Verlet skin >= 0 (m), default 0.3. A box needs every edge >= 2 (rc + skin).

    Raises
    ------
    ValueError
        If ``cutoff`` is not > 0, ``skin`` is negative, a profile is not callable, none is given to a
        CutoffPair that does not override them, or ``exclude`` is not an (m, 2) array of indices.

    Notes
    -----
    Coincident particles (l <= ``COINCIDENT``) exert no force on each other; their
    energy φ(0) is whatever the profile gives (infinite for Lennard-Jones).

    References
    ----------
    L. Verlet, "Computer 'experiments' on classical fluids. I.", Phys. Rev. 159, 98 (1967).
    M. P. Allen and D. J. Tildesley, *Computer Simulation of Liquids*, 2nd ed. (2017), §5.3.

    Examples
    --------
    A Morse potential φ(l) = D (1 − e^(−a (l − r0)))², cut off at 3 and shifted:

    >>> import numpy as np
    >>> import potentia as pt
    >>> from potentia.terms.cutoff import CutoffPair
    >>> D, a, r0 = 1.0, 2.0, 1.2
    >>> def phi(l):
    ...     return D * (1 - np.exp(-a * (l - r0))) ** 2
    >>> def dphi(l):
    ...     e = np.exp(-a * (l - r0))
    ...     return 2 * D * a * e * (1 - e)
    >>> def d2phi(l):
    ...     e = np.exp(-a * (l - r0))
    ...     return 2 * D * a * a * e * (2 * e - 1)
    >>> x = np.random.default_rng(0).uniform(0.0, 4.0, (20, 3))
    >>> s = pt.ParticleSystem(x, box=(8.0, 8.0, 8.0))
    >>> morse = s.add(CutoffPair(3.0, phi, dphi, d2phi, shift=True))
    >>> pt.check_derivatives(s).ok
    True
    """

    rigid_invariant = True

    #: Where the kernels take φ′, φ″ from (``_pair_kernels.PER_ENTRY``: the NumPy methods).
    kind: int = pk.PER_ENTRY

    def __init__(self, cutoff: float, phi: Callable | None = None, dphi: Callable | None = None,
                 d2phi: Callable | None = None, shift: bool = False, exclude=None,
                 skin: float = 0.3) -> None:  # fmt: skip
        self._cutoff = check.scalar(cutoff, f"{self.label}: cutoff", positive=True)
        self._skin = check.scalar(skin, f"{self.label}: skin")
        if self._skin < 0:
            raise ValueError(f"{self.label}: skin = {self._skin:g} must be >= 0 (length)")
        for name, fn in (("phi", phi), ("dphi", dphi), ("d2phi", d2phi)):
            if fn is not None and not callable(fn):
                raise ValueError(f"{self.label}: {name} must be a function of the (m,) lengths, got {fn!r}")
        self._phi, self._dphi, self._d2phi = phi, dphi, d2phi
        if self.kind == pk.PER_ENTRY and phi is None and type(self).phi is CutoffPair.phi:
            raise ValueError(f"{self.label}: give phi, dphi and d2phi (functions of the (m,) lengths), "
                             "or subclass and override them")  # fmt: skip
        self._shift = bool(shift)
        self.exclude = check.index_tuples(np.zeros((0, 2), dtype=np.int64) if exclude is None else exclude,
                                          f"{self.label}: exclude", 2)  # fmt: skip
        self._list: nb.VerletList | None = None
        self._energy_shift: float | None = None

    # Fixed at construction (the lists and the cached forces depend on them): read-only.
    cutoff = property(lambda self: self._cutoff, doc="rc (m), read-only.")
    skin = property(lambda self: self._skin, doc="The Verlet skin (m), read-only.")
    shift = property(lambda self: self._shift, doc="Whether φ(rc) is subtracted from each pair's energy.")

    # -- the profile ---------------------------------------------------------------------
    def phi(self, l: np.ndarray) -> np.ndarray:
        """φ(l), shape (m,): the function given as ``phi``.

        Parameters
        ----------
        l : (m,) float64
            The lengths (m) of the listed pairs closer than rc.

        Returns
        -------
        (m,) float64
            φ(l) of each pair (J).
        """
        if self._phi is None:
            raise NotImplementedError(f"{self.label}: give phi or override phi(l) (see potentia.CutoffPair)")
        return np.asarray(self._phi(l), dtype=np.float64)

    def dphi(self, l: np.ndarray) -> np.ndarray:
        """φ′(l), shape (m,): the function given as ``dphi``.

        Parameters
        ----------
        l : (m,) float64
            The lengths (m) of the listed pairs closer than rc.

        Returns
        -------
        (m,) float64
            φ′(l) of each pair (N).
        """
        if self._dphi is None:
            raise NotImplementedError(f"{self.label}: give dphi or override dphi(l) (see potentia.CutoffPair)")
        return np.asarray(self._dphi(l), dtype=np.float64)

    def d2phi(self, l: np.ndarray) -> np.ndarray:
        """φ″(l), shape (m,): the function given as ``d2phi``.

        Parameters
        ----------
        l : (m,) float64
            The lengths (m) of the listed pairs closer than rc.

        Returns
        -------
        (m,) float64
            φ″(l) of each pair (N/m).
        """
        if self._d2phi is None:
            raise NotImplementedError(f"{self.label}: give d2phi or override d2phi(l) (see potentia.CutoffPair)")
        return np.asarray(self._d2phi(l), dtype=np.float64)

    @property
    def energy_shift(self) -> float:
        """φ(rc) when ``shift``, else 0: what every pair closer than rc has subtracted from its energy."""
        if self._energy_shift is None:
            self._energy_shift = float(self.phi(np.array([self.cutoff]))[0]) if self.shift else 0.0
        return self._energy_shift

    # -- binding -------------------------------------------------------------------------
    def bind(self, system) -> None:
        n = system.n
        check.indices_in_range(self.exclude, f"{self.label}: exclude", n)
        if n >= 2**31:
            raise ValueError(f"{self.label}: {n} particles; the neighbour lists hold at most 2**31 - 1")
        box = system.box
        if box is not None:
            least = 2.0 * (self.cutoff + self.skin)
            short = box < least
            if short.any():
                i = int(np.argmax(short))
                raise ValueError(f"{self.label}: box[{i}] = {box[i]:g} is shorter than 2 (cutoff + skin) = {least:g}; "
                                 "minimum image needs every edge at least that long: a larger box, or a smaller "
                                 "cutoff or skin")  # fmt: skip
        self._list = nb.VerletList(self.cutoff, self.skin, n, None if box is None else box.copy(), self.exclude)
        self._forces_current = False  # the list's fs holds the forces at its xs
        self._energy: float | None = None  # the energy at its xs, when computed
        self._fs = np.empty((n, 3))
        self._slab_energy = np.empty(0)

    def restart(self) -> None:
        """Drop the neighbour list and the cached forces: the next evaluation builds afresh.

        Between builds a list's separations carry the positions of its build through
        wraps round the box, and the forces at a state are reused for the same state
        wrapped: both round differently from a list built at that state. A run that
        restarts its terms at each frame it records continues from the frame exactly
        as a run resumed from it, whose new term builds there (the build counters go on).
        """
        if self._list is not None:
            self._list.order = None
            self._forces_current = False
            self._energy = None

    def _ready(self) -> nb.VerletList:
        if self._list is None:
            raise ValueError(f"{self.label} is not part of a system: add it with ParticleSystem.add first")
        return self._list

    @property
    def builds(self) -> int:
        """Number of neighbour list builds so far."""
        return 0 if self._list is None else self._list.builds

    @property
    def build_seconds(self) -> float:
        """Wall time spent building neighbour lists (s)."""
        return 0.0 if self._list is None else self._list.build_seconds

    @property
    def pairs(self) -> np.ndarray:
        """The pairs of the current list, (m, 2) int64 particle indices: closer than rc + skin at the last build."""
        lst = self._ready()
        return lst.pairs() if lst.order is not None else np.zeros((0, 2), dtype=np.int64)

    # -- evaluation ----------------------------------------------------------------------
    def _at(self, x: np.ndarray) -> nb.VerletList:
        """The list, up to date for x, with xs = x; forgets the cached forces when x is new."""
        lst = self._ready()
        if not lst.update(x):
            self._forces_current = False
            self._energy = None
        return lst

    def _lengths(self, lst: nb.VerletList) -> tuple[np.ndarray, np.ndarray]:
        """(l of the listed pairs closer than rc, their mask over the list) for the NumPy profile."""
        l = np.empty(lst.size)
        pk.entry_lengths(lst.xs, lst.nbr, lst.start, lst.plain, lst.box, lst.inv_box, self.cutoff**2, l)
        inside = l >= 0.0
        return l[inside], inside

    def _evaluate(self, lst: nb.VerletList, energy: bool) -> None:
        """Forces into self._fs (sorted order) and, if ``energy``, the energy into self._energy."""
        S = lst.slab_lo.shape[0] - 1
        if self._slab_energy.shape[0] != S:
            self._slab_energy = np.zeros(S)
        if self.kind == pk.LENNARD_JONES:
            dphi, shift = self._no_entries, self.energy_shift
        else:
            l, inside = self._lengths(lst)
            dphi, shift = np.zeros(lst.size), 0.0
            with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
                dphi[inside] = self.dphi(l)
                if energy:
                    self._energy = float(np.sum(self.phi(l))) - self.energy_shift * len(l)
        compiled_energy = energy and self.kind == pk.LENNARD_JONES
        pk.pair_forces(lst.xs, lst.partners, lst.start, lst.slab_lo, lst.grid.next_slab, lst.box, lst.inv_box,
                       self.cutoff**2, self.kind, self._eps4, self._sigma2, shift, dphi, compiled_energy, self._fs,
                       self._slab_energy)  # fmt: skip
        if compiled_energy:
            self._energy = float(np.sum(self._slab_energy))
        self._forces_current = True

    def _entry_forces(self, lst: nb.VerletList, dphi: np.ndarray) -> np.ndarray:
        """The forces (n, 3) of the profile φ′ given per entry of the list (``dphi``), by the term's kernel."""
        fs, f = np.empty((lst.xs.shape[0], 3)), np.zeros((lst.xs.shape[0], 3))
        energy = np.zeros(lst.slab_lo.shape[0] - 1)
        pk.pair_forces(lst.xs, lst.partners, lst.start, lst.slab_lo, lst.grid.next_slab, lst.box, lst.inv_box,
                       self.cutoff**2, pk.PER_ENTRY, 0.0, 0.0, 0.0, dphi, False, fs, energy)  # fmt: skip
        pk.scatter_add(fs, lst.order, f)
        return f

    _no_entries = np.zeros(0)
    _eps4 = 0.0
    _sigma2 = 0.0

    def energy(self, x, v) -> float:
        with _threads_for(x.shape[0]):
            lst = self._at(x)
            if self._energy is None:
                self._evaluate(lst, energy=True)
        return self._energy

    def add_forces(self, x, v, f) -> None:
        with _threads_for(x.shape[0]):
            lst = self._at(x)
            if not self._forces_current:
                self._evaluate(lst, energy=False)
            pk.scatter_add(self._fs, lst.order, f)

    def add_jacobians(self, x, v, jac, definite) -> None:
        with _threads_for(x.shape[0]):
            self._add_jacobians(x, jac, definite)

    def _add_jacobians(self, x, jac, definite) -> None:
        lst = self._at(x)
        K = np.empty((lst.size, 3, 3))
        if self.kind == pk.LENNARD_JONES:
            dphi = d2phi = self._no_entries
        else:
            l, inside = self._lengths(lst)
            dphi, d2phi = np.zeros(lst.size), np.zeros(lst.size)
            with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
                dphi[inside], d2phi[inside] = self.dphi(l), self.d2phi(l)
        pk.pair_blocks(lst.xs, lst.nbr, lst.start, lst.plain, lst.box, lst.inv_box, self.cutoff**2, self.kind,
                       self._eps4, self._sigma2, dphi, d2phi, bool(definite), K)  # fmt: skip
        jac.add_pair_blocks(lst.pairs(), dfdx=K)

    def __repr__(self) -> str:
        return f"{self.label}(cutoff={self.cutoff:g}, shift={self.shift}, skin={self.skin:g})"


class LennardJones(CutoffPair):
    """The Lennard-Jones potential, cut off at rc: U = Σ_{l < rc} 4ε[(σ/l)¹² − (σ/l)⁶] (− U(rc) if shift).

    The compiled fast path of :class:`CutoffPair` (profile ``_pair_kernels.lj_squared``, in r² = l²)::

        φ′(l) = −(24ε/l) [2 (σ/l)¹² − (σ/l)⁶],   φ″(l) = (24ε/l²) [26 (σ/l)¹² − 7 (σ/l)⁶]

    ``cutoff`` is a length, in the units of ``sigma`` and the positions (not a multiple of
    σ): the usual rc = 2.5σ is ``cutoff=2.5 * sigma``. Unshifted, the energy jumps by
    −U(rc) ≈ 0.0163ε (rc = 2.5σ) each time a pair crosses rc; ``shift=True`` removes
    the jump. In reduced units (ε = σ = m = 1) the defaults are the common liquid-argon
    model (Verlet 1967: rc = 2.5σ).

    Parameters
    ----------
    epsilon : float, optional
        ε > 0 (J), default 1 (reduced units): the depth of the well, at l = 2^(1/6) σ.
    sigma : float, optional
        σ > 0 (m), default 1 (reduced units): where φ = 0.
    cutoff : float, optional
        rc > 0 (m), in the unit of σ and the positions; default 2.5.
    shift : bool, optional
        Subtract φ(rc) from every pair's energy (default False).
    exclude : None or (m, 2) int array, optional
        Pairs that never interact: removed from the lists.
    skin : float, optional
        Verlet skin >= 0 (m), default 0.3.

    Raises
    ------
    ValueError
        If ``epsilon``, ``sigma`` or ``cutoff`` is not > 0, or as :class:`CutoffPair`.

    References
    ----------
    J. E. Lennard-Jones, "On the determination of molecular fields", Proc. R. Soc. Lond. A
    106, 463 (1924). Allen & Tildesley, *Computer Simulation of Liquids*, §1.4.2.

    Examples
    --------
    >>> import numpy as np
    >>> import potentia as pt
    >>> from potentia.terms.cutoff import LennardJones
    >>> s = pt.ParticleSystem([[0.0, 0.0, 0.0], [2 ** (1 / 6), 0.0, 0.0]])
    >>> lj = s.add(LennardJones(epsilon=1.0, sigma=1.0, cutoff=2.5))
    >>> round(s.potential_energy(), 12)   # the bottom of the well: −ε
    -1.0
    """

    kind = pk.LENNARD_JONES
    epsilon = property(lambda self: self._epsilon, doc="ε (J), or in reduced units; read-only.")
    sigma = property(lambda self: self._sigma, doc="σ (m), or in reduced units; read-only.")

    def __init__(self, epsilon: float = 1.0, sigma: float = 1.0, cutoff: float = 2.5, shift: bool = False,
                 exclude=None, skin: float = 0.3) -> None:  # fmt: skip
        self._epsilon = check.scalar(epsilon, f"{self.label}: epsilon", positive=True)
        self._sigma = check.scalar(sigma, f"{self.label}: sigma", positive=True)
        super().__init__(cutoff, shift=shift, exclude=exclude, skin=skin)
        self._eps4 = 4.0 * self.epsilon
        self._sigma2 = self.sigma**2

    def _profiles(self, l: np.ndarray, k: int) -> np.ndarray:
        """Row k of (φ, φ′, φ″) at the lengths l, from the compiled profile the kernels use (``pk.lj_profile``)."""
        l = np.asarray(l, dtype=np.float64)
        return pk.lj_profiles(np.ascontiguousarray(l.reshape(-1)), self._eps4, self._sigma2)[k].reshape(l.shape)

    parameters = ("epsilon", "sigma")

    @derivatives_doc(
        """∂f/∂ε or ∂f/∂σ: the forces of every pair closer than rc of the profile ∂φ′/∂θ (note §4).

        φ is linear in ε, so ∂φ′/∂ε = φ′/ε; and φ is a function of l/σ, so ∂φ′/∂σ = −(φ′ + l φ″)/σ,
        both from the compiled profile (``_pair_kernels.lj_profile``) and lifted to forces by the term's
        own kernel (f_i = −(∂φ′/∂θ) u). The energy shift of ``shift=True`` moves no force.""",
        ('name : {"epsilon", "sigma"}', "ε (energy) or σ (length), scalars."),
        SCALAR,
        ("(1, n, 3) float64", "∂f_i/∂θ (force per unit of θ)."),
    )
    def parameter_derivatives(self, name: str, x: np.ndarray, v: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        self._check_parameter(name)
        with _threads_for(x.shape[0]):
            lst = self._at(x)
            l, inside = self._lengths(lst)
            dphi = np.zeros(lst.size)
            if name == "epsilon":
                dphi[inside] = self.dphi(l) / self.epsilon
            else:
                dphi[inside] = -(self.dphi(l) + l * self.d2phi(l)) / self.sigma
            return whole(self._entry_forces(lst, dphi))

    @setter_doc(
        "Set ``epsilon`` ε (energy) or ``sigma`` σ (length), scalars > 0.",
        '{"epsilon", "sigma"}',
        ("float", "The new value, > 0."),
        "not > 0",
    )
    def set_parameter(self, name: str, values) -> None:
        self._check_parameter(name)
        value = float(validated(self, name, values, positive=True))
        if name == "epsilon":
            self._epsilon, self._eps4 = value, 4.0 * value
        else:
            self._sigma, self._sigma2 = value, value**2
        # φ(rc) and the cached forces and energy were those of the old values; the list depends on rc alone
        self._energy_shift, self._forces_current, self._energy = None, False, None

    def phi(self, l: np.ndarray) -> np.ndarray:
        """φ(l) = 4ε[(σ/l)¹² − (σ/l)⁶], shape (m,).

        Parameters
        ----------
        l : (m,) float64
            The lengths (m) of the listed pairs closer than rc.

        Returns
        -------
        (m,) float64
            φ(l) of each pair (J).
        """
        return self._profiles(l, 0)

    def dphi(self, l: np.ndarray) -> np.ndarray:
        """φ′(l) = −(24ε/l)[2(σ/l)¹² − (σ/l)⁶], shape (m,).

        Parameters
        ----------
        l : (m,) float64
            The lengths (m) of the listed pairs closer than rc.

        Returns
        -------
        (m,) float64
            φ′(l) of each pair (N).
        """
        return self._profiles(l, 1)

    def d2phi(self, l: np.ndarray) -> np.ndarray:
        """φ″(l) = (24ε/l²)[26(σ/l)¹² − 7(σ/l)⁶], shape (m,).

        Parameters
        ----------
        l : (m,) float64
            The lengths (m) of the listed pairs closer than rc.

        Returns
        -------
        (m,) float64
            φ″(l) of each pair (N/m).
        """
        return self._profiles(l, 2)

    def __repr__(self) -> str:
        return (f"LennardJones(epsilon={self.epsilon:g}, sigma={self.sigma:g}, cutoff={self.cutoff:g}, "
                f"shift={self.shift}, skin={self.skin:g})")  # fmt: skip
