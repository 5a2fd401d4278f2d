"""MeshCollider: the sampled signed distance of a closed mesh, its exact derivatives, contact and refusals."""

from __future__ import annotations

import numba
import numpy as np
import pytest
import trimesh
from finite_differences import gradient, jacobian, relative_error
from scipy.spatial import cKDTree

import potentia as pt
from potentia.motion import RigidMotion
from potentia.terms.mesh import BAND_CELLS, DEFAULT_RESOLUTION, MAX_SAMPLES, MeshCollider

R_HEAD = 0.1  # a head-sized sphere (m)


def mesh_distance(m: trimesh.Trimesh, points: np.ndarray) -> np.ndarray:
    """Unsigned distance from each point to the mesh: nearest point on every nearby face (trimesh, brute force).

    The nearest face's centroid is within ``reach`` (twice the largest centroid-to-corner distance)
    of the nearest centroid's distance, so only those faces are tried.
    """
    tri = m.triangles
    centroids = tri.mean(axis=1)
    reach = 2.0 * np.linalg.norm(tri - centroids[:, None], axis=2).max()
    tree = cKDTree(centroids)
    nearest, _ = tree.query(points)
    near = tree.query_ball_point(points, nearest + reach)
    point = np.repeat(np.arange(len(points)), [len(n) for n in near])
    face = np.concatenate([np.asarray(n, dtype=np.int64) for n in near])
    d = np.linalg.norm(trimesh.triangles.closest_point(tri[face], points[point]) - points[point], axis=1)
    out = np.full(len(points), np.inf)
    np.minimum.at(out, point, d)
    return out


def convex_inside(m: trimesh.Trimesh, points: np.ndarray) -> np.ndarray:
    """Points strictly inside a convex mesh: behind every face's plane."""
    side = np.einsum("fk,pfk->pf", m.face_normals, points[:, None, :] - m.triangles[None, :, 0])
    return side.max(axis=1) < 0.0


def cell_interior(c: MeshCollider, points: np.ndarray, margin: float = 0.2) -> np.ndarray:
    """Move body-frame points into the interior of their cells (fractions in [margin, 1 − margin])."""
    u = (points - c.origin) / c.cell_size
    i = np.floor(u)
    return c.origin + c.cell_size * (i + np.clip(u - i, margin, 1.0 - margin))


def unit_box(extent=1.0):
    """A cube [0, extent]³ as (vertices, faces), outward-oriented."""
    b = trimesh.creation.box(extents=(extent, extent, extent))
    return b.vertices + 0.5 * extent, b.faces


@pytest.fixture(scope="module")
def head():
    m = trimesh.creation.icosphere(subdivisions=5, radius=R_HEAD)
    return m, MeshCollider((m.vertices, m.faces), stiffness=1e3)


# -- the field -----------------------------------------------------------------------------------
def test_the_default_grid_is_a_64th_of_the_diagonal_padded_by_three_cells(head):
    m, c = head
    diagonal = np.linalg.norm(m.bounds[1] - m.bounds[0])
    assert c.cell_size == pytest.approx(diagonal / DEFAULT_RESOLUTION, rel=1e-15)
    assert np.allclose(c.origin, m.bounds[0] - 3 * c.cell_size)
    far_corner = c.origin + c.cell_size * (np.array(c.shape) - 1)
    assert np.all(far_corner >= m.bounds[1] + 3 * c.cell_size - 1e-12)
    assert c.values.shape == c.shape and not c.values.flags.writeable


def test_the_nodes_near_the_surface_hold_the_exact_distance_to_the_mesh_and_every_sign_is_right(head):
    m, c = head
    h = c.cell_size
    rng = np.random.default_rng(0)
    nodes = np.argwhere(np.abs(c.values) <= BAND_CELLS * h)
    pick = nodes[rng.choice(len(nodes), 1500, replace=False)]
    p = c.origin + h * pick
    assert np.abs(np.abs(c.values[tuple(pick.T)]) - mesh_distance(m, p)).max() <= 1e-12 * h
    # the sign of every node: the sphere's where the facets are far, the convex mesh's faces' near them
    g = [c.origin[a] + h * np.arange(c.shape[a]) for a in range(3)]
    r = np.linalg.norm(np.stack(np.meshgrid(*g, indexing="ij"), axis=-1), axis=-1)
    near = np.abs(r - R_HEAD) <= 0.01 * h  # the facets are within 0.3 % of a cell of the sphere
    assert np.array_equal((c.values < 0)[~near], (r < R_HEAD)[~near])
    close = np.argwhere(near)
    phi = c.values[tuple(close.T)]
    clear = np.abs(phi) > 1e-9 * h
    assert np.array_equal((phi < 0)[clear], convex_inside(m, c.origin + h * close)[clear])


