"""Sag-free rest shapes: the rest parameters that make a given shape a static equilibrium.

A groom is drawn under gravity, but the rest shape of its strands is the groom itself, and the
groom is not an equilibrium: at the first step every strand sags to a new one. :func:`sag_free`
changes the rest parameters instead (rest lengths, rest angles, rest twists) until the forces
at the given shape, with zero velocity, balance on every free particle:

    F(θ) = f_int(x; θ) + f_ext(x) = 0,

where f_int are the forces of the terms with rest parameters (:attr:`potentia.Term.rest_parameters`:
``Spring``, ``BendSpring``, ``ElasticRod``) and f_ext those of every other term (gravity, fields,
colliders in contact). The solve is a bounded, regularised nonlinear least-squares problem on θ,
min ‖F(θ)‖² / f² + λ² ‖θ − θ_groom‖² / θ_s², by Levenberg–Marquardt steps with the exact sparse
Jacobian ∂F/∂θ, which each term gives
element by element (:meth:`potentia.Term.rest_derivatives`). The small λ picks, among the rest
shapes that balance, the one nearest the groom. This is the approach of Hsu, Wang, Pan, Gao, Yuksel
and Wu, "Sag-Free Initialization for Strand-Based Hybrid Hair Simulation" (SIGGRAPH 2023), and of
Takahashi and Batty's rest-shape optimisation for discrete elastic rods (2024): a least-squares solve
on the rest parameters with the model's own derivatives.

Where no rest shape balances the groom exactly (a bend that would need a negative rest angle, a
strand's weight turning it about an axis that no element resists), the best one found is kept and
:class:`SagFreeReport` names the residual force of every strand.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg

from .integrators.strands import find_strands
from .system import ParticleSystem
from .terms.parameters import Derivation

#: The relative weight λ of the distance to the groom's own rest parameters.
REGULARISATION = 1e-6
#: Bounds of each kind of rest parameter.
_BOUNDS = {"rest_length": (1e-12, np.inf), "rest_angles": (0.0, np.pi), "rest_twists": (-np.inf, np.inf)}


@dataclass
class SagFreeReport:
    """What :func:`sag_free` balanced, and what it could not.

    Attributes
    ----------
    residual : (S,) float64
        Each strand's largest residual force ‖F_i‖ (N) over its free particles.
    weight : (S,) float64
        Each strand's largest external force ‖f_ext,i‖ (N), the scale of the residual.
    parameters : int
        Rest parameters changed.
    evaluations : int
        Evaluations of F by the solver.
    converged : bool
        Whether every strand balances to ``tolerance`` of its weight.
    tolerance : float
        The relative tolerance asked for (dimensionless): residual over weight.
    """

    residual: np.ndarray
    weight: np.ndarray
    parameters: int
    evaluations: int
    converged: bool
    tolerance: float

    @property
    def worst(self) -> int:
        """The strand with the largest residual relative to its weight."""
        return int(np.argmax(self.residual / np.where(self.weight > 0, self.weight, 1.0)))

    def __str__(self) -> str:
        rel = self.residual / np.where(self.weight > 0, self.weight, 1.0)
        head = "sag-free: every strand balances" if self.converged else "sag-free: not every strand balances"
        return (f"{head} ({self.parameters} rest parameters, {self.evaluations} evaluations); largest residual "
                f"{self.residual.max(initial=0.0):.2e} N, {rel.max(initial=0.0):.1e} of the weight, on strand "
                f"{self.worst}")  # fmt: skip


def sag_free(system: ParticleSystem, *, gravity=None, tolerance: float = 1e-6, max_evaluations: int = 200
             ) -> SagFreeReport:  # fmt: skip
    """Set the rest parameters of the system's terms so that its current shape is a static equilibrium.

    Parameters
    ----------
    system : ParticleSystem
        Its positions are the shape to keep; velocities are taken as zero. Its terms with
        :attr:`~potentia.Term.rest_parameters` are changed in place; the others (gravity, fields,
        colliders) give the load.
    gravity : None or (3,) array of float
        g (m/s²) added to the load as m_i g (for a system that has no Gravity term yet);
        None: the system's own terms only.
    tolerance : float
        Residual force per strand, relative to its largest load, that counts as balanced.
    max_evaluations : int
        Most evaluations of the forces by the least-squares solver.

    Returns
    -------
    SagFreeReport
        The residual and weight of every strand, and whether each balances.

    Raises
    ------
    ValueError
        If the system has a periodic box, no term with rest parameters, or nothing to balance
        (no gravity, field or contact acting on a free particle).
    """
    if system.box is not None:
        raise ValueError("sag_free: a system in a periodic box has no gravity to hang from; use open space")
    x = system.x.copy()
    rest = np.zeros_like(x)
    adjustable = [t for t in system.terms if t.rest_parameters]
    if not adjustable:
        raise ValueError("sag_free: no term of the system has rest parameters (Spring, BendSpring, ElasticRod)")
    others = [t for t in system.terms if not t.rest_parameters]
    free = ~system.fixed
    load = system.forces(x, rest, terms=others) if others else np.zeros_like(x)
    if gravity is not None:
        g = np.asarray(gravity, dtype=float)
        if g.shape != (3,) or not np.all(np.isfinite(g)):
            raise ValueError(f"sag_free: gravity must be 3 finite numbers (m/s²), got {gravity!r}")
        load += system.masses[:, None] * g
    weight_i = np.linalg.norm(load, axis=1) * free
    if not weight_i.any():
        raise ValueError("sag_free: nothing to balance: no gravity, field or contact acts on a free particle "
                         "(add pt.Gravity() or give gravity=)")  # fmt: skip
    scale = float(weight_i.max())
    params = [(t, name) for t in adjustable for name in t.rest_parameters]
    start = [np.array(getattr(t, name), dtype=float) for t, name in params]
    sizes = np.cumsum([0] + [len(p) for p in start])
    theta0 = np.concatenate(start)
    typical = np.concatenate([np.full(len(p), _typical(name, p)) for (_, name), p in zip(params, start, strict=True)])
    lower = np.concatenate([np.full(len(p), _BOUNDS[name][0]) for (_, name), p in zip(params, start, strict=True)])
    upper = np.concatenate([np.full(len(p), _BOUNDS[name][1]) for (_, name), p in zip(params, start, strict=True)])
    theta0 = np.clip(theta0, lower, upper)
    rows_free = np.flatnonzero(np.repeat(free, 3))  # the equations: every component of every free particle
    where = np.full(3 * system.n, -1)
    where[rows_free] = np.arange(len(rows_free))
    lam = REGULARISATION

    def apply(theta):
        for (t, name), a, b in zip(params, sizes[:-1], sizes[1:], strict=True):
            t.set_rest(name, theta[a:b])

    def residual(theta):
        apply(theta)
        F = system.forces(x, rest, terms=adjustable) + load
        return np.concatenate([F.reshape(-1)[rows_free] / scale, lam * (theta - theta0) / typical])

    def jacobian(theta):
        apply(theta)
        blocks = []
        for (t, name), a in zip(params, sizes[:-1], strict=True):
            elements, D = t.rest_derivatives(name, x)
            m, q = elements.shape
            r = (3 * elements[:, :, None] + np.arange(3)).reshape(m, -1)  # rows 3 p + component
            c = np.repeat(a + np.arange(m), 3 * q).reshape(m, -1)
            keep = (elements[:, :, None] >= 0).repeat(3, axis=2).reshape(m, -1)
            rr, cc, vv = r[keep], c[keep], D.reshape(m, -1)[keep]
            on = where[rr] >= 0
            blocks.append((where[rr[on]], cc[on], vv[on] / scale))
        rr, cc, vv = (np.concatenate(z) for z in zip(*blocks, strict=True))
        J = sp.coo_array((vv, (rr, cc)), shape=(len(rows_free), len(theta))).tocsr()
        reg = sp.diags_array(lam / typical)
        return sp.vstack([J, reg]).tocsr()

    offsets = _strands(system, adjustable)
    wt = _per_strand(weight_i, offsets)
    goal = 0.1 * tolerance * float(wt[wt > 0].min()) / scale  # every strand well within its tolerance
    nf = len(rows_free)
    theta, evaluations = _levenberg_marquardt(residual, jacobian, theta0, lower, upper, max_evaluations,
                                              lambda r: float(np.abs(r[:nf]).max(initial=0.0)) <= goal)  # fmt: skip
    apply(theta)
    F = system.forces(x, rest, terms=adjustable) + load
    force = np.linalg.norm(F, axis=1) * free
    res = _per_strand(force, offsets)
    ok = bool(np.all(res <= tolerance * np.where(wt > 0, wt, scale)))
    _refuse_balanced_fields(system.terms)
    return SagFreeReport(res, wt, len(theta0), evaluations, ok, tolerance)


#: Why a gradient with respect to a field that the balanced rest shape depends on is refused.
BALANCED = "the rest shape that sag_free balanced depends on it through a static solve that is not differentiated"


def _refuse_balanced_fields(terms) -> None:
    """Mark the fields the balanced rest shape depends on as not differentiable (:func:`potentia.gradients`).

    The balance is of the forces at rest, so it depends on every parameter but the dampers' (their forces
    vanish at zero velocity): on every field from which the terms' recorded derivations (``Term.derivations``,
    which :func:`potentia.strands` writes) derive a mass, stiffness or rest parameter. Those fields' gradients
    would miss the rest shape's own dependence on them, so they are refused in one line instead.
    """
    for term in terms:
        rows = getattr(term, "derivations", None)
        if not rows:
            continue
        refused = {(id(d.source), d.field) for d in rows if d.refused}
        static = {(id(d.source), d.field): d for d in rows if not d.refused and d.name != "damping"}
        rows += [Derivation(d.source, d.field, "", None, refused=BALANCED)
                 for key, d in static.items() if key not in refused]  # fmt: skip


def _per_strand(values: np.ndarray, offsets: np.ndarray) -> np.ndarray:
    """The largest of ``values`` (n,) over each strand's particles."""
    return np.maximum.reduceat(values, offsets[:-1])


