"""The conformance test of the term protocol: :func:`check_term`.

scikit-learn's ``check_estimator`` runs every estimator, built-in or a user's,
through the same checks of its protocol; :func:`check_term` does that for a
:class:`~potentia.Term`. It checks, for a term inside a system:

``derivatives``
    its forces against −∇U and its exact Jacobians against central
    differences (:func:`potentia.check_derivatives` on the term alone);
``definite blocks``
    its ``definite=True`` blocks of ∂f/∂x and ∂f/∂v are symmetric and negative
    semi-definite, which implicit Euler's solvers need;
``elements``
    the records of :meth:`Term.elements` give the forces the term computes: the
    strand solver's pass evaluates them alone and is compared with
    ``add_forces`` (not applicable for a term without elements, or whose
    elements the strand solver cannot lay out);
``strand and general paths``
    one implicit Euler step of the whole system gives the same state by the
    strand solver and by the general sparse solve (not applicable where the
    system is not strand-shaped);
``rigid motion``
    where the term declares ``rigid_invariant = True``: its energy is unchanged
    and its forces turn with the state under a rotation and a translation of
    every particle (a translation alone in a periodic box);
``parameters``
    for each of :attr:`Term.parameters`, its :meth:`Term.parameter_derivatives`
    against central differences of the forces in the parameter's entries (set by
    :meth:`Term.set_parameter`; one-sided where a step would leave the values the
    term accepts, a damping of 0 say), up to ``PARAMETER_ENTRIES`` entries of each
    drawn at random, and that setting the values it had gives its forces back to
    the bit (not applicable for a term without parameters).

The state is the system's, and nothing of the system is changed.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from .diagnostics import check_derivatives
from .integrators.implicit import ImplicitEuler
from .integrators.strands import NotStrandShaped, StrandPlan
from .system import ParticleSystem
from .terms.base import Term
from .terms.parameters import parameter_jacobian

#: Relative tolerance of the symmetry of definite blocks and of the comparisons between paths.
PATH_TOLERANCE = 1e-9
#: Largest eigenvalue of a definite block, relative to its largest entry, that still counts as <= 0.
DEFINITE_TOLERANCE = 1e-10
#: Up to this many degrees of freedom the definite matrices' eigenvalues are computed densely.
DENSE_LIMIT = 1500
#: The most entries of each parameter compared with differences (drawn at random beyond it).
PARAMETER_ENTRIES = 12
#: The step of the parameter differences, relative to the entry's magnitude (or the parameter's mean magnitude at 0).
PARAMETER_STEP = 1e-6


@dataclass
class Check:
    """One check of :func:`check_term`: its name, whether it passed (None: not applicable), and what was seen."""

    name: str
    ok: bool | None
    detail: str


@dataclass
class TermReport:
    """Result of :func:`check_term`; ``print`` it for one line per check."""

    term: str
    checks: list[Check] = field(default_factory=list)

    @property
    def ok(self) -> bool:
        """True when no applicable check failed."""
        return all(c.ok is not False for c in self.checks)

    def __getitem__(self, name: str) -> Check:
        return next(c for c in self.checks if c.name == name)

    def __str__(self) -> str:
        width = max(len(c.name) for c in self.checks)
        status = {True: "ok", False: "FAIL", None: "n/a"}
        lines = [f"{self.term}: {'ok' if self.ok else 'FAIL'}"]
        lines += [f"  {c.name:<{width}}  {status[c.ok]:<4}  {c.detail}" for c in self.checks]
        return "\n".join(lines)


def check_term(
    term: Term, system: ParticleSystem, *, dt: float = 1e-3, tolerance: float = 1e-6, seed: int = 0
) -> TermReport:
    """Check a term against the protocol every solver relies on (see the module docstring).

    Parameters
    ----------
    term : Term
        A term of ``system`` (added with ``system.add``).
    system : ParticleSystem
        The system, at the state to check (its ``x``, ``v`` and ``time``).
    dt : float
        The step (s) of the comparison of the strand and general paths.
    tolerance : float
        Relative tolerance of the derivative check (:func:`potentia.check_derivatives`).
    seed : int
        Seed of the random rigid motion and of the derivative check's directions.

    Returns
    -------
    TermReport
        One :class:`Check` per check; ``report.ok`` is False when an applicable check failed.

    Raises
    ------
    ValueError
        If ``term`` is not one of ``system``'s terms.
    """
    if not any(t is term for t in system.terms):
        raise ValueError(f"check_term: {term.label} is not a term of the system (add it with system.add first)")
    rng = np.random.default_rng(seed)
    report = TermReport(term.label)
    row = check_derivatives(system, tolerance=tolerance, seed=seed, terms=[term]).rows[0]
    report.checks.append(Check("derivatives", row.ok, _derivative_text(row)))
    report.checks.append(_definite_blocks(term, system))
    report.checks.append(_elements(term, system))
    report.checks.append(_paths(system, dt))
    report.checks.append(_rigid_motion(term, system, rng))
    report.checks.append(_parameters(term, system, tolerance, rng))
    return report


def _derivative_text(row) -> str:
    parts = [f"{name} {err:.1e}" for name, err in (("f vs −∇U", row.force), ("∂f/∂x", row.dfdx), ("∂f/∂v", row.dfdv))
             if not np.isnan(err)]  # fmt: skip
    return "max relative error: " + ", ".join(parts)


def _definite_blocks(term: Term, system: ParticleSystem) -> Check:
    """∂f/∂x and ∂f/∂v with ``definite=True``: symmetric, and no eigenvalue above 0 (to rounding)."""
    K, D = system.jacobians(definite=True, terms=[term])
    seen = []
    for name, J in (("∂f/∂x", K), ("∂f/∂v", D)):
        scale = float(np.abs(J.data).max(initial=0.0))
        if scale == 0.0:
            seen.append(f"{name} zero")
            continue
        asym = float(np.abs((J - J.T).data).max(initial=0.0)) / scale
        top = _largest_eigenvalue(0.5 * (J + J.T)) / scale
        if asym > PATH_TOLERANCE or top > DEFINITE_TOLERANCE:
            return Check(
                "definite blocks", False, f"{name}: asymmetry {asym:.1e}, largest eigenvalue {top:.1e} of scale"
            )
        seen.append(f"{name} symmetric, largest eigenvalue {top:.1e} of scale")
    return Check("definite blocks", True, "; ".join(seen))


def _largest_eigenvalue(J) -> float:
    if J.shape[0] <= DENSE_LIMIT:
        return float(np.linalg.eigvalsh(J.toarray()).max())
    from scipy.sparse.linalg import eigsh

    return float(eigsh(J, k=1, which="LA", return_eigenvectors=False, tol=1e-8)[0])


def _elements(term: Term, system: ParticleSystem) -> Check:
    """The strand solver's pass over the term's records alone, against the term's own forces."""
    if term.elements(system.x) is None:
        return Check("elements", None, "none: solvers use add_forces and add_jacobians")
    try:
        plan = StrandPlan(system, True, terms=[term])
    except NotStrandShaped as exc:
        return Check("elements", None, f"not laid out by the strand solver: {exc}")
    if term not in plan.native:
        return Check("elements", None, "records of a kind the strand solver does not evaluate")
    plan.step(system, 1e-6)
    f = system.forces(terms=[term])
    K, _ = system.jacobians(terms=[term])
    scale = max(float(np.abs(f).max(initial=0.0)), float(np.abs(K.data).max(initial=0.0)) * _extent(system.x), 1e-300)
    err = float(np.abs(plan.f - f).max(initial=0.0)) / scale
    return Check("elements", err <= PATH_TOLERANCE, f"forces of the records vs add_forces: {err:.1e} relative")


