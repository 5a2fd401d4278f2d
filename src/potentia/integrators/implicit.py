"""Linearised backward Euler (Baraff & Witkin 1998, "Large Steps in Cloth Simulation")."""

from __future__ import annotations

import numbers
import warnings

import numpy as np
import scipy.linalg as la
import scipy.sparse as sp
import scipy.sparse.linalg as spla

from .. import _validate as check
from ..errors import SolverError
from .base import Integrator
from .newton import converge
from .strands import NotStrandShaped, PlanKey, StrandPlan

SOLVERS = ("auto", "strands", "general", "banded", "direct", "cg")

#: "auto" uses the banded Cholesky solver while N b², its operation count for
#: N unknowns and half-bandwidth b, stays below this (about 0.05 s here).
#: Chains and hair strands numbered along the strand have b = 3·2 + 2 = 8 with
#: bend springs, so any number of them qualifies; a sheet of c columns has
#: b ≈ 3c, so small sheets do.
BANDED_WORK_LIMIT = 2e8
#: The strand solver is one parallel kernel per step, so waking a second thread
#: pays from about this many particles (the 4,800-particle hair scene: 437
#: steps/s on one thread, 594 on two).
STRAND_PARALLEL_MIN = 1000
#: "auto" uses the sparse LU factorisation up to this many unknowns when the
#: matrix is not banded (sheets); conjugate gradients above.
DIRECT_LIMIT = 60_000


