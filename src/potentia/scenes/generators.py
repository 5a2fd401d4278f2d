"""Generators of common structures: hair, rope, cloth, orbits.

Each returns a :class:`Structure`: particles, the terms acting on them, and the
connectivity a viewer draws. Units are SI throughout: m, kg, s; stiffness in
N/m (springs, colliders) or J (:class:`~potentia.BendSpring`), damping in N s/m.
"""

from __future__ import annotations

import numpy as np

from ..io.hair import HairModel
from ..motion import RigidMotion
from ..terms import AllPairsPowerLaw, BendSpring, Sphere, Spring, Term
from .strands import StrandMaterial
from .strands import strands as material_strands
from .structure import Structure, strand_table


def _chain_terms(counts, stiffness, damping, bend_stiffness, rest_length=None, rest_shape=None) -> list[Term]:
    """Stretch springs between neighbours along each strand, and bend springs on their triples.

    Strand s owns the ``counts[s]`` consecutive particles after those of
    strands 0 … s − 1. The bend springs are straight at rest, or, given
    ``rest_shape`` (n, 3), take their rest angles from it.
    """
    counts = np.asarray(counts)
    strand = np.repeat(np.arange(len(counts)), counts)  # strand of each particle
    j = np.arange(len(strand))
    first = j[:-1][strand[:-1] == strand[1:]]  # p, p + 1 on one strand
    terms: list[Term] = [Spring(np.stack([first, first + 1], 1), stiffness, damping, rest_length=rest_length)]
    first = j[:-2][strand[:-2] == strand[2:]]  # p, p + 1, p + 2 on one strand
    if bend_stiffness > 0 and len(first):
        triples = np.stack([first, first + 1, first + 2], 1)
        bend = BendSpring(triples, bend_stiffness) if rest_shape is None else BendSpring.at_rest(
            triples, bend_stiffness, rest_shape)  # fmt: skip
        terms.append(bend)
    return terms


