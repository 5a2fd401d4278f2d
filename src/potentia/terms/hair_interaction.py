"""Hair–hair interaction through a background grid: :class:`HairInteraction`."""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from .. import _validate as check
from . import _grid as grid
from .base import Term
from .parameters import SCALAR, derivatives_doc, setter_doc, validated, whole

if TYPE_CHECKING:
    from ..assembly import JacobianAccumulator
    from ..system import ParticleSystem

#: The most grid nodes :class:`HairInteraction` lays over the particles' bounding box
#: (dense storage: about 40 bytes a node, most of it touched only near particles).
MAX_NODES = 2**24


class _Grid:
    """The grid of one state: the particles sorted by cell, the nodes' masses and momenta (``_grid.py``).

    Buffers are kept between evaluations, and grown when a bounding box needs more.
    """

    def __init__(self, h: float) -> None:
        self.h = h
        self.inv_h = 1.0 / h
        self.h3inv = 1.0 / h**3
        self.lo = np.zeros(3, dtype=np.int64)
        self.cd = np.ones(3, dtype=np.int64)
        self.starts = np.zeros(1, dtype=np.int64)
        self.G = np.zeros((0, 4))  # per node: (M_c, P_c)
        self.ghost = np.zeros((0, 4))
        self._bounds = np.zeros(grid.CHUNKS + 1, dtype=np.int64)
        self.finite = True
        self.generation = 0  # counts the grids built
        self._lohi = np.zeros((2, 3))
        self._valid = False
        self._n = -1

    def _allocate(self, n: int) -> None:
        self._n = n
        self.x = np.empty((n, 3))  # the positions of the grid
        self.keys = np.empty(n, dtype=np.int64)
        self.order = np.empty(n, dtype=np.int64)
        self.rank = np.empty(n, dtype=np.int64)
        self.R = np.empty((n, 8))  # the particles in cell order: (t, corner node, m, v)
        self.F = np.empty((n, 3))  # their forces
        self.C = np.empty((n, 7))  # and definite blocks (coefficients)
        self._valid = False

    def update(self, x: np.ndarray, v: np.ndarray, m: np.ndarray, reuse: bool = False) -> bool:
        """Make the grid that of state (x, v); False if a position is not finite.

        With ``reuse``, a grid built at the same positions x is kept (for what depends on the
        positions only: the masses M_c, the energy, the definite blocks).
        """
        n = x.shape[0]
        if n != self._n:
            self._allocate(n)
        if reuse and self._valid and grid.same(x, self.x):
            return self.finite
        self._valid = False
        self.generation += 1
        grid.copy_bounds(x, self.x, self.inv_h, self._lohi)
        self.finite = bool(np.isfinite(self._lohi).all())
        if not self.finite:
            self._valid = True
            return False
        lo, hi = self._lohi
        cd = hi - lo + 1.0
        nodes = float(np.prod(cd + 1.0))
        if nodes > MAX_NODES:
            extent = ", ".join(f"{e:.3g}" for e in np.ptp(x, axis=0))
            raise ValueError(
                f"HairInteraction: cell_size = {self.h:g} m lays {nodes:.3g} grid nodes over the particles' bounding "
                f"box ({extent} m), more than MAX_NODES = {MAX_NODES}; use a larger cell_size"
            )
        self.lo[:] = lo
        self.cd[:] = cd
        cells = int(np.prod(self.cd))
        if self.starts.shape[0] < cells + 1:
            self.starts = np.empty(cells + 1 + cells // 4, dtype=np.int64)
        if self.G.shape[0] < int(nodes):
            self.G = np.empty((int(nodes) + int(nodes) // 4, 4))
        plane = int((self.cd[1] + 1) * (self.cd[2] + 1))
        ghosts = min(grid.CHUNKS, max(1, grid.GHOST_NODES // plane)) * plane  # the chunks' private planes
        if self.ghost.shape[0] < ghosts:
            self.ghost = np.empty((ghosts + ghosts // 4, 4))
        grid.sort_cells(x, v, m, self.inv_h, self.lo, self.cd, self.keys, self.starts, self.order, self.rank, self.R)
        grid.splat(self.cd, self.starts, self.R, self.G, self.ghost, self._bounds)
        self._valid = True
        return True

    def evaluate(self, mu: float, k: float, rho0: float, with_blocks: bool) -> None:
        """F (and, ``with_blocks``, C) of the current grid, in cell order: :func:`_grid.forces`."""
        grid.forces(self.inv_h, self.cd, self.R, self.G, mu, k, rho0, self.h3inv, with_blocks, self.F, self.C)

    def sums(self, k: float, rho0: float) -> tuple[float, float, float]:
        """(U, Σ_c M_c, Σ_c M_c²) of the current grid (:func:`_grid.node_sums`)."""
        return grid.node_sums(self.cd, self.starts, self.G, k, rho0, self.h3inv)


class HairInteraction(Term):
    """Strands exchanging momentum through a background grid: friction and density repulsion.

    The volumetric hair model of Petrovic, Henne & Anderson (2005), as production real-time
    hair uses it. A regular grid of spacing h (``cell_size``) with nodes at the integer
    multiples of h is laid over the particles' current bounding box on every evaluation;
    particle i weighs w_ic on the 8 nodes of its cell (trilinear weights, Σ_c w_ic = 1).
    The particles' masses and momenta are splatted onto the nodes::

        M_c = Σ_j w_jc m_j,   P_c = Σ_j w_jc m_j v_j,   V_c = P_c / M_c,   ρ_c = M_c / h³

    **Friction** pulls each particle towards the grid's velocity at its position,
    v̄_i = Σ_c w_ic V_c (the same weights)::

        f_i = −μ m_i (v_i − v̄_i)

    Since Σ_i m_i v̄_i = Σ_c V_c M_c = Σ_j m_j v_j, the forces sum to zero: total linear
    momentum is conserved exactly (to rounding), and a uniform velocity field feels none.
    Friction has no potential.

    **Repulsion** is the exact gradient of the potential of the excess density::

        U = k/2 Σ_c max(ρ_c − ρ0, 0)²,   f_i = −k (m_i / h³) Σ_c max(ρ_c − ρ0, 0) ∇w_ic

    (∂ρ_c/∂x_i = m_i ∇w_ic / h³). The weights are smooth inside a cell, so forces and
    Jacobians are exact there; across cell faces ∇w jumps, and so does the repulsion force.

    **Jacobians.** ``definite=False`` gives the exact ∂f/∂x and ∂f/∂v, which couple every two
    particles that share a node: ∂f_i/∂v_j = −μ m_i (δ_ij − Σ_c w_ic w_jc m_j / M_c) I,
    the friction's ∂f/∂x through the weights and V_c, and the repulsion's Hessian (pair blocks
    over all neighbouring pairs, O(n × neighbours): for checking and small systems).
    ``definite=True`` (implicit Euler's default) gives per-particle blocks only, symmetric and
    negative semi-definite, and takes the coupling to other particles explicitly, in the force
    at the start of the step:

    - friction, the self part of the exact ∂f_i/∂v_i: −μ m_i (1 − s_i) I with
      s_i = Σ_c w_ic² m_i / M_c ∈ [0, 1]. A particle alone in its cells (s_i = 1) feels no
      friction and gets no block; in a crowd (s_i → 0) the block tends to −μ m_i I;
    - repulsion, the self Gauss–Newton block −k (m_i / h³)² Σ_c [ρ_c > ρ0] ∇w_ic ∇w_icᵀ
      (the indefinite term in ∇²w dropped).

    Per-particle blocks stay within strands, so implicit Euler's strand solver
    (``solver="strands"``) still applies. The price of the explicit coupling is that the
    implicit friction block damps a particle's response to every force, common motion
    included: a dense bundle falling freely accelerates at g / (1 + h μ (1 − s_i)) rather
    than g, and a step conserves momentum only to O(h μ). Keep h μ well below 1, or use an
    explicit integrator, where friction conserves momentum exactly.

    **Grid and cost.** Stored densely over the bounding box (at most :data:`MAX_NODES`
    nodes; a larger box is refused in one line naming cell_size), O(n + cells) per
    evaluation (``terms/_grid.py``): a counting sort of the particles by cell, a splat in
    parallel over chunks of slabs of cells (each chunk writes its own node planes, and the
    plane it shares with the chunk below into a private copy, added afterwards: no two
    threads write one node), the forces in parallel over particles in cell order, and back
    to the particles. The chunks depend on the state only, so the results are the same bits
    on every run and on any number of threads. Once ``add_jacobians(definite=True)`` has
    been called, each ``add_forces`` makes the definite blocks on the way, and the next
    ``add_jacobians(definite=True)`` at the same positions only checks them and hands them
    out: the grid is built once per implicit step. The blocks handed to ``jac`` are the
    term's own buffers, overwritten by its next ``add_forces`` or ``add_jacobians``.

    Parameters
    ----------
    cell_size : float
        h, the grid spacing (m), > 0. Take it at least the spacing of the points along the
        strands, or the density is grainy.
    friction : float
        μ >= 0 (1/s).
    repulsion : float
        k >= 0 (J m⁶/kg²: U in J for ρ in kg/m³).
    rest_density : float or None
        ρ0 > 0 (kg/m³), the density above which repulsion acts. None (default): the
        mass-weighted mean node density of the system's positions when the term is added,
        ρ̄ = Σ_c M_c ρ_c / Σ_c M_c = Σ_c M_c² / (h³ Σ_c M_c), the density at which the average
        unit of mass sits; the denser parts of the initial shape (near the roots, say) are
        then pushed apart from the first step, which gives hair its volume. The value used
        is :attr:`rest_density` once bound. Give the largest initial node density for an
        initial shape free of repulsion.

    Attributes
    ----------
    rest_density : float or None
        ρ0 in use (None until the term is added to a system when it was not given).

    Notes
    -----
    Every particle takes part in the grid, fixed ones included: fixed roots, at rest, hold the
    hair near the scalp back. Only friction conserves momentum: the lattice is fixed in space,
    so the repulsion's U changes when the whole hair is translated by a fraction of a cell, and
    its forces need not sum to zero (they are the exact −∇U, so energy is conserved). Forces
    and Jacobians are piecewise smooth, with kinks where a particle crosses a cell face or a
    node crosses ρ0: :func:`~potentia.check_derivatives` agrees wherever no particle lies
    within its difference step of a face. Far from the origin (|x| / h beyond about 10⁸) the
    fractional coordinates, and so the weights, lose precision.

    References
    ----------
    L. Petrovic, M. Henne, J. Anderson, "Volumetric Methods for Simulation and Rendering of
    Hair", Pixar Technical Memo #06-08 (2005).
    """

    parameters = ("friction", "repulsion")
    uses_masses = True

    def __init__(self, cell_size: float, friction: float, repulsion: float, rest_density: float | None = None) -> None:
        self.cell_size = check.scalar(cell_size, "HairInteraction: cell_size", positive=True)
        self.friction = _non_negative(friction, "HairInteraction: friction")
        self.repulsion = _non_negative(repulsion, "HairInteraction: repulsion")
        self._given_density = rest_density is not None
        self.rest_density = (
            None if rest_density is None else check.scalar(rest_density, "HairInteraction: rest_density", positive=True)
        )
        self._grid = _Grid(self.cell_size)
        self._masses = np.zeros(0)
        self._all = np.zeros((0, 1), dtype=np.int64)
        self._blocks_wanted = False
        self._blocks_of = -1

    def bind(self, system: ParticleSystem) -> None:
        super().bind(system)
        if system.box is not None:  # strands across a face would not meet: the grid has no images
            raise ValueError(f"{self.label}: its grid does not wrap round a periodic box (box = "
                             f"{' × '.join(f'{e:g}' for e in system.box)}); use it in open space")  # fmt: skip
        self._masses = system.masses
        # (n, 1): one single-particle element per particle, passed to add_blocks as the same array on every call.
        # The strand solver keys its layout of a term's blocks by the identity of the elements jac.parts() returns,
        # and for add_particle_blocks' 1-d indices those are a new reshape on every call: it would lay them out
        # again on every step.
        self._all = np.arange(system.n, dtype=np.int64).reshape(-1, 1)
        self._grid = _Grid(self.cell_size)
        self._K = np.zeros((system.n, 3, 3))
        self._D = np.zeros((system.n, 3, 3))
        self._blocks_of = -1
        if not self._given_density:
            self.rest_density = self.mean_density(system.x) if system.n else 0.0

    def mean_density(self, x: np.ndarray) -> float:
        """ρ̄ = Σ_c M_c² / (h³ Σ_c M_c) (kg/m³), the mass-weighted mean node density at positions x (n, 3).

        The default ``rest_density``; 0 when no particle has mass.
        """
        x = np.ascontiguousarray(x, dtype=np.float64).reshape(-1, 3)
        if not self._grid.update(x, np.zeros_like(x), self._masses):
            raise ValueError("HairInteraction: a position is not finite")
        _, mass, square = self._grid.sums(0.0, 0.0)
        return square * self._grid.h3inv / mass if mass > 0.0 else 0.0

    # -- the term -------------------------------------------------------------------
    def energy(self, x: np.ndarray, v: np.ndarray) -> float:
        """U = k/2 Σ_c max(ρ_c − ρ0, 0)² (J), the repulsion's potential (friction has none)."""
        if self.repulsion == 0.0 or x.shape[0] == 0:
            return 0.0
        if not self._grid.update(x, v, self._masses, reuse=True):
            return float("nan")
        return float(self._grid.sums(self.repulsion, self.rest_density)[0])

    def add_forces(self, x: np.ndarray, v: np.ndarray, f: np.ndarray) -> None:
        """Add f_i = −μ m_i (v_i − v̄_i) − k (m_i / h³) Σ_c max(ρ_c − ρ0, 0) ∇w_ic into f (n, 3).

        Once definite blocks have been asked for, they are made here too, for the next
        ``add_jacobians(definite=True)`` at these positions.
        """
        if (self.friction == 0.0 and self.repulsion == 0.0) or x.shape[0] == 0:
            return
        g = self._grid
        if not g.update(x, v, self._masses):
            f += np.nan
            return
        blocks = self._blocks_wanted
        g.evaluate(self.friction, self.repulsion, self.rest_density, blocks)
        self._scatter(f, True, blocks)

    def _scatter(self, f, with_forces: bool, with_blocks: bool) -> None:
        g = self._grid
        grid.scatter(g.rank, g.F, g.C, with_forces, with_blocks, self.repulsion > 0.0, self.friction > 0.0,
                     f, self._K, self._D)  # fmt: skip
        self._blocks_of = g.generation if with_blocks else -1  # the grid whose blocks _K and _D hold

    def add_jacobians(self, x: np.ndarray, v: np.ndarray, jac: JacobianAccumulator, definite: bool) -> None:
        """Add the exact blocks (pairs that share a node), or with ``definite`` per-particle ones (see the class)."""
        mu, k = self.friction, self.repulsion
        if (mu == 0.0 and k == 0.0) or x.shape[0] == 0:
            return
        if definite:
            self._add_definite(x, v, jac)
        else:
            self._add_exact(x, v, jac)

    def _add_definite(self, x, v, jac) -> None:
        mu, k, g = self.friction, self.repulsion, self._grid
        self._blocks_wanted = True
        # made by add_forces on the current grid, which is that of these positions
        fresh = self._blocks_of == g.generation and g.finite and grid.same(x, g.x)
        if not fresh:
            if g.update(x, v, self._masses, reuse=True):  # the blocks depend on the positions only
                g.evaluate(mu, k, self.rest_density, True)
                self._scatter(g.F, False, True)
            else:
                self._K.fill(np.nan)
                self._D.fill(np.nan)
        n = x.shape[0]
        dfdx = self._K.reshape(n, 1, 1, 3, 3) if k > 0.0 else None
        dfdv = self._D.reshape(n, 1, 1, 3, 3) if mu > 0.0 else None
        jac.add_blocks(self._all, dfdx=dfdx, dfdv=dfdv)

    def _add_exact(self, x, v, jac) -> None:
        mu, k, g, m, rho0 = self.friction, self.repulsion, self._grid, self._masses, self.rest_density
        n = x.shape[0]
        if not g.update(x, v, m):
            nan = np.full((n, 1, 1, 3, 3), np.nan)
            jac.add_blocks(self._all, dfdx=nan, dfdv=nan)
            return
        pairs = grid.neighbour_pairs(x, g.inv_h, g.lo, g.cd, g.starts, g.order)
        Kp = np.empty((len(pairs), 2, 2, 3, 3))
        Dp = np.empty((len(pairs), 2, 2, 3, 3))
        grid.exact_pair_blocks(x, v, m, g.inv_h, g.lo, g.cd, g.G, mu, k, rho0, g.h3inv, pairs, Kp, Dp)
        Ks, Ds = np.empty((n, 3, 3)), np.empty((n, 3, 3))
        grid.exact_self_blocks(x, v, m, g.inv_h, g.lo, g.cd, g.G, mu, k, rho0, g.h3inv, Ks, Ds)
        jac.add_blocks(pairs, dfdx=Kp, dfdv=Dp if mu > 0.0 else None)
        jac.add_blocks(self._all, dfdx=Ks.reshape(n, 1, 1, 3, 3), dfdv=Ds.reshape(n, 1, 1, 3, 3) if mu > 0.0 else None)

    @derivatives_doc(
        """∂f/∂μ or ∂f/∂k: the forces are linear in both, so these are the term's own forces at (μ, k) = (1, 0)
        and (0, 1): −m_i (v_i − v̄_i) and −(m_i / h³) Σ_c max(ρ_c − ρ0, 0) ∇w_ic (Petrovic et al. 2005).""",
        ('name : {"friction", "repulsion"}', "μ (1/s) or k (J m⁶/kg²), scalars."),
        SCALAR,
        ("(1, n, 3) float64", "∂f_i/∂θ (N s or N per J m⁶/kg²)."),
    )
    def parameter_derivatives(self, name: str, x: np.ndarray, v: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        self._check_parameter(name)
        f = np.zeros_like(x)
        g = self._grid
        if x.shape[0] and g.update(x, v, self._masses):
            mu, k = (1.0, 0.0) if name == "friction" else (0.0, 1.0)
            g.evaluate(mu, k, self.rest_density, False)
            grid.scatter(g.rank, g.F, g.C, True, False, k > 0.0, mu > 0.0, f, self._K, self._D)
        elif x.shape[0]:
            f.fill(np.nan)
        return whole(f)

    @setter_doc(
        "Set ``friction`` μ (1/s) or ``repulsion`` k (J m⁶/kg²), scalars >= 0.",
        '{"friction", "repulsion"}',
        ("float", "The new value, >= 0."),
    )
    def set_parameter(self, name: str, values) -> None:
        self._check_parameter(name)
        setattr(self, name, float(validated(self, name, values)))
        self._blocks_of = -1  # the definite blocks kept were made with the old coefficients

    def mass_derivatives(self, x: np.ndarray, v: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Not provided: refused (see :meth:`Term.mass_derivatives`).

        The grid's forces depend on every mass through the nodes' M_c, V_c and ρ_c, coupling all the particles
        that share a node; their derivatives are not written out.

        Parameters
        ----------
        x : (n, 3) float64
            Positions (m).
        v : (n, 3) float64
            Velocities (m/s).

        Returns
        -------
        tuple of ndarray
            Never: it raises.

        Raises
        ------
        NotImplementedError
            Always, in one line.
        """
        raise NotImplementedError("HairInteraction: the derivatives of its forces with respect to the masses (through "
                                  "the grid's M_c, V_c and ρ_c) are not provided; differentiate with respect to the "
                                  "masses without it")  # fmt: skip

    def __repr__(self) -> str:
        rho = "None" if self.rest_density is None else f"{self.rest_density:g}"
        return (
            f"HairInteraction(cell_size={self.cell_size:g}, friction={self.friction:g}, "
            f"repulsion={self.repulsion:g}, rest_density={rho})"
        )


def _non_negative(value, name: str) -> float:
    value = check.scalar(value, name)
    if value < 0.0:
        raise ValueError(f"{name} = {value:g} must be >= 0")
    return value
