"""What :func:`potentia.gradients` differentiates with respect to, and each one's share of a step's adjoint.

Every parameter θ enters a converged backward-Euler step (:mod:`potentia.integrators.newton`)

    G = M (v1 − v0) − h f(x1, v1, t1; θ) = 0    on the free degrees of freedom F,

and through the step's matrix A = M − h D − h² K, the adjoint μ = A⁻ᵀ (λv + h λx) of the step gives
dL/dθ += −μ · ∂G/∂θ. Each class below adds that share in :meth:`_Parameter.step` (with the
:class:`StepAdjoint` of the step) and what the initial state contributes in :meth:`_Parameter.start`.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..motion import RigidMotion
from ..terms import MeshCollider, Plane, Sphere
from ..terms.base import Term


@dataclass
class StepAdjoint:
    """One step's adjoint, from state n (x0, v0) to state n + 1 (x1, v1) at time t1 (s).

    ``lam_x``, ``lam_v`` (n, 3) are dL/dx1, dL/dv1 (everything after the step included), ``mu`` (n, 3)
    solves Aᵀ μ = λv + h λx on F (zero on the fixed and driven particles), and ``KT_mu``, ``DT_mu``
    (n, 3) are Kᵀ μ and Dᵀ μ with the exact Jacobians of the whole system at (x1, v1, t1).
    """

    system: object
    h: float
    t1: float
    x0: np.ndarray
    v0: np.ndarray
    x1: np.ndarray
    v1: np.ndarray
    lam_x: np.ndarray
    lam_v: np.ndarray
    mu: np.ndarray
    KT_mu: np.ndarray
    DT_mu: np.ndarray


class _Parameter:
    """A parameter's gradient, accumulated step by step backwards."""

    def __init__(self, shape: tuple[int, ...]) -> None:
        self.gradient = np.zeros(shape)

    def step(self, a: StepAdjoint) -> None:
        """Add the step's share −μ · ∂G/∂θ."""

    def start(self, lam_x: np.ndarray, lam_v: np.ndarray) -> None:
        """Add what the initial state's adjoints (dL/dx0, dL/dv0) contribute."""


class _Initial(_Parameter):
    """ "positions" or "velocities": the initial state's own adjoint."""

    def __init__(self, system, which: int) -> None:
        super().__init__((system.n, 3))
        self.which = which

    def start(self, lam_x, lam_v) -> None:
        self.gradient += lam_x if self.which == 0 else lam_v


class _Masses(_Parameter):
    """ "masses": ∂G_i/∂m_i = (v1 − v0)_i, and −h ∂f/∂m of every term that reads them (Gravity's m g)."""

    def __init__(self, system) -> None:
        super().__init__((system.n,))
        self.readers = [t for t in system.terms if t.uses_masses]
        for t in self.readers:
            if type(t).mass_derivatives is Term.mass_derivatives:
                raise ValueError(f"{t.label} reads the masses, and its forces' derivatives with respect to them are "
                                 "not provided (Term.mass_derivatives)")  # fmt: skip

    def step(self, a) -> None:
        self.gradient -= np.einsum("ij,ij->i", a.mu, a.v1 - a.v0)
        for t in self.readers:
            elements, D = t.mass_derivatives(a.x1, a.v1)
            self.gradient += a.h * _share(elements, D, a.mu, self.gradient.size, f"{t.label}.mass_derivatives()")


class _TermParameter(_Parameter):
    """(term, name): h (∂f/∂θ)ᵀ μ from the term's ``parameter_derivatives``."""

    def __init__(self, system, term: Term, name: str) -> None:
        if not any(t is term for t in system.terms):
            raise ValueError(f"{term.label} is not a term of the simulator's system")
        term._check_parameter(name)
        super().__init__(np.shape(term.get_parameter(name)))
        self.term, self.name = term, name

    def step(self, a) -> None:
        elements, D = self.term.parameter_derivatives(self.name, a.x1, a.v1)
        where = f"{self.term.label}.parameter_derivatives({self.name!r})"
        self.gradient.reshape(-1)[:] += a.h * _share(elements, D, a.mu, self.gradient.size, where)


def _share(elements, D, mu: np.ndarray, p: int, where: str) -> np.ndarray:
    """(∂f/∂θ)ᵀ μ (p,) of a parameter of p entries whose derivatives are (elements (p, q), D (p, q, 3))."""
    elements = np.asarray(elements, dtype=np.int64)
    if elements.ndim != 2 or elements.shape[0] != p or np.shape(D) != (*elements.shape, 3):
        raise ValueError(
            f"{where} returned elements of shape {elements.shape} and D of shape {np.shape(D)}; expected ({p}, q) "
            f"and ({p}, q, 3)"
        )
    present = elements >= 0
    mu_e = mu[np.where(present, elements, 0)]
    return np.einsum("eqr,eqr->e", np.where(present[..., None], D, 0.0), mu_e)


