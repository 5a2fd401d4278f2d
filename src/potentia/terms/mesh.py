"""A collider of any closed triangle mesh, through a signed distance field sampled on a grid.

The signed distance φ of the mesh (positive outside, negative inside) is computed once, at
construction, at the nodes of a regular grid, and interpolated trilinearly at evaluation. The
collider is then the one-sided penalty of note §5 with C = φ − thickness per particle::

    U = ks/2 Σ_i min(φ(p_i) − th, 0)²
    f = −ks (φ − th) ∇φ − kd (∇φ·v_rel) ∇φ        while φ − th < 0, else 0

with ∇φ the exact gradient of the interpolant, so that the forces are exactly −∇U and the
Jacobians exactly their derivatives, within each cell of the grid.

The field is built once by :func:`~potentia.terms._sdf.signed_distance_grid` (``terms/_sdf.py``:
exact distances near the surface, fast sweeping elsewhere, the sign by crossing numbers; about
0.5 s for the default grid of a head-sized sphere of 20,480 faces). The penalty's multiplier and
its ∇φ∇φᵀ blocks are those of the plane (``_kernels.penalty_multiplier``, ``penalty_block``), and
a moving mesh is placed by the compiled pose of :mod:`potentia.motion` (``to_body``, ``rotate``,
``surface_velocity``), as every moving collider is.
"""

from __future__ import annotations

import math
import os
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np
from numba import njit, prange

from .. import _validate as check
from ..motion import RigidMotion, arm, rotate, surface_velocity, to_body
from . import _kernels as kern
from ._sdf import BAND_CELLS, signed_distance_grid
from .base import Term
from .parameters import PenaltyCoefficients

if TYPE_CHECKING:
    from ..system import ParticleSystem

#: Default cell size: the diagonal of the mesh's bounding box divided by this.
DEFAULT_RESOLUTION = 64
#: Cells of padding on each side of the bounding box, beyond ceil(thickness / cell_size).
PAD_CELLS = 3
#: The largest grid accepted, in nodes (samples): 64 Mi, 512 MiB of float64.
MAX_SAMPLES = 64 * 2**20

# BAND_CELLS and signed_distance_grid live in _sdf.py, and are importable from here too
__all__ = ["BAND_CELLS", "DEFAULT_RESOLUTION", "MAX_SAMPLES", "PAD_CELLS", "MeshCollider", "signed_distance_grid"]