def test_far_nodes_are_within_a_tenth_of_a_cell_of_the_distance(head):
    m, c = head
    h = c.cell_size
    nodes = np.argwhere(np.abs(c.values) > BAND_CELLS * h)
    pick = nodes[np.random.default_rng(1).choice(len(nodes), 800, replace=False)]
    d = mesh_distance(m, c.origin + h * pick)
    error = np.abs(c.values[tuple(pick.T)]) - d
    assert error.min() >= -1e-12 * h  # the distance to some triangle: never below the true distance
    assert error.max() <= 0.1 * h


def test_the_interpolant_is_within_2_percent_of_a_cell_of_the_mesh_distance_in_the_band(head):
    """Random points with |φ| < 2 cells: measured 1.6 % of h (4000 points), against the mesh's own distance."""
    m, c = head
    h = c.cell_size
    rng = np.random.default_rng(2)
    dirs = rng.normal(size=(4000, 3))
    dirs /= np.linalg.norm(dirs, axis=1)[:, None]
    r = R_HEAD + rng.uniform(-2 * h, 2 * h, len(dirs))
    p = dirs * r[:, None]
    d = mesh_distance(m, p)
    inside = convex_inside(m, p)
    reference = np.where(inside, -d, d)
    phi = c.signed_distance(p)
    assert np.abs(phi - reference).max() <= 0.02 * h


def test_a_finely_faceted_sphere_is_within_2_percent_of_a_cell_of_the_analytic_distance():
    """Icosphere of 6 subdivisions (its faces within 0.13 % of a cell of the sphere): |φ − (|p| − R)| <= 2 % of h (1.6 %)."""
    m = trimesh.creation.icosphere(subdivisions=6, radius=R_HEAD)
    c = MeshCollider((m.vertices, m.faces), stiffness=1.0)
    h = c.cell_size
    assert R_HEAD - np.linalg.norm(m.triangles.mean(axis=1), axis=1).min() <= 0.01 * h  # the faceting
    rng = np.random.default_rng(3)
    p = rng.uniform(-R_HEAD - 2 * h, R_HEAD + 2 * h, (200_000, 3))
    exact = np.linalg.norm(p, axis=1) - R_HEAD
    band = np.abs(exact) < 2 * h
    assert band.sum() > 10_000
    assert np.abs(c.signed_distance(p[band]) - exact[band]).max() <= 0.02 * h


def test_a_box_on_the_grid_lines_is_signed_right_at_every_node():
    """Vertices, edges and faces of the box lie on grid nodes and lines: the crossing counts must not double."""
    v, f = unit_box()
    c = MeshCollider((v, f), stiffness=1.0, cell_size=0.125)
    assert np.allclose(c.origin, -0.375)
    g = c.origin[0] + c.cell_size * np.arange(c.shape[0])
    X, Y, Z = np.meshgrid(g, g, g, indexing="ij")
    q = np.stack([X, Y, Z], axis=-1) - 0.5
    outside = np.linalg.norm(np.maximum(np.abs(q) - 0.5, 0.0), axis=-1)
    inside = np.minimum(np.max(np.abs(q) - 0.5, axis=-1), 0.0)
    assert np.abs(c.values - (outside + inside)).max() <= 1e-12


def test_the_field_is_the_same_whatever_the_orientation_of_the_faces(head):
    m, c = head
    inverted = MeshCollider((m.vertices, m.faces[:, ::-1]), stiffness=1.0)  # winding number -1 inside
    mixed = m.faces.copy()
    mixed[::3] = mixed[::3, ::-1]  # inconsistent: the crossing parity decides
    assert not trimesh.Trimesh(m.vertices, mixed).is_winding_consistent
    for other in (inverted, MeshCollider((m.vertices, mixed), stiffness=1.0)):
        band = np.abs(c.values) <= BAND_CELLS * c.cell_size
        assert np.abs(other.values - c.values)[band].max() <= 1e-12 * c.cell_size  # the same up to rounding
        assert np.abs(other.values - c.values).max() <= 0.1 * c.cell_size  # far: nearly nearest triangles
        assert np.array_equal(np.sign(other.values), np.sign(c.values))


