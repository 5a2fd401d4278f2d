"""A discrete elastic rod whose state is its points: bending about both axes and twist, so that curls hold."""

from __future__ import annotations

import numpy as np

from .. import _validate as check
from . import _bend_kernels as bk
from . import _kernels as kern
from . import _twist_kernels as tk
from .base import ElementPartition, Term
from .bend import BendSpring
from .elements import TwistQuads
from .parameters import derivatives_doc, element_forces, setter_doc, validated


class ElasticRod(Term):
    """Bending and twisting of strands of consecutive particles: a vertex-only discrete Kirchhoff rod.

    The rod's energy is the sum of two kinds of element, both functions of the points alone
    (no material frame is carried: the state stays the note's flat vector of positions, §2):

    * **bending** at every interior point, the bend spring of the note's §6 with rest angles,
      U = k/2 (1 − cos(θ − θ0)) ≈ E I (θ − θ0)² / (2 ℓ̄) with k = 2 E I / ℓ̄ (ℓ̄ the mean rest
      length of the two segments), which is E I κ² ℓ̄ / 2 for a curvature κ = (θ − θ0)/ℓ̄;
    * **twist** on every interior segment, joining four points (``_twist_kernels``): with a, b
      the curvature binormals at the segment's two ends and ψ the dihedral angle between
      them (the discrete torsion τ ℓ of the curve), U = K/2 r², r = ‖a‖‖b‖ sin(ψ − ψ0), so
      that U ≈ G J ω (ψ − ψ0)² / (2 ℓ) near rest: the torsional energy G J τ² ℓ / 2 of a
      Kirchhoff rod whose material frame follows the curve's own (Frenet) frame.

    Together they hold the rest curvature *vector*: the magnitude of each bend (E I), and its
    direction relative to its neighbours (G J), so a helix that uncoils, or a curl that turns
    its bends out of their planes, stores energy, while the note's bend spring alone lets it
    change its dihedral angles for free. This is the model of tightly coiled hair of Shi, Wu,
    Parr, Darke and Kim, "Lifted Curls: A Model for Tightly Coiled Hair Simulation" (SCA 2023),
    whose energy is written in curvature and torsion from the vertices, without per-edge frames;
    the twist term here is our own smooth form of it (a polynomial in the unit segments, see
    ``_twist_kernels``), exact to the last digit in its derivatives.

    A straight segment has no Frenet frame, and a real straight hair twists freely about its
    axis, so the twist stiffness fades with the rest curvature: with κ̄1, κ̄2 the rest curvatures
    at the segment's ends (sin θ0 / ℓ̄) and ρ = ``straight_radius``,
    ω = (κ̄1² κ̄2² / (κ̄1² κ̄2² + ρ⁻⁴))², which is 1 for curls of radius well below ρ and falls as
    (κ̄ ρ)⁸ for straighter strands. K = G J ω / (ℓ1 ‖ā‖² ‖b̄‖²) with ℓ1 the segment's rest
    length and ‖ā‖‖b̄‖ the rest product of the bends' sines. At the short scale of one
    segment the Frenet frame is stiffer than a rod's material frame (which can twist a little
    to let a bend turn); for a uniformly deformed helix the two are the same, and the
    extension of a coil spring under load matches Kirchhoff's closed form
    (``tests/terms/rod``).

    The energy is invariant to rigid motions (no net force or torque), its forces are its exact
    gradient, and both Jacobians are exact (``check_derivatives``). With ``definite=True`` the
    bend blocks are those of :class:`BendSpring` and the twist blocks the Gauss–Newton
    −K ∇r ∇rᵀ, both negative semi-definite and exact at rest. Elements lie within a strand and
    span four consecutive points, so the strand solver's band has a half-bandwidth of 3
    (:meth:`elements` returns :class:`~potentia.terms.elements.BendTriples` and
    :class:`~potentia.terms.elements.TwistQuads`).

    Stretching is not part of this term: :func:`potentia.strands` pairs it with a
    :class:`Spring` per segment.

    Parameters
    ----------
    strands : (S, P) int array, or a list of 1-D int arrays
        The particles of each strand in order from root to tip; at least 3 per strand.
    material : StrandMaterial
        Or any object with ``bending_rigidity`` E I (N m²) and ``torsional_rigidity`` G J (N m²), both > 0.
    rest : None or (n, 3) array of float, optional
        The rest shape (m); None (default): the positions when the rod is added to a system.
    straight_radius : float, optional
        ρ > 0 (m), default 0.03: bends of rest radius of curvature well above ρ count as straight
        and carry no twist stiffness.

    Attributes
    ----------
    triples : (m, 3) int64, quads : (q, 4) int64
        The bend and twist elements.
    bend_stiffness : (m,) float64
        k = 2 E I / ℓ̄ (J) of the bends.
    rest_angles : (m,) float64
        θ0 (rad) of the bends; assignable (:func:`potentia.sag_free` sets them).
    twist_stiffness : (q,) float64
        K (J) of the twists.
    rest_twists : (q,) float64
        ψ0 (rad), the rest dihedral angles; assignable.

    Raises
    ------
    ValueError
        For a strand of fewer than 3 points, a non-positive rigidity or ``straight_radius``, a
        zero-length segment in the rest shape, or an index out of range (naming the strand).
    """

    rigid_invariant = True
    rest_parameters = ("rest_angles", "rest_twists")
    parameters = ("bend_stiffness", "rest_angles", "twist_stiffness", "rest_twists")

    def __init__(self, strands, material, rest=None, straight_radius: float = 0.03) -> None:
        self.strands = _strand_list(strands)
        self.bending_rigidity = _rigidity(material, "bending_rigidity")
        self.torsional_rigidity = _rigidity(material, "torsional_rigidity")
        self.straight_radius = check.scalar(straight_radius, "ElasticRod: straight_radius", positive=True)
        self.triples = _windows(self.strands, 3)
        self.quads = _windows(self.strands, 4)
        for a in (self.triples, self.quads):
            a.flags.writeable = False
        self._q = [np.ascontiguousarray(self.quads[:, a]) for a in range(4)]
        self._box = kern.OPEN_SPACE
        self._bend: BendSpring | None = None
        if rest is not None:
            x = check.vectors(rest, "ElasticRod: rest")
            self._check_range(len(x), "rest")
            self._set_rest(x, kern.OPEN_SPACE)

    # -- the rest shape ------------------------------------------------------------------------------------------
    def _check_range(self, n: int, what: str) -> None:
        for s, idx in enumerate(self.strands):
            bad = (idx < 0) | (idx >= n)
            if bad.any():
                raise ValueError(f"ElasticRod: strands[{s}] has particle {int(idx[bad][0])}, outside the {n} "
                                 f"particles of the {what}")  # fmt: skip

    def _set_rest(self, x: np.ndarray, box: np.ndarray) -> None:
        """Stiffnesses and rest angles from the rest shape x (n, 3)."""
        for s, idx in enumerate(self.strands):
            d = np.diff(x[idx], axis=0)
            zero = np.flatnonzero(np.einsum("ij,ij->i", d, d) == 0.0)
            if len(zero):
                i = int(zero[0])
                raise ValueError(f"ElasticRod: strands[{s}] has a zero-length segment between its points {i} and "
                                 f"{i + 1} (particles {idx[i]} and {idx[i + 1]})")  # fmt: skip
        t = self.triples
        la = np.linalg.norm(x[t[:, 1]] - x[t[:, 0]], axis=1)
        lb = np.linalg.norm(x[t[:, 2]] - x[t[:, 1]], axis=1)
        mean = 0.5 * (la + lb)  # ℓ̄ of each bend
        c, s = np.empty(len(t)), np.empty(len(t))
        bk.bend_angles(x, *[np.ascontiguousarray(t[:, a]) for a in range(3)], box, c, s)
        self._bend = BendSpring(t, 2.0 * self.bending_rigidity / mean, np.arctan2(s, c))
        # twists: the quadruple (i − 1, i, i + 1, i + 2) has its bends at triples i and i + 1 of its strand
        C, S = np.empty(len(self.quads)), np.empty(len(self.quads))
        tk.twist_angles(x, *self._q, box, C, S)
        first = _first_triples(self.strands)
        ka = s[first] / mean[first]  # rest curvatures κ̄ = sin θ0 / ℓ̄ at the two bends
        kb = s[first + 1] / mean[first + 1]
        ell = la[first + 1]  # ℓ1, the middle segment (the second segment of the first bend)
        k2 = (ka * kb) ** 2
        omega = (k2 / (k2 + self.straight_radius**-4.0)) ** 2
        sines = np.hypot(C, S)  # |ā||b̄|
        with np.errstate(divide="ignore", invalid="ignore"):
            K = np.where(sines > 0.0, self.torsional_rigidity * omega / (ell * sines**2), 0.0)
        self.twist_stiffness = K
        self.twist_stiffness.flags.writeable = False
        self.rest_twists = np.arctan2(S, C)

    @property
    def bend_stiffness(self) -> np.ndarray:
        """k = 2 E I / ℓ̄ (J) of every bend, shape (m,), read-only."""
        return self._rest_bend().stiffness

    @property
    def rest_angles(self) -> np.ndarray:
        """θ0 (rad) of every bend, shape (m,); assignable (values in [0, π]), as :func:`potentia.sag_free` does."""
        return self._rest_bend().rest_angles

    @rest_angles.setter
    def rest_angles(self, value) -> None:
        self._rest_bend().set_rest("rest_angles", value)  # validates [0, π]

    @property
    def rest_twists(self) -> np.ndarray:
        """ψ0 (rad), the rest dihedral angle of every twist quadruple, shape (q,); assignable."""
        return self._psi0

    @rest_twists.setter
    def rest_twists(self, value) -> None:
        psi = check.coefficient(value, "ElasticRod: rest_twists", len(self.quads), signed=True)
        self._psi0 = psi
        self._cos0, self._sin0 = np.cos(psi), np.sin(psi)
        for a in (self._psi0, self._cos0, self._sin0):
            a.flags.writeable = False

    def _rest_bend(self) -> BendSpring:
        if self._bend is None:
            raise ValueError("ElasticRod: the rest shape is unknown until the rod is added to a system (or give rest=)")
        return self._bend

    # -- the Term interface --------------------------------------------------------------------------------------
    def bind(self, system) -> None:
        self._check_range(system.n, "system")
        self._box = kern.image_box(system.box)
        if self._bend is None:
            self._set_rest(system.x, self._box)
        self._bend.bind(system)
        self._partition = ElementPartition(self.quads, system.n)

    def energy(self, x, v) -> float:
        twist = tk.twist_energy(x, *self._q, self._box, self.twist_stiffness, self._cos0, self._sin0)
        return self._bend.energy(x, v) + float(twist)

    def add_forces(self, x, v, f) -> None:
        self._bend.add_forces(x, v, f)
        p = self._partition
        tk.twist_forces(x, *self._q, self._box, self.twist_stiffness, self._cos0, self._sin0, p.order, p.starts, f)

    def add_jacobians(self, x, v, jac, definite) -> None:
        self._bend.add_jacobians(x, v, jac, definite)
        T = np.empty((len(self.quads), 4, 4, 3, 3))
        tk.twist_blocks(x, *self._q, self._box, self.twist_stiffness, self._cos0, self._sin0, bool(definite), T)
        jac.add_blocks(self.quads, dfdx=T)

    def elements(self, x):
        """The bends as :class:`~potentia.terms.elements.BendTriples` and the twists as ``TwistQuads``.

        Parameters
        ----------
        x : (n, 3) float64
            Positions (m).

        Returns
        -------
        tuple of BendTriples and TwistQuads
            The two records.
        """
        return (*self._bend.elements(x), TwistQuads(*self._q, self.twist_stiffness, self._cos0, self._sin0))

    @derivatives_doc(
        """∂f/∂θ of the bends' k and θ0 or the twists' K and ψ0 (note §6 and ``_twist_kernels``).

        The bends are :class:`BendSpring`'s (its ``stiffness`` and ``rest_angles``). The twist forces
        f_α = −K r ∇_α r are linear in K: ∂f/∂K is the quadruple's own force (``_twist_kernels.twist_forces``)
        at K = 1; ∂f/∂ψ0 is ``_twist_kernels.twist_rest_derivatives``.""",
        (
            'name : {"bend_stiffness", "rest_angles", "twist_stiffness", "rest_twists"}',
            "k (J), θ0 (rad), K (J) or ψ0 (rad).",
        ),  # fmt: skip
        ("(m, 3) or (q, 4) int64", "The bends' triples or the twists' quadruples."),
        ("(m, 3, 3) or (q, 4, 3) float64", "D[e, α] = ∂f_α/∂θ_e on the element's particles (N/J or N/rad)."),
    )
    def parameter_derivatives(self, name: str, x: np.ndarray, v: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        self._check_parameter(name)
        if name in ("bend_stiffness", "rest_angles"):
            return self._rest_bend().parameter_derivatives("stiffness" if name == "bend_stiffness" else name, x, v)
        if name == "twist_stiffness":
            one = np.ones(len(self.quads))

            def add(xg, vg, cols, order, starts, f):
                tk.twist_forces(xg, *cols, self._box, one, self._cos0, self._sin0, order, starts, f)

            return self.quads, element_forces(self.quads, x, v, add)
        D = np.empty((len(self.quads), 4, 3))
        tk.twist_rest_derivatives(x, *self._q, self._box, self.twist_stiffness, self._cos0, self._sin0, D)
        return self.quads, D

    @setter_doc("Set ``bend_stiffness`` k (J) or ``twist_stiffness`` K (J), >= 0, ``rest_angles`` θ0 (rad) in [0, π] "
                "or ``rest_twists`` ψ0 (rad).", '{"bend_stiffness", "rest_angles", "twist_stiffness", "rest_twists"}',
                ("(m,) or (q,) array_like", "The new values, one per bend or per twist."),
                "negative, not finite, or (rest angles) above π")  # fmt: skip
    def set_parameter(self, name: str, values) -> None:
        self._check_parameter(name)
        new = validated(self, name, values, signed=name == "rest_twists")
        if name == "bend_stiffness":
            self._rest_bend().set_parameter("stiffness", new)
        elif name == "twist_stiffness":
            new.flags.writeable = False
            self.twist_stiffness = new
        else:
            setattr(self, name, new)

    def angles(self, x: np.ndarray) -> np.ndarray:
        """The turning angle θ between neighbouring segments, at every bend.

        Parameters
        ----------
        x : (n, 3) float64
            Positions (m).

        Returns
        -------
        (m,) float64
            θ (rad).
        """
        c, s = self._rest_bend().angles(x)
        return np.arctan2(s, c)

    def twists(self, x: np.ndarray) -> np.ndarray:
        """The dihedral angle ψ of every twist quadruple, 0 where a bend is straight.

        Parameters
        ----------
        x : (n, 3) float64
            Positions (m).

        Returns
        -------
        (q,) float64
            ψ (rad).
        """
        C, S = np.empty(len(self.quads)), np.empty(len(self.quads))
        tk.twist_angles(x, *self._q, self._box, C, S)
        return np.arctan2(S, C)


def _rigidity(material, name: str) -> float:
    value = getattr(material, name, None)
    if value is None:
        raise ValueError(f"ElasticRod: material must be a potentia.StrandMaterial (or have {name}), got "
                         f"{type(material).__name__}")  # fmt: skip
    return check.scalar(value, f"ElasticRod: material.{name}", positive=True)


def _strand_list(strands) -> list[np.ndarray]:
    """The strands as a list of int64 index arrays of at least 3 points each."""
    if isinstance(strands, np.ndarray) and strands.ndim == 2:
        strands = list(strands)
    if not isinstance(strands, (list, tuple)) or not strands:
        raise ValueError("ElasticRod: strands must be an (S, P) int array or a non-empty list of index arrays")
    out = []
    for s, idx in enumerate(strands):
        a = np.asarray(idx)
        if a.ndim != 1 or not (np.issubdtype(a.dtype, np.integer) or a.size == 0):
            raise ValueError(f"ElasticRod: strands[{s}] must be a 1-D array of particle indices, got {a.dtype} "
                             f"{a.shape}")  # fmt: skip
        if len(a) < 3:
            raise ValueError(f"ElasticRod: strands[{s}] has {len(a)} points; a strand needs at least 3")
        out.append(np.ascontiguousarray(a, dtype=np.int64))
    return out


def _windows(strands: list[np.ndarray], width: int) -> np.ndarray:
    """Every run of ``width`` consecutive points of every strand, (m, width)."""
    rows = [np.lib.stride_tricks.sliding_window_view(s, width) for s in strands if len(s) >= width]
    return np.ascontiguousarray(np.concatenate(rows) if rows else np.zeros((0, width), dtype=np.int64))


def _first_triples(strands: list[np.ndarray]) -> np.ndarray:
    """For every quadruple, the index of the triple of its first bend (the next triple is its second)."""
    out, base = [], 0
    for s in strands:
        bends = len(s) - 2
        out.append(base + np.arange(bends - 1))
        base += bends
    return np.concatenate(out).astype(np.int64) if out else np.zeros(0, dtype=np.int64)