def hair(
    strands: int = 300,
    points: int = 16,
    length: float = 0.25,
    head_radius: float = 0.1,
    curl: float = 0.0,
    curl_turns: float = 3.0,
    mass: float = 1e-4,
    stretch_stiffness: float = 50.0,
    stretch_damping: float = 0.01,
    bend_stiffness: float = 2e-4,
    head_stiffness: float = 200.0,
    head_damping: float = 0.02,
    seed: int = 0,
    material: StrandMaterial | None = None,
    head_motion: RigidMotion | None = None,
    curl_start: float = 0.2,
    fixed_points: int = 2,
    strand_model: str = "elastic-rod",
    grow: str = "out",
    root_latitudes=(20.0, 90.0),
) -> Structure:
    """Strands rooted on a band of latitudes of a spherical head (centre at the origin).

    Roots are spread evenly (a Fibonacci lattice) between ``root_latitudes``
    (degrees; default above 20°) and each strand grows along the head's normal
    (``grow="out"``) or hangs straight down from its root (``grow="down"``: a
    groom of hanging curls, for roots below the equator), optionally as a helix of radius
    ``curl`` (m) with ``curl_turns`` turns (the curl of a strand's initial
    shape; the bend springs' rest state is straight), whose radius grows from 0
    at the root to ``curl`` over the first ``curl_start`` of the strand. The
    first ``fixed_points`` points of each strand are fixed (2: the root and its
    direction; 3 on a curl also hold its turn about the root's axis). Terms:
    stretch :class:`Spring` (rest length: the initial segments), note §6
    :class:`BendSpring`, and the head as a :class:`Sphere` collider. ``mass``
    is per particle (kg). Given ``material`` (:class:`~potentia.StrandMaterial`),
    the strands are :func:`~potentia.strands` of their initial shape instead (of
    ``strand_model``), which is then also their rest shape, and ``mass``, ``stretch_stiffness``,
    ``stretch_damping`` and ``bend_stiffness`` are not used. Given ``head_motion``
    (:class:`~potentia.RigidMotion`), the head collider moves with it and the
    fixed root points are driven by it: a head that turns and nods.

    Parameters
    ----------
    strands : int, optional
        Number of strands, default 300.
    points : int, optional
        Points per strand, default 16.
    length : float, optional
        Length of each strand (m), default 0.25.
    head_radius : float, optional
        Radius of the head (m), default 0.1.
    curl : float, optional
        Radius of the initial helix (m), default 0: straight.
    curl_turns : float, optional
        Turns of the helix along a strand (dimensionless), default 3.
    mass : float, optional
        Mass of each particle (kg), default 1e-4.
    stretch_stiffness : float, optional
        ks of the stretch springs (N/m), default 50.
    stretch_damping : float, optional
        kd of the stretch springs (N s/m), default 0.01.
    bend_stiffness : float, optional
        k of the bend springs (J), default 2e-4; 0: none.
    head_stiffness : float, optional
        ks of the head collider (N/m), default 200.
    head_damping : float, optional
        kd of the head collider (N s/m), default 0.02.
    seed : int, optional
        Seed of the roots' jitter and the helices' phases, default 0.
    material : StrandMaterial, optional
        Make the strands :func:`~potentia.strands` of this material instead (the mass and spring
        arguments are then not used).
    head_motion : RigidMotion, optional
        Move the head with this motion and drive the fixed root points by it.
    curl_start : float, optional
        The fraction of a strand over which the curl grows in, in [0, 1] (dimensionless), default 0.2.
    fixed_points : int, optional
        Fixed points at the root of each strand, in [2, points], default 2.
    strand_model : str, optional
        The model of :func:`~potentia.strands` with a ``material`` (default "elastic-rod").
    grow : {"out", "down"}, optional
        Along the head's normal (default) or straight down from the root.
    root_latitudes : (2,) sequence of float, optional
        The band of latitudes of the roots (degrees), increasing in [−90, 90]; default (20, 90).

    Returns
    -------
    Structure
        The particles, terms and connectivity; ``.system()`` makes the ParticleSystem.

    Raises
    ------
    ValueError
        If ``grow``, ``root_latitudes``, ``curl_start`` or ``fixed_points`` is out of range.
    """
    if grow not in GROWTH:
        raise ValueError(f"grow must be one of {', '.join(GROWTH)}, got {grow!r}")
    band = np.asarray(root_latitudes, dtype=float)
    if band.shape != (2,) or not (-90.0 <= band[0] < band[1] <= 90.0):
        raise ValueError(f"root_latitudes must be two increasing angles in [-90, 90] (degrees), got {band.tolist()}")
    lo, hi = np.sin(np.radians(band))
    rng = np.random.default_rng(seed)
    i = np.arange(strands) + 0.5
    z = hi - (hi - lo) * i / strands
    phi = i * np.pi * (3.0 - np.sqrt(5.0)) + 0.05 * rng.standard_normal(strands)
    r = np.sqrt(1.0 - z * z)
    normal = np.stack([r * np.cos(phi), r * np.sin(phi), z], axis=1)
    # two unit vectors perpendicular to each normal, for the curl
    helper = np.where(np.abs(normal[:, 2:3]) < 0.9, [[0.0, 0.0, 1.0]], [[1.0, 0.0, 0.0]])
    e1 = np.cross(normal, helper)
    e1 /= np.linalg.norm(e1, axis=1, keepdims=True)
    e2 = np.cross(normal, e1)
    s = np.linspace(0.0, length, points)
    angle = 2 * np.pi * curl_turns * s / length + rng.uniform(0, 2 * np.pi, (strands, 1))
    if not 0.0 <= curl_start <= 1.0:
        raise ValueError(f"curl_start = {curl_start:g} must be in [0, 1] (a fraction of the strand)")
    if not 2 <= fixed_points <= points:
        raise ValueError(f"fixed_points = {fixed_points} must be in [2, points = {points}]")
    ramp = np.minimum(1.0, s / (curl_start * length)) if curl_start > 0 else np.ones_like(s)  # curl grows in
    if grow == "down":  # about a vertical axis one coil radius out from the root, the root on the head
        out = normal * [1.0, 1.0, 0.0]
        out /= np.maximum(np.linalg.norm(out, axis=1, keepdims=True), 1e-300)
        e1, e2 = -out, np.cross([0.0, 0.0, 1.0], out)
        axis = head_radius * normal[:, None, :] + curl * ramp[None, :, None] * out[:, None, :]
        axis = axis - s[None, :, None] * np.array([0.0, 0.0, 1.0])
        angle = angle - angle[:, :1]  # the curl starts at the root
    else:
        axis = normal[:, None, :] * (head_radius + s[None, :, None])
    offset = (
        curl * ramp[None, :, None] * (np.cos(angle)[..., None] * e1[:, None] + np.sin(angle)[..., None] * e2[:, None])
    )
    x = (axis + offset).reshape(-1, 3)
    idx = np.arange(strands * points).reshape(strands, points)
    fixed = np.zeros(len(x), dtype=bool)
    fixed[idx[:, :fixed_points].ravel()] = True
    head = Sphere((0.0, 0.0, 0.0), head_radius, head_stiffness, head_damping, motion=head_motion)
    if material is not None:
        st = material_strands(x.reshape(strands, points, 3), material, fixed_root_points=fixed_points,
                              model=strand_model)  # fmt: skip
        out = Structure(st.positions, st.velocities, st.masses, st.fixed, [*st.terms, head], {"strands": idx})
    else:
        terms = _chain_terms(np.full(strands, points), stretch_stiffness, stretch_damping, bend_stiffness)
        terms.append(head)
        out = Structure(x, np.zeros_like(x), np.full(len(x), float(mass)), fixed, terms, {"strands": idx})
    return _with_head_motion(out, head_motion)