class MeshCollider(PenaltyCoefficients, Term):
    """Keeps every particle outside a closed triangle mesh (at least ``thickness`` away from it).

    With φ the trilinear interpolant of the mesh's signed distance sampled on a grid (positive
    outside, negative inside) and C = φ(p) − th::

        U = ks/2 Σ_i min(C_i, 0)²
        f = −ks C ∇φ − kd (∇φ·v_rel) ∇φ               while C < 0
        ∂f/∂p = −ks (∇φ ∇φᵀ + C ∇²φ) − kd (∇φ rᵀ + (∇φ·v_rel) ∇²φ),   r = ∇²φ v_rel + ω × ∇φ
        ∂f/∂v = −kd ∇φ ∇φᵀ

    and zero while C >= 0. The damping acts on the normal part of the velocity relative to the
    surface, v_rel = v − v_surface(p), only while the particle penetrates. Inside a cell, the
    trilinear ∇²φ has a zero diagonal and non-zero mixed terms; ``definite=True`` gives the
    negative semi-definite blocks −ks ∇φ∇φᵀ and −kd ∇φ∇φᵀ instead.

    Parameters
    ----------
    mesh : str, Path, or (vertices (V, 3), faces (F, 3) int)
        A closed (watertight) triangle mesh: a file that trimesh reads (OBJ, PLY, STL, ...) or
        its arrays (m). Files are loaded with their duplicate vertices merged.
    stiffness : float
        ks > 0 (N/m).
    damping : float
        kd >= 0 (N s/m).
    thickness : float
        th >= 0 (m): particles are pushed out to the level set φ = th.
    cell_size : float, optional
        Spacing h of the grid (m); default the diagonal of the mesh's bounding box / 64
        (:data:`DEFAULT_RESOLUTION`). The grid covers that box grown on every side by
        ceil(th / h) + 3 cells; it may hold at most 64 Mi nodes (:data:`MAX_SAMPLES`).
    motion : RigidMotion, optional
        A rigid motion of the mesh (:class:`potentia.motion.RigidMotion`), evaluated at the
        system's ``time``: ``motion.at(t) = (R, T, ω, V)`` carries a point p0 of the mesh as
        given to center + T + R (p0 − center). None: the mesh stands still.

    Notes
    -----
    - **Interpolation.** With u = (y − origin)/h, cell i = ⌊u⌋ and t = u − i ∈ [0, 1]³,
      φ(y) = Σ_{a,b,c ∈ {0,1}} w_a(t_x) w_b(t_y) w_c(t_z) φ[i + (a, b, c)], w_0 = 1 − t, w_1 = t.
      φ is continuous, but its gradient's normal component and its Hessian jump across cell
      faces: the derivatives are exact within cells and discontinuous across their faces.
      The field is exact at nodes within 3 cells of the surface, and nearly so elsewhere (see
      the module's docstring); at a smooth surface of radius of curvature ρ the interpolation
      error is about h²/(4ρ).
    - **Outside the grid** no force acts: the grid reaches at least ceil(th / h) + 3 cells
      beyond the mesh's bounding box on every side, where φ − th > 2h > 0, so the force is
      already zero over the last cells before the grid ends.
    - **Motion.** The field is evaluated at the body point y = Rᵀ(p − center − T) + center:
      ∇φ = R ∇φ_body(y), ∇²φ = R ∇²φ_body(y) Rᵀ, and v_surface(p) = V + ω × (p − center − T),
      whence ∂v_rel/∂p = −[ω]× and the term ω × ∇φ of r. The energy then depends on the time,
      and at v = 0 a damped moving collider's force is not −∇U (it damps v_rel = −v_surface):
      ``has_potential`` is then False, and :func:`~potentia.check_derivatives` skips that comparison.

    Examples
    --------
    A particle resting on a box (a 1 m cube) under gravity sinks in by m g / ks:

    >>> import numpy as np
    >>> import potentia as pt
    >>> from potentia.terms.mesh import MeshCollider
    >>> v = np.array([[x, y, z] for x in (0, 1) for y in (0, 1) for z in (0, 1)], dtype=float)
    >>> f = [[0, 1, 3], [0, 3, 2], [4, 6, 7], [4, 7, 5], [0, 4, 5], [0, 5, 1],
    ...      [2, 3, 7], [2, 7, 6], [0, 2, 6], [0, 6, 4], [1, 5, 7], [1, 7, 3]]
    >>> box = MeshCollider((v, f), stiffness=1e3, damping=5.0, cell_size=0.05)
    >>> s = pt.ParticleSystem([[0.53, 0.47, 1.2]], masses=0.01)
    >>> _ = s.add(box), s.add(pt.Gravity((0.0, 0.0, -9.81)))
    >>> pt.Simulator(s, dt=1e-3, integrator="implicit_euler").step(3000)
    >>> print(f"{(1.0 - s.x[0, 2]) * 1e3:.4f} mm deep, m g / ks = {0.01 * 9.81 / 1e3 * 1e3:.4f} mm")
    0.0981 mm deep, m g / ks = 0.0981 mm
    """

    def __init__(
        self,
        mesh,
        stiffness: float,
        damping: float = 0.0,
        thickness: float = 0.0,
        cell_size: float | None = None,
        motion: RigidMotion | None = None,
    ) -> None:
        self.stiffness = check.scalar(stiffness, "MeshCollider: stiffness", positive=True)
        self.damping = check.scalar(damping, "MeshCollider: damping")
        self.thickness = check.scalar(thickness, "MeshCollider: thickness")
        for name in ("damping", "thickness"):
            if getattr(self, name) < 0:
                raise ValueError(f"MeshCollider: {name} = {getattr(self, name):g} must be >= 0")
        if cell_size is not None:
            cell_size = check.scalar(cell_size, "MeshCollider: cell_size", positive=True)
        if motion is not None and not isinstance(motion, RigidMotion):
            raise ValueError(
                f"MeshCollider: motion must be a potentia.RigidMotion or None, got {type(motion).__name__}"
            )
        #: The :class:`~potentia.motion.RigidMotion` carrying the mesh, or None (static).
        self.motion = motion
        self.vertices, self.faces, consistent = _read_mesh(mesh)
        lo, hi = self.vertices.min(axis=0), self.vertices.max(axis=0)
        diagonal = float(np.linalg.norm(hi - lo))
        if not diagonal > 0.0:
            raise ValueError("MeshCollider: the mesh has no extent (all its vertices coincide)")
        h = diagonal / DEFAULT_RESOLUTION if cell_size is None else cell_size
        pad = math.ceil(self.thickness / h) + PAD_CELLS
        counts = np.ceil((hi - lo) / h) + 1.0 + 2.0 * pad  # float: a tiny h must not overflow
        samples = float(np.prod(counts))
        if samples > MAX_SAMPLES:
            suggest = h * (samples / MAX_SAMPLES) ** (1.0 / 3.0) * 1.05
            raise ValueError(
                f"MeshCollider: a grid of cell_size {h:g} would have {' x '.join(f'{c:.0f}' for c in counts)} = "
                f"{samples:.4g} nodes, more than {MAX_SAMPLES:,}; use a larger cell_size (>= {suggest:.3g})"
            )
        self.cell_size = float(h)
        self.shape = tuple(int(c) for c in counts)
        self.origin = lo - pad * h
        values = signed_distance_grid(self.vertices, self.faces, self.origin, h, self.shape, consistent)
        values.flags.writeable = False
        #: φ at the nodes, (nx, ny, nz): node (i, j, k) lies at origin + h (i, j, k).
        self.values = values
        self._system: ParticleSystem | None = None
        self._identity = (np.eye(3), np.zeros(3), np.zeros(3), np.zeros(3), np.zeros(3))

    # -- the term ------------------------------------------------------------------------
    def bind(self, system: ParticleSystem) -> None:
        super().bind(system)
        self._system = system
        self._all = np.arange(system.n)

    @property
    def has_potential(self) -> bool:
        """False for a damped moving mesh: its force at v = 0 damps the surface's own motion, not −∇U."""
        return self.motion is None or self.damping == 0.0

    @property
    def time(self) -> float:
        """The time t (s) at which the term is evaluated: its system's ``time`` (0 before it has one)."""
        return 0.0 if self._system is None else float(self._system.time)

    def pose(self, t: float | None = None) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """(R (3, 3), T (3,), ω (3,), V (3,), center (3,)) of the mesh at time t (default: the system's)."""
        if self.motion is None:
            return self._identity
        t = self.time if t is None else float(t)
        R, T, omega, V = (np.asarray(a, dtype=np.float64) for a in self.motion.at(t))
        center = np.asarray(self.motion.center, dtype=np.float64).reshape(3)
        return (np.ascontiguousarray(R.reshape(3, 3)), T.reshape(3).copy(), omega.reshape(3).copy(),
                V.reshape(3).copy(), center)  # fmt: skip

    def _args(self, t: float | None = None):
        return (self.values, self.origin, self.cell_size, *self.pose(t))

    def _sample(self, points, t, name):
        points = check.vectors(points, f"MeshCollider.{name}: points")
        phi, grad = np.empty(len(points)), np.empty((len(points), 3))
        _sample_points(points, *self._args(t), phi, grad)
        return phi, grad

    def signed_distance(self, points, t: float | None = None) -> np.ndarray:
        """φ at world points (k, 3) at time t (default: the system's), shape (k,); +inf outside the grid."""
        return self._sample(points, t, "signed_distance")[0]

    def gradient(self, points, t: float | None = None) -> np.ndarray:
        """∇φ (world) at world points (k, 3) at time t (default: the system's), shape (k, 3); 0 outside the grid."""
        return self._sample(points, t, "gradient")[1]

    def energy(self, x, v) -> float:
        e = np.empty(len(x))
        _energies(x, *self._args(), self.thickness, self.stiffness, e)
        return float(np.sum(e))

    def add_forces(self, x, v, f) -> None:
        _forces(x, v, *self._args(), self.thickness, self.stiffness, self.damping, f)

    positive_stiffness = True  # parameters: stiffness (> 0) and damping (>= 0), of PenaltyCoefficients

    def _penalty_forces(self, x, v, ks, kd, f) -> None:
        """The forces at the coefficients (ks, kd), added into f (``_forces``, the kernel of :meth:`add_forces`)."""
        _forces(x, v, *self._args(), self.thickness, ks, kd, f)

    def _coefficients_changed(self) -> None:
        """Nothing is derived from the coefficients: the kernels read them."""

    def add_jacobians(self, x, v, jac, definite) -> None:
        K = np.empty((len(x), 3, 3))
        D = np.empty((len(x), 3, 3))
        _blocks(x, v, *self._args(), self.thickness, self.stiffness, self.damping, definite, K, D)
        jac.add_particle_blocks(self._all, dfdx=K, dfdv=D if self.damping else None)

    def __repr__(self) -> str:
        nx, ny, nz = self.shape
        moving = ", moving" if self.motion is not None else ""
        return f"MeshCollider({len(self.faces)} faces, grid {nx} x {ny} x {nz} of {self.cell_size:g} m{moving})"