class _MotionParameter(_Parameter):
    """(motion, "translations" | "rotations"): the driven particles it carries and the colliders it moves.

    A driven particle's x1, v1 are the motion's at t1 (:meth:`RigidMotion.key_derivatives`), and the
    adjoints reaching them are λ + h Kᵀ μ and λv + h Dᵀ μ. A collider's forces depend on the particles
    relative to the body, so moving the body by δ acts as moving the particles by −δ: a Sphere's
    centre c and velocity receive −h Σ_i (K_cᵀ μ)_i and −h Σ_i (D_cᵀ μ)_i (K_c, D_c its own exact
    Jacobians), and so do the translation T and its rate V of a Plane or a MeshCollider, whose
    surface velocity V + ω × (x − c − T) shifts with V.
    """

    def __init__(self, system, motion: RigidMotion, name: str) -> None:
        if name not in ("translations", "rotations"):
            raise ValueError(f"RigidMotion: no keys {name!r} to differentiate; it has translations and rotations")
        super().__init__(getattr(motion, name).shape)
        self.motion, self.name = motion, name
        self.drives = [(idx, reference) for idx, m, reference in system.rigid_drives if m is motion]
        self.colliders = [t for t in system.terms if getattr(t, "motion", None) is motion]
        for t in self.colliders:
            if not isinstance(t, (Sphere, Plane, MeshCollider)):
                raise ValueError(f"{t.label} moves with the motion, and its forces' derivatives with respect to the "
                                 "motion are not provided")  # fmt: skip
            if name == "rotations" and not isinstance(t, Sphere):
                raise ValueError(f"the derivatives of {t.label}'s forces with respect to its motion's rotations are "
                                 "not provided (translations are; so are the rotations of driven particles and "
                                 "spheres)")  # fmt: skip
        if not self.drives and not self.colliders:
            raise ValueError(f"{motion!r} drives no particle and moves no term of the simulator's system")

    def step(self, a) -> None:
        system = a.system
        for idx, reference in self.drives:
            dx, dv = self.motion.key_derivatives(self.name, reference, a.t1)
            ax = a.lam_x[idx] + a.h * a.KT_mu[idx]
            av = a.lam_v[idx] + a.h * a.DT_mu[idx]
            self.gradient += np.einsum("jcar,ar->jc", dx, ax) + np.einsum("jcar,ar->jc", dv, av)
        for t in self.colliders:
            K, D = system.jacobians(a.x1, a.v1, definite=False, terms=[t])
            mu = a.mu.reshape(-1)
            sx = -a.h * (K.T @ mu).reshape(-1, 3).sum(axis=0)
            sv = -a.h * (D.T @ mu).reshape(-1, 3).sum(axis=0)
            point = t.center[None] if isinstance(t, Sphere) else np.zeros((1, 3))  # translations: any point
            dx, dv = self.motion.key_derivatives(self.name, point, a.t1)
            self.gradient += dx[:, :, 0] @ sx + dv[:, :, 0] @ sv


def resolve(system, parameters) -> list[_Parameter]:
    """The parameters of :func:`potentia.gradients`, checked against the system: a ValueError names the bad one."""
    single = isinstance(parameters, tuple) and len(parameters) == 2 and isinstance(parameters[1], str)
    if isinstance(parameters, str) or (single and not isinstance(parameters[0], str)):
        parameters = [parameters]
    out = []
    for k, spec in enumerate(parameters):
        try:
            out.append(_one(system, spec))
        except ValueError as exc:
            raise ValueError(f"gradients: parameters[{k}] = {_describe(spec)}: {exc}") from None
    return out


def _one(system, spec) -> _Parameter:
    if isinstance(spec, str):
        if spec in ("positions", "velocities"):
            return _Initial(system, 0 if spec == "positions" else 1)
        if spec == "masses":
            return _Masses(system)
        raise ValueError('a name must be "positions", "velocities" or "masses"')
    if not (isinstance(spec, tuple) and len(spec) == 2 and isinstance(spec[1], str)):
        raise ValueError('expected "positions", "velocities", "masses", (term, name), (material, name) or '
                         "(motion, name)")  # fmt: skip
    owner, name = spec
    if isinstance(owner, Term):
        return _TermParameter(system, owner, name)
    if isinstance(owner, RigidMotion):
        return _MotionParameter(system, owner, name)
    material = _material_parameter(system, owner, name)
    if material is not None:
        return material
    raise ValueError(f"{type(owner).__name__} is not a Term, a StrandMaterial or a RigidMotion")


def _material_parameter(system, owner, name):
    """The chain rule from a StrandMaterial's field to the terms it built, or None if ``owner`` is no material."""
    from ..scenes.strands import StrandMaterial

    if not isinstance(owner, StrandMaterial):
        return None
    return _MaterialParameter(system, owner, name)


class _MaterialParameter(_Parameter):
    """(material, field): Σ ⟨dL/dθ, dθ/d(field)⟩ over the parameters and masses that depend on it.

    The dependences are the ones :func:`potentia.strands` recorded
    (:meth:`ParticleSystem.derived_parameters`); each parameter's dL/dθ is accumulated as its own.
    """

    def __init__(self, system, material, field: str) -> None:
        super().__init__(())
        self.parts = []
        for term, name, derivative in system.derived_parameters(material, field):
            part = _Masses(system) if term is None else _TermParameter(system, term, name)
            self.parts.append((part, np.asarray(derivative, dtype=float)))

    def step(self, a) -> None:
        for part, _ in self.parts:
            part.step(a)

    def start(self, lam_x, lam_v) -> None:
        self.gradient = np.array(sum(float(np.sum(part.gradient * d)) for part, d in self.parts))


def _describe(spec) -> str:
    if isinstance(spec, tuple) and len(spec) == 2:
        owner = spec[0].label if isinstance(spec[0], Term) else type(spec[0]).__name__
        return f"({owner}, {spec[1]!r})"
    return repr(spec)