class ImplicitEuler(Integrator):
    """Baraff & Witkin's linearised backward Euler (NOTES.md)::

        (M − h D − h² K) Δv = h (f0 + h K v0),    v1 = v0 + Δv,    x1 = x0 + h v1

    with K = ∂f/∂x and D = ∂f/∂v at the start of the step, and f0 at the state
    of the step's start and the time of its end (``system.time`` + h). The
    degrees of freedom of fixed and driven particles are taken out of the
    solve (equivalent to Baraff & Witkin's filtered CG): a driven particle's
    prescribed change Δv_d (0 for a fixed one) moves to the right-hand side,
    b −= A[:, d] Δv_d, and its row and column are replaced by the identity
    with b_d = Δv_d, so its Δv is exactly the prescribed one and the particles
    it pulls on feel its motion within the step.

    Parameters
    ----------
    definite : bool
        Use the negative semi-definite Jacobians (default True: compressed
        springs clamped, see ``ParticleSystem.jacobians``). With all built-in
        terms the matrix is then symmetric positive definite.
    solver : {"auto", "strands", "general", "banded", "direct", "cg"}
        How the linear system is solved. "strands" is the strand solver of
        :mod:`potentia.integrators.strands`: when every element couples
        particles of one strand (hair, ropes: consecutive particles, springs,
        bend triples, per-particle colliders and fields, fixed roots), the
        matrix is one band per strand, and one compiled pass per strand
        evaluates the terms' blocks into its band, factors and solves it, in
        parallel over strands, with no sparse matrix. "auto" uses it whenever
        it applies (``definite=True`` and a strand-shaped system), and
        otherwise the general path below; a term of the user's own that keeps
        it from applying is named in a one-time warning. "strands" asks for it
        and raises a ValueError naming the first term and element that couples
        two strands, and a SolverError naming the strand whose matrix is not
        positive definite (where "auto" solves that step on the general path).

        The general path assembles K and D as sparse matrices ("general" is
        "auto" without the strand solver). Its matrix has the sparsity of the
        connectivity. For chains and strands (the hair scenes) it is banded:
        "banded" is LAPACK's banded Cholesky (``pbtrf``), O(N b²) for
        half-bandwidth b, linear in the particle count. For sheets the band is
        wide and a banded or sparse direct factorisation fills in
        (SuperLU took 5 s for a 316 x 316 sheet here), so "cg" is
        Jacobi-preconditioned conjugate gradients, warm-started from the
        previous step, to a relative residual of ``rtol``. "direct" is
        SuperLU with a minimum-degree ordering, for anything else (also
        non-symmetric matrices). "auto" picks banded when the matrix is
        symmetric and N b² is at most ``BANDED_WORK_LIMIT``, else direct up
        to ``DIRECT_LIMIT`` unknowns, else cg (direct if not symmetric), and
        falls back to direct when Cholesky finds the matrix indefinite or CG
        does not converge. A solve that fails after these fallbacks (a singular
        matrix, non-finite entries, or CG asked for explicitly that does not
        converge) raises :class:`~potentia.errors.SolverError`, which the
        simulator reports as a :class:`~potentia.SimulationError` naming the step.
    rtol : float
        Relative residual ‖b − A Δv‖ / ‖b‖ at which CG stops (default 1e-6:
        the step's own error is O(h), and Baraff & Witkin also stop early).
    newton_tol : float or None
        None (default): the linearised step above, one solve per step. A number > 0: each
        step is converged backward Euler, M (v1 − v0) = h f(x0 + h v1, v1, t1), solved by
        Newton's method from the linearised step until the residual's norm over the free
        degrees of freedom is at most ``newton_tol`` times ‖M v0‖ + h ‖f(x0, v0)‖ (the
        step's momentum scale, kg m/s); see :mod:`potentia.integrators.newton`, which also
        says how the strand solver iterates. :func:`potentia.gradients` needs it.
    max_newton : int
        Most Newton corrections per step (default 8); a step that has not converged by
        then raises :class:`~potentia.errors.SolverError`, reported by the simulator as a
        :class:`~potentia.SimulationError` naming the step.

    Examples
    --------
    >>> import potentia as pt
    >>> s = pt.ParticleSystem([[0.0, 0.0, 0.0], [1.2, 0.0, 0.0]], masses=1.0, fixed=[0])
    >>> _ = s.add(pt.Spring([[0, 1]], stiffness=100.0, rest_length=1.0))
    >>> sim = pt.Simulator(s, 0.01, integrator=pt.ImplicitEuler(newton_tol=1e-12))
    >>> sim.step(10)
    >>> bool(s.x[1, 0] < 1.2)
    True
    """

    name = "implicit_euler"

    def __init__(
        self,
        definite: bool = True,
        solver: str = "auto",
        rtol: float = 1e-6,
        newton_tol: float | None = None,
        max_newton: int = 8,
    ) -> None:
        if solver not in SOLVERS:
            raise ValueError(f"unknown solver {solver!r}; valid solvers: {', '.join(SOLVERS)}")
        self.definite = bool(definite)
        self.solver = solver
        self.rtol = float(rtol)
        if newton_tol is not None:
            newton_tol = check.scalar(newton_tol, "ImplicitEuler: newton_tol", positive=True)
        self.newton_tol: float | None = newton_tol
        if isinstance(max_newton, bool) or not isinstance(max_newton, numbers.Integral) or max_newton < 1:
            raise ValueError(f"ImplicitEuler: max_newton must be an integer >= 1, got {max_newton!r}")
        self.max_newton = int(max_newton)
        #: Newton corrections the last step took (0 without ``newton_tol``), and its last relative residual.
        self.last_newton_iterations: int = 0
        self.last_residual: float | None = None
        #: Which solver the last step used, and CG's iteration count.
        self.last_solver: str | None = None
        self.last_iterations: int = 0
        self._guess: np.ndarray | None = None
        self._plan: StrandPlan | None = None  # the strand solver's plan for the last system
        self._declined: PlanKey | None = None  # the system for which it does not apply
        self._warned = False
        # (indptr and fixed mask it belongs to, diagonal positions, entries in fixed rows or
        # columns, diagonal positions of fixed unknowns, half-bandwidth)
        self._pattern: tuple | None = None

    def advance(self, system, dt):
        """(x1, v1) one backward Euler step after the system's state; ``system.time`` is left at the step's end.

        The forces are evaluated at the step's end, so ``system.time`` is moved there first and left
        there (the :class:`~potentia.Simulator` sets it back); ``x`` and ``v`` are not changed. With
        ``newton_tol`` the step is converged by :func:`potentia.integrators.newton.converge`.
        """
        if self.newton_tol is not None:
            return converge(self, system, dt)
        return self.linearised(system, dt)

    def linearised(self, system, dt):
        """(x1, v1) of the linearised step (the class docstring); ``system.time`` is left at the step's end."""
        system.time += dt  # backward Euler evaluates at the step's end, f(x1, v1, t1), linearised at (x0, v0)
        dvp = self._prescribed_change(system, dt)
        if self.solver in ("auto", "strands"):
            out = self._strand_step(system, dt, dvp)
            if out is not None:
                self.last_solver = "strands"
                return out
        x0, v0 = system.x, system.v
        f0 = system.forces(x0, v0).ravel()
        K, D = system.jacobians(x0, v0, definite=self.definite)
        b = dt * (f0 + dt * (K @ v0.ravel()))
        fixed = np.repeat(system.fixed, 3)
        prescribed = np.zeros(3 * system.n) if dvp is None else dvp.ravel()
        if dvp is not None:  # the driven Δv_d moves to the right-hand side: b −= A[:, d] Δv_d, A = M − h D − h² K
            b += dt * (D @ prescribed) + dt * dt * (K @ prescribed)
        A, diagonal, bandwidth = self._matrix(np.repeat(system.masses, 3), K, D, dt, system.fixed)
        del K, D
        dv = np.zeros(3 * system.n)
        if diagonal is not None:  # fixed degrees of freedom decoupled in place: Δv prescribed there (0 if fixed)
            b[fixed] = prescribed[fixed]
            dv[:] = self.solve(A, b, diagonal=diagonal, half_bandwidth=bandwidth)
            dv[fixed] = prescribed[fixed]  # already so to rounding: the identity rows
        else:  # a matrix of another pattern: remove the fixed degrees of freedom
            free = np.flatnonzero(~fixed)
            dv[free] = self.solve(A[free][:, free], b[free])
            dv[fixed] = prescribed[fixed]
        v1 = v0 + dv.reshape(-1, 3)
        return x0 + dt * v1, v1

    def _prescribed_change(self, system, dt) -> np.ndarray | None:
        """Δv (n, 3) of the driven particles over the step (zero elsewhere), or None when none is driven."""
        if not system.has_drives:
            return None
        xp, vp = self.buffer("xp", system.n), self.buffer("vp", system.n)
        system.prescribe(xp, vp, system.time)
        dvp = self.buffer("dvp", system.n)
        dvp.fill(0.0)
        dvp[system.driven] = vp[system.driven] - system.v[system.driven]
        return dvp

    @property
    def parallel_min_particles(self) -> int | None:
        """Fewer threads only below STRAND_PARALLEL_MIN particles while the strand solver may apply."""
        if self.solver in ("auto", "strands") and self._declined is None:
            return STRAND_PARALLEL_MIN
        return None

    def reset(self) -> None:
        """Forget the strand solver's plan (made on the first step), e.g. after writing new particle indices into a
        term's index arrays in place. (Parameters are read afresh every step, and new index arrays are noticed.)"""
        self._plan = None
        self._declined = None

    def _strand_step(self, system, dt, dvp=None):
        """(x1, v1) by the strand solver, or None where the general path is to take this step."""
        try:
            if self._plan is None or not self._plan.key.matches(system, self.definite):
                if self._declined is not None and self._declined.matches(system, self.definite):
                    return None
                self._plan = StrandPlan(system, self.definite)
            out = self._plan.step(system, dt, dvp)
        except NotStrandShaped as exc:
            self._plan = None
            if self.solver == "strands":
                raise ValueError(f"ImplicitEuler(solver='strands'): the system is not strand-shaped: {exc}") from None
            self._declined = PlanKey(system, self.definite)
            if exc.user_term and not self._warned:
                self._warned = True
                warnings.warn(
                    f"ImplicitEuler: the strand solver does not apply ({exc}); using the general sparse solve",
                    RuntimeWarning,
                    stacklevel=4,
                )
            return None
        if isinstance(out, int):  # a strand whose matrix is not positive definite
            if self.solver == "strands":
                raise SolverError(
                    f"{self._plan.strand_name(out)}: the matrix M − h D − h² K of the implicit step is not positive "
                    "definite (definite=False with a strongly bent or compressed strand?); use solver='auto', which "
                    "solves such a step on the general path, or definite=True"
                )
            return None
        return out

    def _matrix(self, m3, K, D, dt, fixed_particles) -> tuple[sp.csr_array, np.ndarray | None, int | None]:
        """M − h D − h² K with the fixed degrees of freedom decoupled, its diagonal and half-bandwidth.

        ``ParticleSystem.jacobians`` returns K and D on one pattern that holds
        the diagonal, so this is a sum of their data arrays, formed in place in
        K's and D's (fresh on every call; K and D are spent afterwards). The
        rows and columns of fixed degrees of freedom are then cleared and their
        diagonal set to 1: their equations read Δv = 0 and no other equation
        sees them, which is the same solve as removing them (NOTES.md), without
        copying the matrix. The positions of the diagonal and of those rows and
        columns, and the bandwidth, are found once and kept with the pattern.
        Returns (A, None, None) with A unmodified for a matrix of another pattern.
        """
        if K.indptr is D.indptr and K.has_canonical_format and D.has_canonical_format:
            p = self._pattern
            if p is None or p[0] is not K.indptr or p[1] is not fixed_particles:  # the system's read-only mask
                rows = _entry_rows(K)
                diagonal = np.flatnonzero(K.indices == rows)
                if len(diagonal) != K.shape[0]:
                    return (sp.diags_array(m3) - dt * D - (dt * dt) * K).tocsr(), None, None
                fixed = np.repeat(fixed_particles, 3)
                decoupled = np.flatnonzero(fixed[rows] | fixed[K.indices])
                band = int(np.abs(rows - K.indices).max(initial=0))
                p = self._pattern = (K.indptr, fixed_particles, diagonal, decoupled, diagonal[fixed], band)
            _, _, diagonal, decoupled, fixed_diagonal, band = p
            data = K.data
            data *= -(dt * dt)
            D.data *= dt
            data -= D.data
            data[diagonal] += m3
            data[decoupled] = 0.0
            data[fixed_diagonal] = 1.0
            return sp.csr_array((data, K.indices, K.indptr), shape=K.shape), data[diagonal], band
        return (sp.diags_array(m3) - dt * D - (dt * dt) * K).tocsr(), None, None

    # -- linear solve ---------------------------------------------------------------
    def solve(self, A: sp.csr_array, b: np.ndarray, *, diagonal=None, half_bandwidth: int | None = None) -> np.ndarray:
        """Solve A y = b with the configured solver (see the class docstring).

        ``diagonal`` (A's diagonal) and ``half_bandwidth`` (an upper bound) save
        recomputing them when the caller knows them.
        """
        if A.shape[0] == 0:
            return np.zeros(0)
        choice = self.solver
        if choice in ("auto", "strands", "general", "banded", "cg"):
            symmetric = _is_symmetric(A)
            if choice in ("auto", "strands", "general"):
                band = _half_bandwidth(A) if half_bandwidth is None else half_bandwidth
                if symmetric and A.shape[0] * band**2 <= BANDED_WORK_LIMIT:
                    choice = "banded"
                elif A.shape[0] <= DIRECT_LIMIT or not symmetric:
                    choice = "direct"
                else:
                    choice = "cg"
            elif not symmetric:
                choice = "direct"
        y = None
        if choice == "banded":
            y = _banded_cholesky(A, b)
        elif choice == "cg":
            y = self._cg(A, b, A.diagonal() if diagonal is None else diagonal)
            if y is None and self.solver == "cg":  # asked for explicitly: no silent change of method
                raise SolverError(
                    f"conjugate gradients did not reach the relative residual {self.rtol:g} in "
                    f"{self.last_iterations} iterations; try solver='direct' or a smaller dt"
                )
        if y is None:
            choice = "direct"
            try:
                y = spla.splu(A.tocsc(), permc_spec="MMD_AT_PLUS_A").solve(b)
            except RuntimeError as exc:  # SuperLU: "Factor is exactly singular"
                _refuse_non_finite(A, b)
                raise SolverError(
                    f"the matrix M − h D − h² K of the implicit step is singular ({exc}): stiffness times dt² so "
                    "large that rounding loses the masses, or unconstrained free particles; choose a smaller dt "
                    "or stiffness"
                ) from None
        if not np.isfinite(y).all():  # the cause is found only then, to keep the O(nnz) scan off every step
            _refuse_non_finite(A, b)
        self.last_solver = choice
        return y

    def _cg(self, A, b, diagonal):
        guess = self._guess if self._guess is not None and len(self._guess) == len(b) else None
        inv_diag = 1.0 / diagonal
        iterations = 0

        def count(_):
            nonlocal iterations
            iterations += 1

        M = spla.LinearOperator(A.shape, matvec=lambda r: inv_diag * r, dtype=float)
        y, info = spla.cg(A, b, x0=guess, rtol=self.rtol, atol=0.0, M=M, maxiter=10 * len(b), callback=count)
        self.last_iterations = iterations
        if info != 0:
            return None
        self._guess = y
        return y