def _with_head_motion(structure: Structure, head_motion: RigidMotion | None) -> Structure:
    """``structure`` with its fixed particles (the roots) driven by ``head_motion``, if any."""
    if head_motion is not None:
        structure.drives.append((np.flatnonzero(structure.fixed), head_motion))
    return structure


HAIR_UP = ("z", "y")
#: How the strands of :func:`hair` leave the head.
GROWTH = ("out", "down")


def hair_from_model(
    model: HairModel,
    subsample: int = 1,
    max_strands: int | None = None,
    scale: float = 1.0,
    translate=(0.0, 0.0, 0.0),
    up: str = "z",
    mass: float = 1e-4,
    stretch_stiffness: float = 50.0,
    stretch_damping: float = 0.01,
    bend_stiffness: float = 2e-4,
    fixed_points: int = 2,
    head_radius: float | None = None,
    head_center=(0.0, 0.0, 0.0),
    head_stiffness: float = 200.0,
    head_damping: float = 0.02,
    material: StrandMaterial | None = None,
    head_motion: RigidMotion | None = None,
    strand_model: str = "elastic-rod",
) -> Structure:
    """Strands of a ``.hair`` model (:func:`potentia.io.read_hair`) whose shape is their rest shape.

    Each strand keeps every ``subsample``-th point and its tip; ``max_strands``
    keeps that many strands, evenly spread through the file's order. Points
    are mapped to x' = scale · R x + translate, R turning a ``up = "y"``
    model's y axis onto z (x, y, z → x, −z, y) and the identity for "z". A
    point that coincides with the one before it is dropped, and a strand left
    with fewer than 3 points is skipped. Terms: stretch :class:`Spring` at
    the initial segment lengths, :class:`BendSpring` with the initial angles as
    rest angles (:meth:`BendSpring.at_rest`), so that the model as read is an
    equilibrium; and, given ``head_radius`` (m), a :class:`Sphere` head at
    ``head_center``. The first ``fixed_points`` points of each strand (its
    root) are fixed. ``mass`` is per particle (kg). Given ``material``
    (:class:`~potentia.StrandMaterial`), the strands are :func:`~potentia.strands`
    of the kept points, so a model sampled more finely or coarsely (``subsample``)
    is the same hair, and ``mass``, ``stretch_stiffness``, ``stretch_damping``
    and ``bend_stiffness`` are not used. ``head_motion`` moves the head and
    drives the roots, as in :func:`hair`.

    Parameters
    ----------
    model : HairModel
        The strands, as :func:`potentia.io.read_hair` reads them.
    subsample : int, optional
        Keep every ``subsample``-th point of each strand (and its tip), >= 1; default 1.
    max_strands : int, optional
        Keep at most this many strands, evenly spread; None (default): all.
    scale : float, optional
        Factor from the model's length unit to metres (m per model unit), default 1.
    translate : (3,) sequence of float, optional
        Added after scaling (m), default zeros.
    up : {"z", "y"}, optional
        The model's up axis, default "z".
    mass : float, optional
        Mass of each particle (kg), default 1e-4.
    stretch_stiffness : float, optional
        ks of the stretch springs (N/m), default 50.
    stretch_damping : float, optional
        kd of the stretch springs (N s/m), default 0.01.
    bend_stiffness : float, optional
        k of the bend springs (J), default 2e-4; 0: none.
    fixed_points : int, optional
        Fixed points at the root of each strand, >= 0; default 2.
    head_radius : float, optional
        Radius of a spherical head collider (m); None (default): no head.
    head_center : (3,) sequence of float, optional
        Centre of the head (m), default the origin.
    head_stiffness : float, optional
        ks of the head collider (N/m), default 200.
    head_damping : float, optional
        kd of the head collider (N s/m), default 0.02.
    material : StrandMaterial, optional
        Make the strands :func:`~potentia.strands` of this material instead (the mass and spring
        arguments are then not used).
    head_motion : RigidMotion, optional
        Move the head with this motion and drive the fixed root points by it.
    strand_model : str, optional
        The model of :func:`~potentia.strands` with a ``material`` (default "elastic-rod").

    Returns
    -------
    Structure
        The particles, terms and connectivity; ``.system()`` makes the ParticleSystem.

    Raises
    ------
    ValueError
        If ``up``, ``subsample``, ``max_strands`` or ``fixed_points`` is out of range, or no strand
        keeps 3 distinct points.
    """
    if up not in HAIR_UP:
        raise ValueError(f"up = {up!r} must be one of {', '.join(HAIR_UP)}")
    if subsample < 1 or (max_strands is not None and max_strands < 1) or fixed_points < 0:
        raise ValueError("subsample and max_strands must be >= 1, fixed_points >= 0")
    strands = model.strands()
    if max_strands is not None and max_strands < len(strands):
        pick = np.unique(np.linspace(0, len(strands) - 1, max_strands).round().astype(int))
        strands = [strands[i] for i in pick]
    size = float(np.ptp(model.points, axis=0).max()) if len(model.points) else 0.0
    R = np.eye(3) if up == "z" else np.array([[1.0, 0.0, 0.0], [0.0, 0.0, -1.0], [0.0, 1.0, 0.0]])
    kept = []
    for s in strands:
        keep = np.arange(0, len(s), subsample)
        if len(s) and keep[-1] != len(s) - 1:
            keep = np.append(keep, len(s) - 1)
        p = s[keep].astype(np.float64) @ R.T * scale + np.asarray(translate, dtype=np.float64)
        distinct = np.linalg.norm(np.diff(p, axis=0), axis=1) > 1e-9 * size * scale
        p = p[np.concatenate([[True], distinct])]
        if len(p) >= 3:
            kept.append(p)
    if not kept:
        raise ValueError(f"no strand of the {len(strands)} read has 3 or more distinct points after subsampling")
    counts = np.array([len(p) for p in kept])
    head = [] if head_radius is None else [Sphere(head_center, head_radius, head_stiffness, head_damping,
                                                  motion=head_motion)]  # fmt: skip
    drawing = {"strands": strand_table(counts)}
    if material is not None:
        st = material_strands(kept, material, fixed_root_points=min(fixed_points, int(counts.min())),
                              model=strand_model)  # fmt: skip
        return _with_head_motion(Structure(st.positions, st.velocities, st.masses, st.fixed, [*st.terms, *head],
                                           drawing), head_motion)  # fmt: skip
    x = np.concatenate(kept)
    fixed = np.zeros(len(x), dtype=bool)
    starts = np.concatenate([[0], np.cumsum(counts)[:-1]])
    for start, c in zip(starts, counts, strict=True):
        fixed[start : start + min(fixed_points, c)] = True
    terms = _chain_terms(counts, stretch_stiffness, stretch_damping, bend_stiffness, rest_shape=x)
    return _with_head_motion(Structure(x, np.zeros_like(x), np.full(len(x), float(mass)), fixed, [*terms, *head],
                                       drawing), head_motion)  # fmt: skip