# -- reading and checking the mesh -----------------------------------------------------------------
def _read_mesh(mesh) -> tuple[np.ndarray, np.ndarray, bool]:
    """(vertices (V, 3) float64, faces (F, 3) int64, consistently oriented?) of a closed mesh, or a ValueError."""
    import trimesh

    if isinstance(mesh, str | os.PathLike):
        path = Path(mesh)
        if not path.exists():
            raise ValueError(f"MeshCollider: mesh file '{path}' does not exist")
        if not path.is_file():
            raise ValueError(f"MeshCollider: mesh '{path}' is not a file")
        try:
            loaded = trimesh.load_mesh(str(path))
        except Exception as exc:  # trimesh's readers raise anything from KeyError to struct.error
            why = " ".join(str(exc).split())  # one line
            raise ValueError(f"MeshCollider: cannot read '{path}' as a mesh: {type(exc).__name__}: {why}") from None
        faces = getattr(loaded, "faces", None)
        if not isinstance(loaded, trimesh.Trimesh) or faces is None or len(faces) == 0:
            raise ValueError(f"MeshCollider: cannot read '{path}' as a mesh: it holds no triangles")
        vertices = check.vectors(loaded.vertices, f"MeshCollider: vertices of '{path}'")
        faces = np.asarray(loaded.faces, dtype=np.int64)
    elif isinstance(mesh, tuple | list) and len(mesh) == 2:
        vertices = check.vectors(mesh[0], "MeshCollider: vertices")
        faces = np.asarray(mesh[1])
        if faces.size == 0:
            raise ValueError("MeshCollider: faces is empty: the mesh needs triangles")
        if faces.dtype.kind not in "iu":
            raise ValueError(f"MeshCollider: faces must be an integer array of shape (F, 3), got dtype {faces.dtype}")
        if faces.ndim != 2 or faces.shape[1] != 3:
            raise ValueError(f"MeshCollider: faces must have shape (F, 3), got {faces.shape}")
        faces = faces.astype(np.int64)
        bad = (faces < 0) | (faces >= len(vertices))
        if bad.any():
            f, a = (int(i) for i in np.argwhere(bad)[0])
            raise ValueError(
                f"MeshCollider: faces[{f}, {a}] = {faces[f, a]} is out of range for {len(vertices)} vertices"
            )
    else:
        raise ValueError(
            f"MeshCollider: mesh must be a file path or a pair (vertices, faces), got {type(mesh).__name__}"
        )
    tm = trimesh.Trimesh(vertices, faces, process=True, validate=False)  # merges duplicate vertices (STL)
    if not tm.is_watertight:
        _, counts = np.unique(tm.edges_sorted, axis=0, return_counts=True)
        raise ValueError(
            f"MeshCollider: the mesh is not closed (watertight): {int(np.sum(counts != 2))} of its {len(counts)} "
            "edges do not join exactly two faces"
        )
    vertices = np.ascontiguousarray(tm.vertices, dtype=np.float64)
    faces = np.ascontiguousarray(tm.faces, dtype=np.int64)
    return vertices, faces, bool(tm.is_winding_consistent)


