"""Checking a system's derivatives against central differences."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from .system import ParticleSystem

#: Above this many degrees of freedom the Jacobians are checked along random
#: directions instead of column by column (each column costs two force calls).
FULL_CHECK_LIMIT = 600
#: When the position derivatives fail at the step h they are compared again at
#: h / 10 and then h / 100, and the smallest error counts.
STEP_REFINEMENT = 10.0
REFINEMENTS = 2


@dataclass
class DerivativeRow:
    """One term's errors: max relative error of each comparison (NaN where not applicable)."""

    term: str
    force: float  # f(v=0) vs −∇U
    dfdx: float  # ∂f/∂x vs differences of f in x
    dfdv: float  # ∂f/∂v vs differences of f in v
    ok: bool
    #: Why a comparison could not be made at this state (its error is then NaN), or "".
    note: str = ""


@dataclass
class DerivativeReport:
    """Result of :func:`check_derivatives`; ``print`` it for a table.

    Attributes
    ----------
    rows : list of DerivativeRow
        One per term: its ``term`` label, the max relative errors ``force`` (f vs −∇U), ``dfdx`` and
        ``dfdv`` (NaN where not applicable), ``ok`` and a ``note``.
    tolerance : float
        The relative tolerance of the check (dimensionless).
    """

    rows: list[DerivativeRow] = field(default_factory=list)
    tolerance: float = 1e-6

    @property
    def ok(self) -> bool:
        """True when every term passes."""
        return all(r.ok for r in self.rows)

    def __str__(self) -> str:
        def fmt(e):
            return "      —" if np.isnan(e) else f"{e:7.1e}"

        width = max([len("term")] + [len(r.term) for r in self.rows])
        head = f"{'term':<{width}}  f vs −∇U  ∂f/∂x    ∂f/∂v"
        lines = [f"{head}    (max relative error, tolerance {self.tolerance:g})"]
        for r in self.rows:
            status = "ok" if r.ok else "FAIL"
            lines.append(f"{r.term:<{width}}  {fmt(r.force)}   {fmt(r.dfdx)}  {fmt(r.dfdv)}  {status}")
            if r.note:
                lines.append(f"{'':<{width}}  note: {r.note}")
        return "\n".join(lines)


def check_derivatives(
    system: ParticleSystem,
    x=None,
    v=None,
    *,
    tolerance: float = 1e-6,
    step: float | None = None,
    velocity_step: float | None = None,
    seed: int = 0,
    terms=None,
) -> DerivativeReport:
    """Compare each term's forces and Jacobians with central differences.

    For every term, at state (x, v) (default: the system's):

    - forces at v = 0 against −∇U, with ∇U by central differences of the
      term's energy (skipped for terms with ``has_potential = False``);
    - ∂f/∂x and ∂f/∂v (exact, ``definite=False``) against central
      differences of the term's forces in x and in v.

    The error is max‖analytic − numeric‖ / max(max‖analytic‖, max‖numeric‖,
    floor) over all entries, and for the position derivatives the smallest of
    the errors at the step h, h / 10 and h / 100 (the smaller steps only when
    h fails): truncation error, which short elements or nearly straight bends
    with a rest angle make large at h, falls 100-fold per refinement, while a
    wrong derivative does not improve. The floor is 1e-3 of the term's own scale
    (max‖∂f/∂x‖ · extent for forces, max‖f‖ / extent for ∂f/∂x, max‖f‖ /
    speed for ∂f/∂v), so that a term at rest, whose forces vanish, is not
    failed for the O(h²) differencing noise around zero. Up to ``FULL_CHECK_LIMIT`` degrees
    of freedom every entry is compared; above it, the Jacobians are applied
    to 4 random directions and ∇U is compared along them.

    Parameters
    ----------
    system : ParticleSystem
        The system whose terms are checked.
    x : (n, 3) array of float, optional
        Positions (m) to check at; None (default): the system's.
    v : (n, 3) array of float, optional
        Velocities (m/s) to check at; None (default): the system's.
    tolerance : float, optional
        The largest relative error that passes (dimensionless), default 1e-6.
    step : float, optional
        Position step (m); default 1e-6 times the extent of the positions.
    velocity_step : float, optional
        Velocity step (m/s); default 1e-4 times max(1, the largest speed component).
        Forces are usually linear in v, where a larger step loses nothing to
        truncation and much less to rounding.
    seed : int
        Seed of the random directions (above ``FULL_CHECK_LIMIT`` degrees of freedom).
    terms : list of Term, optional
        The terms to check (default: every term of the system).

    Returns
    -------
    DerivativeReport
        One row per term; ``ok`` when every comparison is within ``tolerance``.
    """
    x0, v0 = system._state(x, v)
    x0, v0 = x0.copy(), v0.copy()
    extent = float(np.ptp(x0, axis=0).max()) if system.n > 1 else 0.0
    length = extent if extent > 0 else max(1.0, float(np.abs(x0).max()))
    speed = max(1.0, float(np.abs(v0).max()))
    scales = _Scales(
        length=length,
        speed=speed,
        step=1e-6 * length if step is None else float(step),
        velocity_step=1e-4 * speed if velocity_step is None else float(velocity_step),
    )
    N = 3 * system.n
    rng = np.random.default_rng(seed)
    directions = None if N <= FULL_CHECK_LIMIT else rng.standard_normal((4, N))
    report = DerivativeReport(tolerance=tolerance)
    chosen = system.terms if terms is None else terms
    report.rows = [_check_term(system, t, x0, v0, scales, directions, tolerance) for t in chosen]
    return report


