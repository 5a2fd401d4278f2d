"""Strands from their material: the same rod at any sampling.

A strand is a polyline sampled at points p_0 … p_{P−1}, with segments of
length ℓ_i = ‖p_{i+1} − p_i‖. Its physics is that of an elastic rod of circular
cross-section (radius r, area A = π r², second moment I = π r⁴/4) made of a
material of density ρ and Young's modulus E, so that the parameters of the
elements follow from the sampling:

* particle mass       m_i = ρ A (ℓ_{i−1} + ℓ_i) / 2   (half of each neighbouring segment)
* stretch stiffness   k_i = E A / ℓ_i                  (a bar of length ℓ_i, :class:`~potentia.Spring`)
* stretch damping     c_i = ζ · 2 √(k_i μ_i)           (ζ of critical, μ_i the segment's reduced mass)
* bend stiffness      k_b = 2 E I / ℓ̄                  (ℓ̄ the mean of the triple's two segments)
* twist stiffness     G J = G π r⁴ / 2 per segment     (:class:`~potentia.ElasticRod`, the default model)
* bend damping        kd = E I τ / ℓ̄                   (τ the retardation time, :class:`~potentia.BendDamper`)

The bend stiffness makes the note's §6 spring U = k_b/2 (1 − cos(θ − θ0))
≈ k_b (θ − θ0)²/4 equal to the bending energy E I κ² ℓ̄ / 2 of a rod whose
curvature κ = (θ − θ0)/ℓ̄ is spread over the length ℓ̄ around the joint, so
a finer or coarser sampling of the same curve is the same rod. The default
model, :class:`~potentia.ElasticRod`, adds the twist of the curve (the dihedral
angles between neighbouring bends), so that a curl keeps its shape; the note's
bend spring alone (``model="bend-spring"``) lets a curl uncoil for free.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import numpy as np

from .. import _validate as check
from ..rest_shape import sag_free as balance
from ..terms import BendDamper, BendSpring, ElasticRod, Spring, Term
from ..terms.parameters import Derivation, derived_parameters
from .structure import Structure, strand_table

#: A damping ratio above this is refused (ten times critical is already treacle).
MAX_DAMPING_RATIO = 10.0
#: The bending and twisting models of :func:`strands`.
MODELS = ("elastic-rod", "bend-spring")


@dataclass(frozen=True)
class StrandMaterial:
    """The material and cross-section of a strand, in SI units; the defaults are human hair.

    Parameters
    ----------
    density : float
        ρ > 0 (kg/m³). Default 1320, the density of hair keratin (Robbins,
        *Chemical and Physical Behavior of Human Hair*, 5th ed., Springer 2012).
    radius : float
        r > 0 (m) of the circular cross-section. Default 4e-5 (a diameter of
        80 µm; human scalp hair ranges over about 50–120 µm, Robbins 2012).
    young_modulus : float
        E > 0 (Pa). Default 3.9e9 (hair in tension at moderate humidity, 3–5 GPa:
        Robbins 2012; Bertails et al., "Super-Helices for Predicting the
        Dynamics of Natural Hair", SIGGRAPH 2006, use E of this order).
    shear_modulus : float
        G > 0 (Pa), of twisting. Default 0.89e9, human hair's torsional modulus
        against E = 3.89 GPa (Robbins 2012, torsion pendulum measurements).
    damping_ratio : float
        ζ in [0, 10] of each segment's stretch mode: its damping is ζ times
        critical, 2 √(k μ). Default 0.1.
    bend_damping : float
        τ >= 0 (s), the retardation time of viscous bending: the bending moment
        of the rod is E I (κ + τ κ̇), a Kelvin–Voigt material, so a bending
        mode of angular frequency ω decays at the rate ω² τ / 2 (damping ratio
        ω τ / 2) while rigid motions are not damped. Each triple gets a
        :class:`~potentia.BendDamper` of kd = E I τ / ℓ̄. Default 0.
    """

    density: float = 1320.0
    radius: float = 4e-5
    young_modulus: float = 3.9e9
    shear_modulus: float = 0.89e9
    damping_ratio: float = 0.1
    bend_damping: float = 0.0

    def __post_init__(self) -> None:
        for name in ("density", "radius", "young_modulus", "shear_modulus"):
            value = check.scalar(getattr(self, name), f"StrandMaterial: {name}")
            if not value > 0:
                raise ValueError(f"StrandMaterial: {name} = {value:g} must be > 0")
            object.__setattr__(self, name, value)
        zeta = check.scalar(self.damping_ratio, "StrandMaterial: damping_ratio")
        if not 0.0 <= zeta <= MAX_DAMPING_RATIO:
            raise ValueError(f"StrandMaterial: damping_ratio = {zeta:g} must be in [0, {MAX_DAMPING_RATIO:g}]")
        object.__setattr__(self, "damping_ratio", zeta)
        bend = check.scalar(self.bend_damping, "StrandMaterial: bend_damping")
        if bend < 0:
            raise ValueError(f"StrandMaterial: bend_damping = {bend:g} must be >= 0")
        object.__setattr__(self, "bend_damping", bend)

    def replace(self, **changes) -> StrandMaterial:
        """A copy with some fields changed (``material.replace(young_modulus=1e9)``), validated as a new one.

        Parameters
        ----------
        **changes : float
            New values of fields of the material, by name.

        Returns
        -------
        StrandMaterial
            The new material.

        Raises
        ------
        ValueError
            For a name that is not a field, or a value the field does not take.
        """
        unknown = sorted(set(changes) - {f.name for f in dataclasses.fields(self)})
        if unknown:
            raise ValueError(f"StrandMaterial.replace: no field {unknown[0]!r}; the fields are "
                             f"{', '.join(f.name for f in dataclasses.fields(self))}")  # fmt: skip
        return dataclasses.replace(self, **changes)

    @property
    def area(self) -> float:
        """A = π r² (m²)."""
        return float(np.pi * self.radius**2)

    @property
    def second_moment(self) -> float:
        """I = π r⁴ / 4 (m⁴), of the circular cross-section about a diameter."""
        return float(np.pi * self.radius**4 / 4.0)

    @property
    def bending_rigidity(self) -> float:
        """E I (N m²)."""
        return self.young_modulus * self.second_moment

    @property
    def torsional_rigidity(self) -> float:
        """G J (N m²), J = π r⁴ / 2 the polar moment of the circular cross-section."""
        return self.shear_modulus * 2.0 * self.second_moment

    @property
    def linear_density(self) -> float:
        """ρ A (kg/m), the mass per length of strand."""
        return self.density * self.area


def _curves(curves) -> list[np.ndarray]:
    """The curves as a list of finite (P_i, 3) arrays of at least 3 points with no zero-length segment."""
    if isinstance(curves, np.ndarray) and curves.ndim == 3:
        curves = list(curves)
    if not isinstance(curves, (list, tuple)) or not curves:
        raise ValueError("strands: curves must be an (S, P, 3) array or a non-empty list of (P, 3) arrays")
    out = []
    for s, c in enumerate(curves):
        p = check.vectors(c, f"strands: curves[{s}]")
        if len(p) < 3:
            raise ValueError(f"strands: curves[{s}] has {len(p)} points; a strand needs at least 3")
        lengths = np.linalg.norm(np.diff(p, axis=0), axis=1)
        short = np.flatnonzero(lengths == 0.0)
        if len(short):
            i = int(short[0])
            raise ValueError(f"strands: curves[{s}] has a zero-length segment between points {i} and {i + 1}")
        out.append(p)
    return out


def strands(
    curves,
    material: StrandMaterial | None = None,
    fixed_root_points: int = 2,
    fixed=None,
    model: str = "elastic-rod",
    sag_free: bool = False,
    gravity=(0.0, 0.0, -9.81),
) -> Structure:
    """Strands whose rest shape is ``curves``, with the elements' parameters from their material.

    Parameters
    ----------
    curves : (S, P, 3) array, or a list of (P_i, 3) arrays
        Each strand's points from root to tip (m); at least 3 per strand.
    material : StrandMaterial, optional
        Default: human hair, ``StrandMaterial()``.
    fixed_root_points : int
        Points fixed at the root of each strand (default 2, which clamps the
        root's direction too).
    fixed : None or (n,) bool array, optional
        Further particles to fix, in the numbering of the result (a rope's far
        end, say). The segments' damping counts every fixed end as infinitely heavy.
    model : {"elastic-rod", "bend-spring"}
        How the strands bend: ``"elastic-rod"`` (default), an :class:`~potentia.ElasticRod`
        over every strand (bending about both axes and twist, so curls hold); ``"bend-spring"``,
        the note's §6 :class:`~potentia.BendSpring` per triple (angles only).
    sag_free : bool
        Set the rest lengths, angles and twists so that ``curves`` hang in static equilibrium
        under ``gravity`` (:func:`potentia.sag_free`, which reports what it could not balance).
        Give the clamped roots a direction and a plane (``fixed_root_points=3`` on curls), or
        a curl's weight turns it about its root's axis, which no element of a strand resists.
    gravity : (3,) array of float
        g (m/s²) for ``sag_free``; default (0, 0, −9.81).

    Returns
    -------
    Structure
        Particles numbered strand after strand, root first; terms: a
        :class:`~potentia.Spring` per segment (rest length: the curve's) and an
        :class:`~potentia.ElasticRod` (or a :class:`~potentia.BendSpring` per triple;
        rest angles: the curve's; with ``sag_free``, balanced, and ``sag_free_report`` the
        :class:`~potentia.SagFreeReport`), and, when ``material.bend_damping > 0``, a :class:`~potentia.BendDamper`
        per triple, with the parameters of the module docstring; ``drawing["strands"]``. Each term records
        how its parameters (and the masses) depend on the material's fields (``derivations``, see
        :func:`material_derivatives`), for gradients with respect to ``(material, field)``.

    Raises
    ------
    ValueError
        For a curve with fewer than 3 points, a zero-length segment, or a
        non-finite point (naming the curve and point), or a bad ``fixed_root_points``, ``fixed`` or ``model``.
    """
    if model not in MODELS:
        raise ValueError(f"strands: model must be one of {', '.join(map(repr, MODELS))}, got {model!r}")
    material = StrandMaterial() if material is None else material
    if not isinstance(material, StrandMaterial):
        raise ValueError(f"strands: material must be a potentia.StrandMaterial, got {type(material).__name__}")
    if isinstance(fixed_root_points, bool) or not isinstance(fixed_root_points, (int, np.integer)):
        raise ValueError(f"strands: fixed_root_points must be an integer, got {fixed_root_points!r}")
    polylines = _curves(curves)
    counts = np.array([len(p) for p in polylines])
    if not 0 <= fixed_root_points <= counts.min():
        raise ValueError(f"strands: fixed_root_points = {fixed_root_points} must be in [0, {counts.min()}], "
                         "the points of the shortest strand")  # fmt: skip
    x = np.concatenate(polylines)
    starts = np.concatenate([[0], np.cumsum(counts)[:-1]])
    # segments (i, i + 1) and triples (i, i + 1, i + 2) within each strand
    first = np.concatenate([np.arange(a, a + c - 1) for a, c in zip(starts, counts, strict=True)])
    pairs = np.stack([first, first + 1], axis=1)
    ell = np.linalg.norm(x[pairs[:, 1]] - x[pairs[:, 0]], axis=1)  # ℓ_i
    rho_A = material.linear_density
    masses = np.zeros(len(x))
    np.add.at(masses, pairs[:, 0], 0.5 * rho_A * ell)
    np.add.at(masses, pairs[:, 1], 0.5 * rho_A * ell)
    extra = fixed
    fixed = np.zeros(len(x), dtype=bool)
    if extra is not None:
        extra = np.asarray(extra)
        if extra.shape != fixed.shape or extra.dtype != bool:
            raise ValueError(f"strands: fixed must be a boolean mask of the {len(x)} particles, got {extra.dtype} "
                             f"{extra.shape}")  # fmt: skip
        fixed |= extra
    for a in starts:
        fixed[a : a + fixed_root_points] = True
    k = material.young_modulus * material.area / ell  # E A / ℓ
    mi, mj = masses[pairs[:, 0]], masses[pairs[:, 1]]
    # the segment's reduced mass, a fixed end counting as infinitely heavy
    mu = np.where(fixed[pairs[:, 0]], mj, np.where(fixed[pairs[:, 1]], mi, mi * mj / (mi + mj)))
    damping = np.where(fixed[pairs[:, 0]] & fixed[pairs[:, 1]], 0.0, material.damping_ratio * 2.0 * np.sqrt(k * mu))
    critical = np.where(fixed[pairs[:, 0]] & fixed[pairs[:, 1]], 0.0, 2.0 * np.sqrt(k * mu))  # dc/dζ
    terms: list[Term] = [Spring(pairs, k, damping, rest_length=ell)]
    middle = np.concatenate([np.arange(a + 1, a + c - 1) for a, c in zip(starts, counts, strict=True)])
    triples = np.stack([middle - 1, middle, middle + 1], axis=1)
    segment = np.searchsorted(first, middle - 1)  # the segment (middle − 1, middle)
    mean_length = 0.5 * (ell[segment] + ell[segment + 1])  # ℓ̄
    if model == "elastic-rod":
        terms.append(ElasticRod([np.arange(a, a + c) for a, c in zip(starts, counts, strict=True)], material, rest=x))
    else:
        terms.append(BendSpring.at_rest(triples, 2.0 * material.bending_rigidity / mean_length, x))
    if material.bend_damping:
        terms.append(BendDamper(triples, material.bending_rigidity * material.bend_damping / mean_length))
    _record_derivations(material, terms, masses, critical)
    out = Structure(x, np.zeros_like(x), masses, fixed, terms, {"strands": strand_table(counts)})
    if sag_free:
        out.sag_free_report = balance(out.system(), gravity=gravity)
    return out


#: The fields that the static balance of ``sag_free`` depends on (through the masses and the stiffnesses);
#: :func:`potentia.sag_free` refuses their gradients (``rest_shape._refuse_balanced_fields``).
BALANCED_FIELDS = ("density", "radius", "young_modulus", "shear_modulus")


def _record_derivations(material: StrandMaterial, terms: list[Term], masses: np.ndarray, critical: np.ndarray) -> None:
    """Give each term of :func:`strands` its ``derivations``: d(parameter)/d(field) for every field it depends on.

    Every parameter is a power law in the fields, so that each derivative is the parameter times its exponent over
    the field (k = E A / ℓ ∝ E r², k_b = 2 E I / ℓ̄ ∝ E r⁴, G J ∝ G r⁴, kd = E I τ / ℓ̄, m ∝ ρ r²), but for the
    stretch damping c = ζ 2 √(k μ) (μ ∝ ρ r²): dc/dζ = 2 √(k μ), dc/dE = c / 2E, dc/dρ = c / 2ρ, dc/dr = 2c / r.
    The masses are recorded on the springs, as the name ``"masses"``.
    """
    E, G, rho, r = material.young_modulus, material.shear_modulus, material.density, material.radius
    spring, rest = terms[0], terms[1]
    c = spring.damping
    records = {
        spring: [("masses", "density", masses / rho), ("masses", "radius", 2.0 * masses / r),
                 ("stiffness", "young_modulus", spring.stiffness / E),
                 ("stiffness", "radius", 2.0 * spring.stiffness / r),
                 ("damping", "damping_ratio", critical), ("damping", "young_modulus", c / (2.0 * E)),
                 ("damping", "density", c / (2.0 * rho)), ("damping", "radius", 2.0 * c / r)],
    }  # fmt: skip
    bend = "bend_stiffness" if isinstance(rest, ElasticRod) else "stiffness"
    kb = rest.get_parameter(bend)
    records[rest] = [(bend, "young_modulus", kb / E), (bend, "radius", 4.0 * kb / r)]
    if isinstance(rest, ElasticRod):
        K = rest.twist_stiffness
        records[rest] += [("twist_stiffness", "shear_modulus", K / G), ("twist_stiffness", "radius", 4.0 * K / r)]
    if len(terms) > 2:
        kd = terms[2].damping
        records[terms[2]] = [("damping", "young_modulus", kd / E), ("damping", "bend_damping",
                             kd / material.bend_damping), ("damping", "radius", 4.0 * kd / r)]  # fmt: skip
    for term, rows in records.items():
        term.derivations = [Derivation(material, field, name, d) for name, field, d in rows]
    refusals = []
    if not material.bend_damping:
        refusals.append(("bend_damping", "it is 0, so the strands were built without a BendDamper to carry it; build "
                                         "them with bend_damping > 0 to differentiate it"))  # fmt: skip
    spring.derivations += [Derivation(material, field, "", None, refused=why) for field, why in refusals]


def material_derivatives(system, material: StrandMaterial, field: str) -> list[tuple[Term | None, str, np.ndarray]]:
    """How the parameters of the elements that :func:`strands` built (and the masses) depend on a material field.

    The terms that ``strands(curves, material)`` returns record it (their ``derivations``), so a system made from
    them, alone or with other terms, knows it: this is :meth:`potentia.ParticleSystem.derived_parameters`.

    Parameters
    ----------
    system : ParticleSystem or Structure
        A system with the strands' terms (a Structure: the one ``strands`` returned).
    material : StrandMaterial
        The material given to ``strands`` (or one equal to it).
    field : str
        One of the material's fields: density, radius, young_modulus, shear_modulus, damping_ratio, bend_damping.

    Returns
    -------
    list of (Term or None, str, ndarray)
        (term, parameter name, dθ/d(field) shaped like the parameter); (None, ``"masses"``, dm/d(field) (n,),
        kg per unit of the field) for the masses.

    Raises
    ------
    ValueError
        If no term was built from ``material``, ``field`` is not one of its fields, or the dependence cannot be
        differentiated: ``bend_damping`` of strands built with it 0 (no BendDamper carries it), or a field
        that the rest shape of ``sag_free=True`` depends on.
    """
    return derived_parameters(system.terms, material, field)