def rope(
    start=(0.0, 0.0, 0.0),
    end=(1.0, 0.0, 0.0),
    points: int = 40,
    length: float | None = None,
    mass: float = 0.005,
    stiffness: float = 2000.0,
    damping: float = 0.05,
    bend_stiffness: float = 0.0,
    fixed: str = "both",
    material: StrandMaterial | None = None,
) -> Structure:
    """A chain of ``points`` particles on the segment from ``start`` to ``end``.

    ``length`` (m) is the rope's rest length, by default the distance between
    the ends; a longer rope between fixed ends starts compressed and sags.
    ``fixed`` is "both", "start", "end" or "none". ``mass`` is per particle (kg).
    Given ``material`` (:class:`~potentia.StrandMaterial`), the rope is
    :func:`~potentia.strands` of the straight segment, at rest as built (no
    ``length``), and ``mass``, ``stiffness``, ``damping`` and ``bend_stiffness``
    are not used.

    Parameters
    ----------
    start : (3,) sequence of float, optional
        The first particle's position (m), default the origin.
    end : (3,) sequence of float, optional
        The last particle's position (m), default (1, 0, 0).
    points : int, optional
        Number of particles, default 40.
    length : float, optional
        Rest length of the whole rope (m); None (default): the distance between the ends.
    mass : float, optional
        Mass of each particle (kg), default 0.005.
    stiffness : float, optional
        ks of each segment's spring (N/m), default 2000.
    damping : float, optional
        kd of each segment's spring (N s/m), default 0.05.
    bend_stiffness : float, optional
        k of the bend springs (J), default 0: none.
    fixed : {"both", "start", "end", "none"}, optional
        Which ends are fixed, default "both".
    material : StrandMaterial, optional
        Make the strands :func:`~potentia.strands` of this material instead (the mass and spring
        arguments are then not used).

    Returns
    -------
    Structure
        The particles, terms and connectivity; ``.system()`` makes the ParticleSystem.

    Raises
    ------
    ValueError
        If ``length`` is given with a ``material``.
    """
    start, end = np.asarray(start, float), np.asarray(end, float)
    t = np.linspace(0.0, 1.0, points)[:, None]
    x = start + t * (end - start)
    distance = float(np.linalg.norm(end - start))
    rest = (distance if length is None else length) / (points - 1)
    idx = np.arange(points)[None]
    mask = np.zeros(points, dtype=bool)
    mask[[0] if fixed == "start" else [-1] if fixed == "end" else [0, -1] if fixed == "both" else []] = True
    if material is not None:
        if length is not None:
            raise ValueError("a rope of a material is at rest as built: give no length")
        st = material_strands([x], material, fixed_root_points=0, fixed=mask)
        return Structure(st.positions, st.velocities, st.masses, st.fixed, st.terms, {"strands": idx})
    terms = _chain_terms([points], stiffness, damping, bend_stiffness, rest_length=rest)
    return Structure(x, np.zeros_like(x), np.full(points, float(mass)), mask, terms, {"strands": idx})