# -- evaluating the interpolant ------------------------------------------------------------------
@njit(cache=True, inline="always")
def _probe(x, i, grid, origin, h, R, T, center):
    """φ, ∇φ and the mixed second derivatives of the trilinear interpolant, at particle i's body point.

    Returns (on, φ, gx, gy, gz, hxy, hxz, hyz) in the body frame; on = 0.0 outside the grid
    (then the rest is 0). The body point is y = Rᵀ(x_i − center − T) + center (``motion.to_body``,
    as ``RigidMotion.to_body``: the identity pose gives x_i − T exactly).
    """
    y0, y1, y2 = to_body(x[i, 0], x[i, 1], x[i, 2], R, T, center)
    n0, n1, n2 = grid.shape
    u0 = (y0 - origin[0]) / h
    u1 = (y1 - origin[1]) / h
    u2 = (y2 - origin[2]) / h
    if not (0.0 <= u0 <= n0 - 1 and 0.0 <= u1 <= n1 - 1 and 0.0 <= u2 <= n2 - 1):
        return 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0
    a = min(int(u0), n0 - 2)
    b = min(int(u1), n1 - 2)
    c = min(int(u2), n2 - 2)
    tx, ty, tz = u0 - a, u1 - b, u2 - c
    # differences along x of the four x-edges of the cell, and the x-lerps
    e00 = grid[a + 1, b, c] - grid[a, b, c]
    e10 = grid[a + 1, b + 1, c] - grid[a, b + 1, c]
    e01 = grid[a + 1, b, c + 1] - grid[a, b, c + 1]
    e11 = grid[a + 1, b + 1, c + 1] - grid[a, b + 1, c + 1]
    c00 = grid[a, b, c] + tx * e00
    c10 = grid[a, b + 1, c] + tx * e10
    c01 = grid[a, b, c + 1] + tx * e01
    c11 = grid[a, b + 1, c + 1] + tx * e11
    c0 = c00 + ty * (c10 - c00)
    c1 = c01 + ty * (c11 - c01)
    phi = c0 + tz * (c1 - c0)
    sy, sz = 1.0 - ty, 1.0 - tz
    gx = sz * (sy * e00 + ty * e10) + tz * (sy * e01 + ty * e11)
    gy = sz * (c10 - c00) + tz * (c11 - c01)
    gz = c1 - c0
    hxy = sz * (e10 - e00) + tz * (e11 - e01)
    hxz = sy * (e01 - e00) + ty * (e11 - e10)
    hyz = (c11 - c01) - (c10 - c00)
    hh = h * h
    return 1.0, phi, gx / h, gy / h, gz / h, hxy / hh, hxz / hh, hyz / hh


