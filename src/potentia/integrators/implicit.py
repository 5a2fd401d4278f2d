"""Linearised backward Euler (Baraff & Witkin 1998, "Large Steps in Cloth Simulation")."""

from __future__ import annotations

import numpy as np
import scipy.linalg as la
import scipy.sparse as sp
import scipy.sparse.linalg as spla

from .base import Integrator

SOLVERS = ("auto", "banded", "direct", "cg")

#: "auto" uses the banded Cholesky solver up to this half-bandwidth (in
#: degrees of freedom): chains and hair strands numbered along the strand have
#: half-bandwidth 3·2 + 2 = 8 with bend springs.
BANDED_LIMIT = 48
#: "auto" uses the sparse LU factorisation up to this many free degrees of
#: freedom when the matrix is not banded (sheets); conjugate gradients above.
DIRECT_LIMIT = 60_000


class ImplicitEuler(Integrator):
    """Baraff & Witkin's linearised backward Euler (NOTES.md)::

        (M − h D − h² K) Δv = h (f0 + h K v0),    v1 = v0 + Δv,    x1 = x0 + h v1

    with K = ∂f/∂x and D = ∂f/∂v at the start of the step. The degrees of
    freedom of fixed particles are removed from the system before solving
    (equivalent to Baraff & Witkin's filtered CG), so their Δv is exactly 0.

    Parameters
    ----------
    definite : bool
        Use the negative semi-definite Jacobians (default True: compressed
        springs clamped, see ``ParticleSystem.jacobians``). With all built-in
        terms the matrix is then symmetric positive definite.
    solver : {"auto", "banded", "direct", "cg"}
        How the linear system is solved. Its matrix has the sparsity of the
        connectivity. For chains and strands (the hair scenes) it is banded:
        "banded" is LAPACK's banded Cholesky (``pbtrf``), O(N b²) for
        half-bandwidth b, linear in the particle count. For sheets the band is
        wide and a banded or sparse direct factorisation fills in
        (SuperLU took 5 s for a 316 x 316 sheet here), so "cg" is
        Jacobi-preconditioned conjugate gradients, warm-started from the
        previous step, to a relative residual of ``rtol``. "direct" is
        SuperLU with a minimum-degree ordering, for anything else (also
        non-symmetric matrices). "auto" picks banded when the half-bandwidth
        is at most ``BANDED_LIMIT`` and the matrix is symmetric, else direct up
        to ``DIRECT_LIMIT`` unknowns, else cg (direct if not symmetric), and
        falls back to direct when Cholesky finds the matrix indefinite or CG
        does not converge.
    rtol : float
        Relative residual of the CG solve.
    """

    name = "implicit_euler"

    def __init__(self, definite: bool = True, solver: str = "auto", rtol: float = 1e-10) -> None:
        if solver not in SOLVERS:
            raise ValueError(f"unknown solver {solver!r}; valid solvers: {', '.join(SOLVERS)}")
        self.definite = bool(definite)
        self.solver = solver
        self.rtol = float(rtol)
        #: Which solver the last step used, and CG's iteration count.
        self.last_solver: str | None = None
        self.last_iterations: int = 0
        self._guess: np.ndarray | None = None

    def advance(self, system, dt):
        x0, v0 = system.x, system.v
        f0 = system.forces(x0, v0).ravel()
        K, D = system.jacobians(x0, v0, definite=self.definite)
        m3 = np.repeat(system.masses, 3)
        A = (sp.diags_array(m3) - dt * D - (dt * dt) * K).tocsr()
        b = dt * (f0 + dt * (K @ v0.ravel()))
        free = np.flatnonzero(np.repeat(~system.fixed, 3))
        if len(free) < A.shape[0]:
            A = A[free][:, free]
            b = b[free]
        dv = np.zeros(3 * system.n)
        dv[free] = self.solve(A, b)
        v1 = v0 + dv.reshape(-1, 3)
        return x0 + dt * v1, v1

    # -- linear solve ---------------------------------------------------------------
    def solve(self, A: sp.csr_array, b: np.ndarray) -> np.ndarray:
        """Solve A y = b with the configured solver (see the class docstring)."""
        if A.shape[0] == 0:
            return np.zeros(0)
        choice = self.solver
        if choice in ("auto", "banded", "cg"):
            symmetric = _is_symmetric(A)
            if choice == "auto":
                if symmetric and _half_bandwidth(A) <= BANDED_LIMIT:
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
            y = self._cg(A, b)
        if y is None:
            choice = "direct"
            y = spla.splu(A.tocsc(), permc_spec="MMD_AT_PLUS_A").solve(b)
        self.last_solver = choice
        return y

    def _cg(self, A, b):
        guess = self._guess if self._guess is not None and len(self._guess) == len(b) else None
        inv_diag = 1.0 / A.diagonal()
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


def _half_bandwidth(A: sp.csr_array) -> int:
    coo = A.tocoo()
    return int(np.abs(coo.row - coo.col).max()) if coo.nnz else 0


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