def _paths(system: ParticleSystem, dt: float) -> Check:
    """One implicit Euler step by the strand solver and by the general path, from the same state."""
    t0 = system.time
    out = {}
    try:
        for solver in ("strands", "general"):
            try:
                out[solver] = ImplicitEuler(solver=solver).advance(system, dt)
            finally:
                system.time = t0
    except ValueError as exc:
        if "not strand-shaped" not in str(exc):
            raise
        return Check("strand and general paths", None, str(exc).split(": ", 1)[-1])
    (xs, vs), (xg, vg) = out["strands"], out["general"]
    # the motion's scale, with a floor of rounding in the positions for a system at rest
    dx = max(float(np.abs(xg - system.x).max(initial=0.0)), 1e-12 * _extent(system.x))
    dv = max(float(np.abs(vg - system.v).max(initial=0.0)), 1e-12 * _extent(system.x) / dt)
    err = max(float(np.abs(xs - xg).max(initial=0.0)) / dx, float(np.abs(vs - vg).max(initial=0.0)) / dv)
    return Check("strand and general paths", err <= 1e-7, f"one step of {dt:g} s: {err:.1e} of the motion")


def _rigid_motion(term: Term, system: ParticleSystem, rng) -> Check:
    """U(R x + T) = U(x) and f(R x + T, R v) = R f(x, v), where the term declares ``rigid_invariant``."""
    if not getattr(term, "rigid_invariant", False):
        return Check("rigid motion", None, "not declared (rigid_invariant = False)")
    x, v = system.x.copy(), system.v.copy()
    R = np.eye(3) if system.box is not None else _rotation(rng)
    T = rng.normal(size=3) * max(float(np.ptp(x, axis=0).max()), 1.0)
    x1, v1 = x @ R.T + T, v @ R.T
    U0 = system.potential_energy(x, v, terms=[term])
    U1 = system.potential_energy(x1, v1, terms=[term])
    f0 = system.forces(x, v, terms=[term])
    f1 = system.forces(x1, v1, terms=[term])
    # the term's own scales, as check_derivatives takes them: at rest its forces vanish, its stiffness does not
    length = _extent(x)
    K, _ = system.jacobians(x, v, terms=[term])
    f_scale = max(float(np.abs(f0).max(initial=0.0)), float(np.abs(K.data).max(initial=0.0)) * length, 1e-300)
    e_scale = max(abs(U0), f_scale * length)
    eU = abs(U1 - U0) / e_scale
    ef = float(np.abs(f1 - f0 @ R.T).max(initial=0.0)) / f_scale
    what = "translation" if system.box is not None else "rotation and translation"
    ok = eU <= PATH_TOLERANCE and ef <= PATH_TOLERANCE
    return Check("rigid motion", ok, f"{what}: energy {eU:.1e}, forces {ef:.1e} relative")