def _refuse_non_finite(A: sp.csr_array, b: np.ndarray) -> None:
    """Raise SolverError if the system's entries are not finite (its solve could not mean anything)."""
    if not (np.isfinite(A.data).all() and np.isfinite(b).all()):
        raise SolverError(
            "the implicit system M − h D − h² K, h (f0 + h K v0) is not finite: a force or stiffness times "
            "dt or dt² overflowed; choose a smaller dt or stiffness"
        )


def _is_symmetric(A: sp.csr_array) -> bool:
    """Whether A = Aᵀ, tested as zᵀ(A w) = wᵀ(A z) for two fixed random vectors.

    Two products instead of forming Aᵀ: a non-symmetric A passes only if
    A − Aᵀ happens to be orthogonal to these vectors, which has probability 0.
    """
    rng = np.random.default_rng(12345)
    w, z = rng.standard_normal((2, A.shape[0]))
    Aw, Az = A @ w, A @ z
    scale = np.linalg.norm(Aw) * np.linalg.norm(z) + np.linalg.norm(Az) * np.linalg.norm(w)
    return abs(z @ Aw - w @ Az) <= 1e-12 * scale


def _entry_rows(A: sp.csr_array) -> np.ndarray:
    """The row of every stored entry of a CSR matrix, aligned with ``A.indices``."""
    return np.repeat(np.arange(A.shape[0]), np.diff(A.indptr))


def _half_bandwidth(A: sp.csr_array) -> int:
    return int(np.abs(_entry_rows(A) - A.indices).max(initial=0))


def _banded_cholesky(A: sp.csr_array, b: np.ndarray) -> np.ndarray | None:
    """Solve a symmetric positive definite banded system; None if not definite."""
    coo = sp.triu(A).tocoo()
    u = int((coo.col - coo.row).max()) if coo.nnz else 0
    ab = np.zeros((u + 1, A.shape[0]))
    ab[u + coo.row - coo.col, coo.col] = coo.data  # LAPACK upper band storage
    try:
        return la.solveh_banded(ab, b, lower=False, check_finite=False)
    except la.LinAlgError:
        return None