def test_a_hollow_shell_is_inside_only_between_its_walls():
    """An outer sphere and an inward-facing inner one: the cavity is outside (winding number 0)."""
    outer = trimesh.creation.icosphere(subdivisions=4, radius=R_HEAD)
    inner = trimesh.creation.icosphere(subdivisions=4, radius=0.5 * R_HEAD)
    v = np.concatenate([outer.vertices, inner.vertices])
    f = np.concatenate([outer.faces, inner.faces[:, ::-1] + len(outer.vertices)])
    c = MeshCollider((v, f), stiffness=1.0)
    dirs = np.random.default_rng(9).normal(size=(200, 3))
    dirs /= np.linalg.norm(dirs, axis=1)[:, None]
    r = np.repeat([0.03, 0.062, 0.085, 0.108], 50)  # the cavity, between the walls (off their mid-surface), outside
    exact = np.where(r < 0.075, np.abs(r - 0.05), np.abs(r - R_HEAD)) * np.where((r > 0.05) & (r < R_HEAD), -1, 1)
    assert np.abs(c.signed_distance(dirs * r[:, None]) - exact).max() <= 0.05 * c.cell_size


def test_the_field_does_not_depend_on_the_number_of_threads():
    m = trimesh.creation.icosphere(subdivisions=3, radius=R_HEAD)
    threads = numba.get_num_threads()
    try:
        numba.set_num_threads(1)
        one = MeshCollider((m.vertices, m.faces), stiffness=1.0).values
    finally:
        numba.set_num_threads(threads)
    assert np.array_equal(one, MeshCollider((m.vertices, m.faces), stiffness=1.0).values)


def test_thickness_pads_the_grid_and_moves_the_contact_out(head):
    m, _ = head
    c = MeshCollider((m.vertices, m.faces), stiffness=1e3, thickness=0.05, cell_size=0.01)
    assert np.all(c.origin <= m.bounds[0] - 0.05 - 3 * 0.01 + 1e-12)
    s = pt.ParticleSystem([[0.0, 0.0, R_HEAD + 0.04], [0.0, 0.0, R_HEAD + 0.06]])
    s.add(c)
    f = s.forces()
    assert f[0, 2] > 0.0 and np.all(f[1] == 0.0)


def test_no_force_outside_the_grid(head):
    m, c = head
    s = pt.ParticleSystem([[1.0, 0.0, 0.0], [0.0, 0.0, 3.0]])
    s.add(MeshCollider((m.vertices, m.faces), stiffness=1e3, damping=1.0))
    assert s.potential_energy() == 0.0
    assert np.all(s.forces() == 0.0)
    K, D = s.jacobians()
    assert np.all(K.toarray() == 0.0) and np.all(D.toarray() == 0.0)
    assert np.all(np.isinf(c.signed_distance([[1.0, 0.0, 0.0]])))


# -- forces and derivatives ----------------------------------------------------------------------
def penetrating(c: MeshCollider, n: int, rng, depth=(0.1, 1.5)) -> np.ndarray:
    """n points a random fraction of a few cells inside the surface of the head, in cell interiors."""
    dirs = rng.normal(size=(n, 3))
    dirs /= np.linalg.norm(dirs, axis=1)[:, None]
    r = R_HEAD - c.cell_size * rng.uniform(*depth, n)
    return cell_interior(c, dirs * r[:, None])


def test_check_derivatives_passes_for_a_static_mesh(head):
    m, _ = head
    rng = np.random.default_rng(4)
    c = MeshCollider((m.vertices, m.faces), stiffness=2e3, damping=3.0, thickness=0.002)
    x = np.concatenate([penetrating(c, 24, rng), cell_interior(c, rng.uniform(-0.2, 0.2, (6, 3)))])
    s = pt.ParticleSystem(x, velocities=rng.normal(size=x.shape))
    s.add(c)
    assert (c.signed_distance(x) < c.thickness).sum() >= 24
    assert c.has_potential
    report = pt.check_derivatives(s)
    assert report.ok, str(report)