def _levenberg_marquardt(residual, jacobian, theta, lower, upper, budget: int, done) -> tuple[np.ndarray, int]:
    """Minimise ‖r(θ)‖² within bounds: Levenberg–Marquardt steps on the column-scaled Jacobian.

    Each step solves (J̃ᵀJ̃ + μ I) δ̃ = −J̃ᵀ r with J̃ = J S⁻¹ (S the columns' norms, so that a rest length
    against a stiff spring and an angle against a soft bend weigh alike) by a sparse direct solve, over
    the parameters that are not held on a bound (one the gradient pushes further out: the active set),
    and projects θ + S⁻¹ δ̃ onto the bounds; μ shrinks after a step that lowers the cost and grows after one
    that does not. Stops when ``done(r)``, when a step no longer lowers the cost, or after ``budget``
    evaluations. Returns θ and the evaluations of r used.
    """
    r = residual(theta)
    cost, mu, evaluations = float(r @ r), 1e-6, 1
    while evaluations < budget and not done(r):
        J = jacobian(theta)
        g = J.T @ r
        # a parameter on a bound that the gradient pushes further out stays there (the active set)
        free = ~(((theta <= lower) & (g > 0)) | ((theta >= upper) & (g < 0)))
        Jf = J[:, np.flatnonzero(free)]
        norms = np.sqrt(np.asarray(Jf.multiply(Jf).sum(axis=0)).ravel())
        norms[norms == 0.0] = 1.0
        Js = Jf @ sp.diags_array(1.0 / norms)
        A = (Js.T @ Js).tocsc()
        gs = Js.T @ r
        ct = cost
        while evaluations < budget:
            step = np.zeros_like(theta)
            step[free] = scipy.sparse.linalg.spsolve(A + mu * sp.eye_array(A.shape[0], format="csc"), -gs) / norms
            trial = np.clip(theta + step, lower, upper)
            rt = residual(trial)
            evaluations += 1
            ct = float(rt @ rt)
            if ct < cost:
                theta, r, mu = trial, rt, max(mu / 3.0, 1e-12)
                break
            mu *= 4.0
            if mu > 1e12:
                return theta, evaluations
        if cost - ct <= 1e-15 * cost:
            return theta, evaluations
        cost = ct
    return theta, evaluations


def _typical(name: str, values: np.ndarray) -> float:
    """The scale of a kind of rest parameter: the mean rest length (m), or 1 rad."""
    if name == "rest_length":
        return float(np.mean(values)) if len(values) and np.mean(values) > 0 else 1.0
    return 1.0


def _strands(system: ParticleSystem, terms) -> np.ndarray:
    """Strand offsets (S + 1,) of the particles, from the elements of the terms with rest parameters."""
    bounds = []
    for t in terms:
        for name in t.rest_parameters:
            elements, _ = t.rest_derivatives(name, system.x)
            e = np.where(elements >= 0, elements, elements.max(axis=1, keepdims=True))
            bounds.append((e.min(axis=1), e.max(axis=1)))
    return find_strands(system.n, bounds)