@njit(cache=True, inline="always")
def _relative_velocity(x, v, i, T, omega, V, center):
    """v_i − v_surface(x_i), v_surface = V + ω × (x_i − center − T) (``motion.surface_velocity``)."""
    r0, r1, r2 = arm(x[i, 0], x[i, 1], x[i, 2], T, center)
    s0, s1, s2 = surface_velocity(r0, r1, r2, omega, V)
    return v[i, 0] - s0, v[i, 1] - s1, v[i, 2] - s2


@njit(cache=True, parallel=True)
def _sample_points(x, grid, origin, h, R, T, omega, V, center, phi, grad):
    """φ (k,) and world ∇φ (k, 3) at points x; +inf and 0 outside the grid."""
    for i in prange(x.shape[0]):
        on, p, gx, gy, gz, _, _, _ = _probe(x, i, grid, origin, h, R, T, center)
        g0, g1, g2 = rotate(R, gx, gy, gz)
        phi[i] = p if on else np.inf
        grad[i, 0], grad[i, 1], grad[i, 2] = g0, g1, g2


@njit(cache=True, parallel=True)
def _energies(x, grid, origin, h, R, T, omega, V, center, th, ks, e):
    """e[i] = ks/2 min(φ(x_i) − th, 0)²."""
    for i in prange(x.shape[0]):
        on, p, _, _, _, _, _, _ = _probe(x, i, grid, origin, h, R, T, center)
        C = p - th
        e[i] = 0.5 * ks * C * C if on and C < 0.0 else 0.0