def test_forces_are_minus_the_gradient_of_the_energy_and_the_jacobians_their_derivatives(head):
    """Independent central differences (tests/finite_differences.py), per particle, with damping."""
    m, _ = head
    rng = np.random.default_rng(5)
    c = MeshCollider((m.vertices, m.faces), stiffness=1e3, damping=2.0)
    x = penetrating(c, 6, rng)
    v = rng.normal(size=x.shape)
    s = pt.ParticleSystem(x, v)
    s.add(c)
    h = 1e-3 * c.cell_size
    grad = gradient(lambda y: s.potential_energy(y, v), x, h)
    assert relative_error(s.forces(x, np.zeros_like(v)), -grad) <= 1e-8
    K, D = s.jacobians(x, v)
    assert relative_error(K.toarray(), jacobian(lambda y: s.forces(y, v), x, h)) <= 1e-7
    assert relative_error(D.toarray(), jacobian(lambda w: s.forces(x, w), v, 1e-3)) <= 1e-9
    # the exact blocks hold the Hessian of the trilinear interpolant: they are not −ks ∇φ∇φᵀ alone
    Kd, Dd = s.jacobians(x, v, definite=True)
    assert relative_error(K.toarray(), Kd.toarray()) > 1e-3
    assert np.allclose(Dd.toarray(), D.toarray())


def test_definite_blocks_are_minus_ks_and_minus_kd_times_the_normal_outer_product(head):
    m, _ = head
    rng = np.random.default_rng(6)
    c = MeshCollider((m.vertices, m.faces), stiffness=1e3, damping=2.0)
    x = penetrating(c, 5, rng)
    s = pt.ParticleSystem(x, rng.normal(size=x.shape))
    s.add(c)
    K, D = s.jacobians(definite=True)
    g = c.gradient(x)
    for i in range(len(x)):
        block = K.toarray()[3 * i : 3 * i + 3, 3 * i : 3 * i + 3]
        assert np.allclose(block, -1e3 * np.outer(g[i], g[i]), rtol=1e-14, atol=0)
        assert np.allclose(D.toarray()[3 * i : 3 * i + 3, 3 * i : 3 * i + 3], -2.0 * np.outer(g[i], g[i]), rtol=1e-14)
        assert np.linalg.eigvalsh(block).max() <= 1e-12
    assert np.allclose(np.linalg.norm(g, axis=1), 1.0, atol=0.05)  # a distance: |∇φ| ≈ 1


def spinning(center=(0.01, -0.02, 0.0)):
    """About z at 2 rad/s, translating along (0.1, 0.05, 0.2) m/s, over 0 to 4 s (constant rates from 1 to 3 s)."""
    times = np.arange(5.0)
    return RigidMotion(
        times,
        translations=np.outer(times, [0.1, 0.05, 0.2]),
        rotations=np.outer(2.0 * times, [0.0, 0.0, 1.0]),
        center=center,
    )


def moving_system(head, damping, t=1.7, seed=7):
    m, _ = head
    rng = np.random.default_rng(seed)
    motion = spinning()
    c = MeshCollider((m.vertices, m.faces), stiffness=1e3, damping=damping, motion=motion)
    body = penetrating(c, 20, rng)
    x, _ = motion.apply(body, t)
    s = pt.ParticleSystem(x, velocities=rng.normal(size=x.shape))
    s.time = t
    s.add(c)
    return s, c, motion, body


def test_a_moving_mesh_is_sampled_in_its_body_frame(head):
    s, c, motion, body = moving_system(head, damping=0.0)
    _, static = head
    assert np.allclose(c.signed_distance(s.x), static.signed_distance(body), rtol=0, atol=1e-12)
    R = motion.at(s.time)[0]
    assert np.allclose(c.gradient(s.x), static.gradient(body) @ R.T, rtol=0, atol=1e-9)


def test_check_derivatives_passes_for_a_moving_mesh(head):
    s, c, _, _ = moving_system(head, damping=0.0)
    assert (c.signed_distance(s.x) < 0).all()
    report = pt.check_derivatives(s)
    assert report.ok, str(report)