CLOTH_FIXED = ("top-corners", "top-edge", "left-edge", "corners", "none")


def cloth(
    width: float = 1.0,
    height: float = 1.0,
    nx: int = 30,
    ny: int = 30,
    origin=(0.0, 0.0, 0.0),
    mass: float = 0.001,
    stiffness: float = 60.0,
    shear_stiffness: float = 10.0,
    bend_stiffness: float = 0.5,
    damping: float = 0.02,
    fixed: str = "top-corners",
) -> Structure:
    """A vertical rectangular sheet in the x–z plane, hanging down from ``origin``.

    Row 0 is the top edge at z = origin z; columns run along +x. Springs:
    structural (grid neighbours), shear (diagonals), bend (skip-one
    neighbours), all at their initial lengths, with ``damping`` (N s/m).
    ``fixed``: "top-corners", "top-edge", "left-edge", "corners" or "none".
    ``mass`` is per particle (kg).

    Parameters
    ----------
    width : float, optional
        Extent along x (m), default 1.
    height : float, optional
        Extent along −z (m), default 1.
    nx, ny : int, optional
        Particles along x and along z, default 30 each.
    origin : (3,) sequence of float, optional
        Position of the top-left particle (m), default the origin.
    mass : float, optional
        Mass of each particle (kg), default 0.001.
    stiffness : float, optional
        ks of the structural springs (N/m), default 60.
    shear_stiffness : float, optional
        ks of the diagonal springs (N/m), default 10.
    bend_stiffness : float, optional
        ks of the skip-one springs (N/m), default 0.5; 0: none.
    damping : float, optional
        kd of every spring (N s/m), default 0.02.
    fixed : str, optional
        One of :data:`CLOTH_FIXED`, default "top-corners".

    Returns
    -------
    Structure
        The particles, terms and connectivity; ``.system()`` makes the ParticleSystem.
    """
    i, j = np.meshgrid(np.arange(ny), np.arange(nx), indexing="ij")
    dx, dz = width / (nx - 1), height / (ny - 1)
    x = np.asarray(origin, float) + np.stack([j.ravel() * dx, np.zeros(i.size), -i.ravel() * dz], axis=1)
    idx = np.arange(nx * ny).reshape(ny, nx)

    def link(a, b):
        return np.stack([a.ravel(), b.ravel()], 1)

    structural = np.concatenate([link(idx[:-1], idx[1:]), link(idx[:, :-1], idx[:, 1:])])
    shear = np.concatenate([link(idx[:-1, :-1], idx[1:, 1:]), link(idx[1:, :-1], idx[:-1, 1:])])
    bend = np.concatenate([link(idx[:-2], idx[2:]), link(idx[:, :-2], idx[:, 2:])])
    chosen = {
        "top-corners": [idx[0, 0], idx[0, -1]],
        "top-edge": idx[0],
        "left-edge": idx[:, 0],
        "corners": [idx[0, 0], idx[0, -1], idx[-1, 0], idx[-1, -1]],
        "none": [],
    }[fixed]
    mask = np.zeros(nx * ny, dtype=bool)
    mask[np.asarray(chosen, dtype=int)] = True
    # one Spring term for all three kinds (per-spring stiffness): one kernel call per evaluation
    kinds = [(structural, stiffness), (shear, shear_stiffness)]
    if bend_stiffness > 0 and min(nx, ny) >= 3:
        kinds.append((bend, bend_stiffness))
    pairs = np.concatenate([p for p, _ in kinds])
    ks = np.concatenate([np.full(len(p), float(k)) for p, k in kinds])
    terms: list[Term] = [Spring(pairs, ks, damping)]
    return Structure(x, np.zeros_like(x), np.full(nx * ny, float(mass)), mask, terms, {"grid": idx})