def _rotation(rng) -> np.ndarray:
    q, r = np.linalg.qr(rng.normal(size=(3, 3)))
    q *= np.sign(np.diag(r))
    return q if np.linalg.det(q) > 0 else -q


def _extent(x: np.ndarray) -> float:
    """The largest extent of the positions (m), 1 for a single particle."""
    return float(np.ptp(x, axis=0).max()) if len(x) > 1 and np.ptp(x, axis=0).max() > 0 else 1.0


def _parameters(term: Term, system: ParticleSystem, tolerance: float, rng) -> Check:
    """Each parameter's ∂f/∂θ against differences of the forces in θ, and set_parameter's round trip."""
    if not term.parameters:
        return Check("parameters", None, "none listed")
    x, v = system.x.copy(), system.v.copy()
    only = [term]
    f0 = system.forces(x, v, terms=only)
    floor = 1e-3 * float(np.abs(f0).max(initial=0.0))
    seen, ok = [], True
    for name in term.parameters:
        theta = term.get_parameter(name)
        flat = theta.reshape(-1)
        J = parameter_jacobian(term, name, x, v).toarray()
        picked = np.arange(flat.size) if flat.size <= PARAMETER_ENTRIES else np.sort(
            rng.choice(flat.size, PARAMETER_ENTRIES, replace=False))  # fmt: skip
        typical = float(np.abs(flat).mean()) if flat.size and np.abs(flat).any() else 1.0
        analytic, numeric = [], []
        try:
            for j in picked:
                s = abs(float(flat[j])) or typical  # the entry's own scale: the columns compare as δf for δθ ~ θ
                h = PARAMETER_STEP * s
                analytic.append(J[:, j] * s)
                numeric.append(_difference(term, name, system, theta, j, h, f0) * s)
        finally:
            term.set_parameter(name, theta)
        back = system.forces(x, v, terms=only)
        if not np.array_equal(back, f0):
            return Check("parameters", False, f"{name}: setting its values back does not give the same forces")
        a, b = np.array(analytic), np.array(numeric)
        scale = max(float(np.abs(a).max(initial=0.0)), float(np.abs(b).max(initial=0.0)), floor)
        err = float(np.abs(a - b).max(initial=0.0)) / scale if scale > 0 else 0.0
        ok = ok and err <= tolerance
        seen.append(f"{name} {err:.1e}" + (f" ({len(picked)} of {flat.size})" if len(picked) < flat.size else ""))
    return Check("parameters", ok, "∂f/∂θ vs differences, max relative error: " + ", ".join(seen))


def _difference(term: Term, name: str, system: ParticleSystem, theta: np.ndarray, j: int, h: float,
                f0: np.ndarray) -> np.ndarray:  # fmt: skip
    """∂f/∂θ_j by differences (3n,): central, or second-order one-sided where θ_j ∓ h is refused."""

    def forces(delta: float) -> np.ndarray | None:
        shifted = theta.copy().reshape(-1)
        shifted[j] += delta
        try:
            term.set_parameter(name, shifted.reshape(theta.shape))
        except ValueError:
            return None
        return system.forces(terms=[term]).ravel()

    up, down = forces(h), forces(-h)
    if up is not None and down is not None:
        return (up - down) / (2.0 * h)
    if up is not None:
        return (-3.0 * f0.ravel() + 4.0 * up - forces(2.0 * h)) / (2.0 * h)
    return (3.0 * f0.ravel() - 4.0 * down + forces(-2.0 * h)) / (2.0 * h)