def test_a_damped_moving_mesh_damps_only_the_velocity_relative_to_its_surface(head):
    """With damping the force at v = v_surface is −∇U; the Jacobians, with ∂v_surface/∂p = [ω]×, are exact."""
    s, c, motion, body = moving_system(head, damping=4.0, seed=8)
    x = s.x.copy()
    _, v_surface = motion.apply(body, s.time)
    h = 1e-3 * c.cell_size
    grad = gradient(lambda y: s.potential_energy(y, v_surface), x, h)
    assert relative_error(s.forces(x, v_surface), -grad) <= 1e-8
    assert np.abs(s.forces(x, np.zeros_like(x)) + grad).max() > 0.1  # at rest, the surface's motion is damped
    v = s.v.copy()
    K, D = s.jacobians(x, v)
    assert relative_error(K.toarray(), jacobian(lambda y: s.forces(y, v), x, h)) <= 1e-7
    assert relative_error(D.toarray(), jacobian(lambda w: s.forces(x, w), v, 1e-3)) <= 1e-9
    Kd, _ = s.jacobians(x, v, definite=True)
    for i in range(len(x)):
        block = Kd.toarray()[3 * i : 3 * i + 3, 3 * i : 3 * i + 3]
        assert np.array_equal(block, block.T) and np.linalg.eigvalsh(block).max() <= 1e-12
    assert not c.has_potential  # its force at v = 0 is not −∇U: check_derivatives compares the Jacobians only
    report = pt.check_derivatives(s)
    assert report.ok and np.isnan(report.rows[0].force), str(report)


def test_the_moving_mesh_follows_the_system_time(head):
    s, c, _, _ = moving_system(head, damping=0.0)
    e = s.potential_energy()
    s.time += 0.3
    assert s.potential_energy() != e


# -- contact -------------------------------------------------------------------------------------
@pytest.mark.parametrize("thickness", [0.0, 0.002])
def test_a_particle_dropped_on_a_box_rests_at_the_penetration_m_g_over_ks(thickness):
    v, f = unit_box()
    mass, ks, g = 0.01, 1e3, 9.81
    s = pt.ParticleSystem([[0.43, 0.61, 1.1]], masses=mass)
    s.add(MeshCollider((v, f), stiffness=ks, damping=3.0, thickness=thickness, cell_size=0.05))
    s.add(pt.Gravity((0.0, 0.0, -g)))
    pt.Simulator(s, dt=1e-3, integrator="implicit_euler").step(2000)
    depth = 1.0 + thickness - s.x[0, 2]
    assert depth == pytest.approx(mass * g / ks, rel=1e-6)
    assert abs(s.v[0, 2]) < 1e-6
    if thickness > mass * g / ks:
        assert s.x[0, 2] > 1.0  # held outside the mesh


def test_a_particle_rides_a_rising_box():
    """A box lifted at a constant rate carries a resting particle up with it (damped to the surface's velocity)."""
    v, f = unit_box()
    lift = RigidMotion([0.0, 1.0, 2.0, 3.0], translations=[[0, 0, 0], [0, 0, 0.1], [0, 0, 0.2], [0, 0, 0.3]])
    s = pt.ParticleSystem([[0.5, 0.5, 1.0]], masses=0.01)
    s.add(MeshCollider((v, f), stiffness=1e3, damping=2.0, cell_size=0.05, motion=lift))
    s.add(pt.Gravity((0.0, 0.0, -9.81)))
    sim = pt.Simulator(s, dt=1e-3, integrator="implicit_euler")
    sim.step(1500)
    _, T, _, V = lift.at(s.time)
    assert 1.0 + T[2] - s.x[0, 2] == pytest.approx(0.01 * 9.81 / 1e3, rel=0.05)  # m (g + a) / ks, a small here
    assert V[2] > 0.08 and abs(s.v[0, 2] - V[2]) < 1e-3


# -- files ---------------------------------------------------------------------------------------
@pytest.mark.parametrize("suffix", ["obj", "stl", "ply"])
def test_a_mesh_file_gives_the_same_field_as_its_arrays(tmp_path, suffix):
    m = trimesh.creation.icosphere(subdivisions=3, radius=R_HEAD)
    path = tmp_path / f"head.{suffix}"
    m.export(path)
    from_file = MeshCollider(path, stiffness=1.0)
    loaded = trimesh.load(path, force="mesh")
    assert np.array_equal(from_file.values, MeshCollider((loaded.vertices, loaded.faces), stiffness=1.0).values)
    assert np.array_equal(from_file.values, MeshCollider(str(path), stiffness=1.0).values)
    from_arrays = MeshCollider((m.vertices, m.faces), stiffness=1.0)  # the file rounds the vertices (STL: float32)
    assert from_file.shape == from_arrays.shape
    assert np.abs(from_file.values - from_arrays.values).max() <= 1e-4 * from_arrays.cell_size