def orbit(bodies: list[dict], G: float = 6.674e-11) -> Structure:
    """Bodies under mutual Newtonian gravity: the power law α = −1, k = −G m_i m_j, on all pairs
    (:class:`~potentia.AllPairsPowerLaw` with weights m).

    Parameters
    ----------
    bodies : list of dict
        Each body's ``mass`` (kg), ``position`` (m) and optional ``velocity`` (m/s, default zeros).
    G : float, optional
        The gravitational constant (m³/(kg s²)), default 6.674e-11; 1 in units of your own.

    Returns
    -------
    Structure
        The particles, terms and connectivity; ``.system()`` makes the ParticleSystem.
    """
    m = np.array([b["mass"] for b in bodies], dtype=float)
    x = np.array([b["position"] for b in bodies], dtype=float)
    v = np.array([b.get("velocity", (0.0, 0.0, 0.0)) for b in bodies], dtype=float)
    terms: list[Term] = [AllPairsPowerLaw(-1.0, -G, m)] if len(m) > 1 else []
    return Structure(x, v, m, np.zeros(len(m), dtype=bool), terms, {})


#: Basis of each lattice's cubic unit cell, in units of the cell edge a.
LATTICE_BASES = {
    "fcc": np.array([[0.0, 0.0, 0.0], [0.5, 0.5, 0.0], [0.5, 0.0, 0.5], [0.0, 0.5, 0.5]]),
    "sc": np.zeros((1, 3)),
}