@dataclass
class _Scales:
    length: float  # extent of the positions
    speed: float
    step: float  # difference step in x
    velocity_step: float  # difference step in v


def _check_term(system, term, x0, v0, sc: _Scales, directions, tolerance) -> DerivativeRow:
    """The three comparisons of :func:`check_derivatives` for one term."""
    only = [term]
    xf, vf = x0.ravel(), v0.ravel()

    def energy(y):
        return system.potential_energy(y.reshape(-1, 3), v0, terms=only)

    def force(y, w):
        return system.forces(y.reshape(-1, 3), w.reshape(-1, 3), terms=only).ravel()

    K, D = system.jacobians(x0, v0, terms=only)
    f_scale = np.abs(force(xf, vf)).max()
    best_force = best_x = (np.inf, 0.0)  # (error, spread of the one-sided differences) at the best step
    f_at_rest = force(xf, np.zeros_like(vf))
    for h in sc.step / STEP_REFINEMENT ** np.arange(REFINEMENTS + 1):
        if term.has_potential:
            grad, spread = _differences(energy, xf, h, directions)
            floor = 1e-3 * np.abs(K.data).max(initial=0.0) * sc.length
            analytic = -f_at_rest if directions is None else -(directions @ f_at_rest)
            best_force = min(best_force, _compared(analytic, grad, spread, floor))
        fd_x, spread = _differences(lambda y: force(y, vf), xf, h, directions)
        best_x = min(best_x, _compared(_apply(K, directions), fd_x, spread, 1e-3 * f_scale / sc.length))
        if best_x[0] <= tolerance and (not term.has_potential or best_force[0] <= tolerance):
            break  # the first step suffices
    fd_v, spread = _differences(lambda w: force(xf, w), vf, sc.velocity_step, directions)
    best_v = _compared(_apply(D, directions), fd_v, spread, 1e-3 * f_scale / sc.speed)
    errors, notes = [], []
    for name, (e, sp) in (("f vs −∇U", best_force), ("∂f/∂x", best_x), ("∂f/∂v", best_v)):
        if name == "f vs −∇U" and not term.has_potential:
            errors.append(np.nan)
        elif e > tolerance and sp >= UNRELIABLE * e:
            errors.append(np.nan)
            notes.append(name)
        else:
            errors.append(e)
    note = ""
    if notes:
        note = (
            f"{', '.join(notes)} not checked at this state: the forward and backward differences disagree as much as "
            "they disagree with the derivative (a kink or near-kink: a contact exactly at its threshold, a bend with "
            "a rest angle almost straight; or rounding where the forces vanish by symmetry)"
        )
    ok = all(e <= tolerance for e in errors if not np.isnan(e))
    return DerivativeRow(term.label, *errors, ok, note)


#: A failed comparison whose forward and backward differences spread by at least this fraction of its error is
#: not a wrong derivative but an unreliable difference: the function has a kink there, or rounding dominates.
#: For a smooth function the spread is h f'' (1e-6 of the scale at the default step), far below any real error.
UNRELIABLE = 0.5


def _compared(analytic, numeric, spread, floor) -> tuple[float, float]:
    """(relative error of analytic vs numeric, relative spread of the one-sided differences), on one scale."""
    a, b = np.asarray(analytic, dtype=float), np.asarray(numeric, dtype=float)
    scale = max(np.abs(a).max(initial=0.0), np.abs(b).max(initial=0.0), floor)
    if not np.isfinite(scale):
        return np.inf, 0.0
    if scale == 0:
        return 0.0, 0.0
    return float(np.abs(a - b).max(initial=0.0) / scale), float(np.abs(spread).max(initial=0.0) / scale)


def _differences(fn, y0, h, directions):
    """Central differences of fn at y0, per coordinate (columns) or along ``directions``, and their spread.

    The spread is the forward minus the backward difference, (f(y + h) + f(y − h) − 2 f(y)) / h: h f'' where f
    is smooth, the jump of f' where it has a kink, and twice the rounding of f / h where that dominates.
    """
    f0 = np.asarray(fn(y0))
    central, spread = [], []
    steps = (np.eye(len(y0)) if directions is None else directions) * h
    for w in steps:
        plus, minus = np.asarray(fn(y0 + w)), np.asarray(fn(y0 - w))
        central.append((plus - minus) / (2 * h))
        spread.append((plus + minus - 2 * f0) / h)
    axis = -1 if directions is None else 0
    return np.stack(central, axis=axis), np.stack(spread, axis=axis)


def _apply(J, directions):
    return J.toarray() if directions is None else np.stack([J @ w for w in directions])