# -- refusals ------------------------------------------------------------------------------------
def _box_with(**change):
    v, f = unit_box()
    return change.get("v", v), change.get("f", f)


def _refused(make, match):
    with pytest.raises(ValueError, match=match) as err:
        make()
    assert "\n" not in str(err.value)


@pytest.mark.parametrize(
    "kwargs, match",
    [
        ({"stiffness": 0.0}, r"stiffness = 0 must be > 0"),
        ({"stiffness": -1.0}, r"stiffness = -1 must be > 0"),
        ({"damping": -0.1}, r"damping = -0.1 must be >= 0"),
        ({"thickness": -0.1}, r"thickness = -0.1 must be >= 0"),
        ({"cell_size": 0.0}, r"cell_size = 0 must be > 0"),
        ({"cell_size": -0.5}, r"cell_size = -0.5 must be > 0"),
        ({"stiffness": np.inf}, r"stiffness = inf is not finite"),
        ({"motion": "spin"}, r"motion must be a potentia.RigidMotion or None, got str"),
    ],
)
def test_refuses_bad_parameters(kwargs, match):
    args = {"stiffness": 1.0} | kwargs
    _refused(lambda: MeshCollider(_box_with(), **args), match)


def test_refuses_an_open_mesh():
    v, f = unit_box()
    _refused(lambda: MeshCollider((v, f[:-1]), 1.0), r"not closed \(watertight\): 3 of its 18 edges")


def test_refuses_bad_arrays():
    v, f = unit_box()
    bad_v = v.copy()
    bad_v[3, 1] = np.nan
    _refused(lambda: MeshCollider((bad_v, f), 1.0), r"vertices\[\[3, 1\]\] = nan is not finite")
    bad_f = f.copy()
    bad_f[5, 2] = 8
    _refused(lambda: MeshCollider((v, bad_f), 1.0), r"faces\[5, 2\] = 8 is out of range for 8 vertices")
    bad_f[5, 2] = -1
    _refused(lambda: MeshCollider((v, bad_f), 1.0), r"faces\[5, 2\] = -1 is out of range")
    _refused(lambda: MeshCollider((v, f[:, :2]), 1.0), r"faces must have shape \(F, 3\), got \(12, 2\)")
    _refused(lambda: MeshCollider((v, f.astype(float)), 1.0), r"faces must be an integer array")
    _refused(lambda: MeshCollider((v, np.zeros((0, 3), int)), 1.0), r"faces is empty")
    _refused(
        lambda: MeshCollider(np.asarray(v), 1.0), r"mesh must be a file path or a pair \(vertices, faces\), got ndarray"
    )


def test_refuses_missing_and_unreadable_files(tmp_path):
    _refused(lambda: MeshCollider(tmp_path / "nope.obj", 1.0), r"mesh file '.*nope.obj' does not exist")
    _refused(lambda: MeshCollider(tmp_path, 1.0), r"is not a file")
    (tmp_path / "junk.obj").write_text("this is not a mesh\n")
    _refused(lambda: MeshCollider(tmp_path / "junk.obj", 1.0), r"cannot read '.*junk.obj' as a mesh")
    (tmp_path / "junk.stl").write_bytes(b"\x00\x01garbage" * 10)
    _refused(lambda: MeshCollider(tmp_path / "junk.stl", 1.0), r"cannot read '.*junk.stl' as a mesh")
    (tmp_path / "mesh.xyz123").write_text("1 2 3\n")
    _refused(lambda: MeshCollider(tmp_path / "mesh.xyz123", 1.0), r"cannot read '.*mesh.xyz123' as a mesh")


def test_refuses_a_grid_too_large_and_says_what_cell_size_would_do():
    with pytest.raises(ValueError, match=r"would have 1007 x 1007 x 1007 = 1\.021e\+09 nodes, more than") as err:
        MeshCollider(_box_with(), 1.0, cell_size=1e-3)
    message = str(err.value)
    assert "\n" not in message and f"{MAX_SAMPLES:,}" in message
    suggested = float(message.rsplit(">= ", 1)[1].rstrip(")"))
    assert (np.ceil(1.0 / suggested) + 7) ** 3 <= MAX_SAMPLES  # a unit box, 3 cells of padding each side