def lattice(
    kind: str = "fcc",
    cells=(10, 10, 10),
    density: float = 0.8442,
    temperature: float = 1.44,
    mass: float = 1.0,
    boltzmann: float = 1.0,
    seed: int = 0,
) -> Structure:
    """A cubic lattice filling a periodic box, with Maxwell–Boltzmann velocities.

    ``cells`` (nx, ny, nz) unit cells of edge a, with the basis of ``kind``
    (``"fcc"``: 4 atoms per cell, ``"sc"``: 1), so that the number density
    is ``density`` = atoms per cell / a³; the box is (nx a, ny a, nz a) and
    atom i sits at a (cell + basis). Velocities are drawn from
    N(0, k_B T / m) per component (``numpy.random.default_rng(seed)``), the
    net momentum is removed, and they are scaled so that the kinetic
    temperature 2 K / (k_B (3N − 3)) is exactly ``temperature`` (as LAMMPS's
    ``velocity create`` does). ``boltzmann`` is k_B: 1 in reduced units
    (ε = σ = m = k_B = 1, the default), 1.380649e-23 J/K in SI.

    Returns
    -------
    Structure
        N = nx ny nz · len(basis) atoms, no terms, and ``box``.
    """
    if kind not in LATTICE_BASES:
        raise ValueError(f"kind = {kind!r} must be one of {', '.join(LATTICE_BASES)}")
    cells = np.asarray(cells)
    if cells.shape != (3,) or cells.dtype.kind not in "iu" or np.any(cells < 1):
        raise ValueError(f"cells must be three integers >= 1, got {cells.tolist()}")
    for name, value in (("density", density), ("mass", mass), ("boltzmann", boltzmann)):
        if not value > 0:
            raise ValueError(f"{name} = {value:g} must be > 0")
    if not temperature >= 0:
        raise ValueError(f"temperature = {temperature:g} must be >= 0")
    basis = LATTICE_BASES[kind]
    a = (len(basis) / density) ** (1.0 / 3.0)
    grid = np.stack(np.meshgrid(*(np.arange(c) for c in cells), indexing="ij"), axis=-1).reshape(-1, 1, 3)
    x = (a * (grid + basis[None])).reshape(-1, 3)
    n = len(x)
    rng = np.random.default_rng(seed)
    v = rng.normal(0.0, np.sqrt(boltzmann * temperature / mass), (n, 3))
    v -= v.mean(axis=0)
    if n > 1 and temperature > 0:
        current = mass * np.sum(v * v) / (boltzmann * (3 * n - 3))
        v *= np.sqrt(temperature / current)
    else:
        v[:] = 0.0
    return Structure(x, v, np.full(n, float(mass)), np.zeros(n, dtype=bool), [], {}, box=a * cells.astype(float))


GENERATORS = {"hair": hair, "rope": rope, "cloth": cloth, "orbit": orbit, "lattice": lattice}