@njit(cache=True, parallel=True)
def _forces(x, v, grid, origin, h, R, T, omega, V, center, th, ks, kd, f):
    """f_i += −λ ∇φ, λ = ks C + kd ∇φ·v_rel (``_kernels.penalty_multiplier``), while C = φ − th < 0."""
    for i in prange(x.shape[0]):
        on, p, gx, gy, gz, _, _, _ = _probe(x, i, grid, origin, h, R, T, center)
        C = p - th
        if not on or C >= 0.0:
            continue
        g0, g1, g2 = rotate(R, gx, gy, gz)  # ∇φ = R ∇φ_body
        w0, w1, w2 = _relative_velocity(x, v, i, T, omega, V, center)
        lam = kern.penalty_multiplier(C, g0, g1, g2, w0, w1, w2, ks, kd)
        f[i, 0] -= lam * g0
        f[i, 1] -= lam * g1
        f[i, 2] -= lam * g2


@njit(cache=True, parallel=True)
def _blocks(x, v, grid, origin, h, R, T, omega, V, center, th, ks, kd, definite, K, D):
    """K[i] = ∂f_i/∂x_i and D[i] = ∂f_i/∂v_i (n, 3, 3); see :class:`MeshCollider` for the formulas.

    D[i] and K[i] serve as scratch for H_body, H_body Rᵀ and H = R H_body Rᵀ (no allocation).
    """
    for i in prange(x.shape[0]):
        on, p, gx, gy, gz, hxy, hxz, hyz = _probe(x, i, grid, origin, h, R, T, center)
        C = p - th
        if not on or C >= 0.0:
            for r in range(3):
                for s in range(3):
                    K[i, r, s] = 0.0
                    D[i, r, s] = 0.0
            continue
        g = rotate(R, gx, gy, gz)  # ∇φ = R ∇φ_body
        if definite:  # −ks ∇φ∇φᵀ and −kd ∇φ∇φᵀ, the plane's blocks
            kern.penalty_block(g[0], g[1], g[2], 1.0, ks, K, i)
            kern.penalty_block(g[0], g[1], g[2], 1.0, kd, D, i)
            continue
        Hb, M, H = D[i], K[i], D[i]
        Hb[0, 0], Hb[1, 1], Hb[2, 2] = 0.0, 0.0, 0.0
        Hb[0, 1], Hb[1, 0], Hb[0, 2], Hb[2, 0], Hb[1, 2], Hb[2, 1] = hxy, hxy, hxz, hxz, hyz, hyz
        for r in range(3):
            for s in range(3):
                M[r, s] = Hb[r, 0] * R[s, 0] + Hb[r, 1] * R[s, 1] + Hb[r, 2] * R[s, 2]
        for r in range(3):
            for s in range(3):
                H[r, s] = R[r, 0] * M[0, s] + R[r, 1] * M[1, s] + R[r, 2] * M[2, s]
        w = _relative_velocity(x, v, i, T, omega, V, center)
        gw = g[0] * w[0] + g[1] * w[1] + g[2] * w[2]
        # r = H w + ω × g
        q0 = H[0, 0] * w[0] + H[0, 1] * w[1] + H[0, 2] * w[2] + (omega[1] * g[2] - omega[2] * g[1])
        q1 = H[1, 0] * w[0] + H[1, 1] * w[1] + H[1, 2] * w[2] + (omega[2] * g[0] - omega[0] * g[2])
        q2 = H[2, 0] * w[0] + H[2, 1] * w[1] + H[2, 2] * w[2] + (omega[0] * g[1] - omega[1] * g[0])
        q = (q0, q1, q2)
        for r in range(3):
            for s in range(3):
                K[i, r, s] = -ks * (g[r] * g[s] + C * H[r, s]) - kd * (g[r] * q[s] + gw * H[r, s])
        kern.penalty_block(g[0], g[1], g[2], 1.0, kd, D, i)  # −kd ∇φ∇φᵀ, written last: D[i] held H
