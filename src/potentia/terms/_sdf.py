"""The signed distance of a closed triangle mesh, sampled at the nodes of a regular grid (compiled).

:class:`~potentia.terms.mesh.MeshCollider` builds its field here once, at construction, and interpolates it at
every evaluation. The signed distance φ is positive outside the mesh and negative inside.

**Building the field.** The signed distance is computed in compiled code, not by
trimesh's proximity queries (``trimesh.proximity.signed_distance`` and ``Trimesh.contains``
need ``rtree`` and take 0.4 ms and 1 ms a point on two cores: 20 minutes for a grid of 10⁶
nodes); trimesh reads the files and checks that the mesh is closed. Building takes about
0.5 s for the default grid of a head-sized sphere of 20,480 faces (85,184 nodes), 2 to 5 s for
10⁶ nodes.

1. Exact distances within ``BAND_CELLS`` cells of the surface: every triangle visits the nodes
   of its bounding box grown by that band and keeps, at each node, the nearest triangle and
   the squared distance to it.
2. Everywhere else, the nearest triangle is propagated (fast sweeping): eight Gauss–Seidel
   sweeps through the grid, one per octant order (±x, ±y, ±z); each node tries the nearest
   triangles of its 7 already-visited neighbours and keeps the closest. Far from the surface
   the value is the exact distance to a nearly nearest triangle: an upper bound, measured
   within 0.02 cells of the distance for a sphere.
3. The sign, by crossing numbers: along each grid line parallel to an axis the line's
   crossings with the triangles are counted (signed by the triangle's orientation, so the
   winding number; or by parity where the mesh's faces are not consistently oriented), and a
   node is inside when its count is non-zero. Lines through an edge or a vertex are decided by
   simulation of simplicity (the line is moved by (ε, ε²)), the same way for the two faces of
   every edge, so no crossing is counted twice or missed. The three axes vote, node by node.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit, prange

#: Distances are exact (to the nearest triangle) at nodes within this many cells of the surface.
BAND_CELLS = 3
#: Rounds of the eight octant sweeps that propagate the nearest triangle.
SWEEP_ROUNDS = 1


def signed_distance_grid(vertices, faces, origin, h: float, shape, consistent: bool = True) -> np.ndarray:
    """Signed distance (positive outside) of a closed mesh at the nodes origin + h (i, j, k) of a grid.

    Parameters
    ----------
    vertices : (V, 3) float array; faces : (F, 3) int array, a closed mesh.
    origin : (3,) array, the node (0, 0, 0); h : float, the spacing; shape : (nx, ny, nz) nodes.
    consistent : bool
        Whether the faces are consistently oriented: inside is then a non-zero winding number,
        otherwise an odd crossing number.

    Returns
    -------
    (nx, ny, nz) float64 array. Exact within :data:`BAND_CELLS` cells of the surface; see the
    module's docstring for the method.
    """
    V = np.ascontiguousarray(vertices, dtype=np.float64)
    F = np.ascontiguousarray(faces, dtype=np.int64)
    o = np.ascontiguousarray(origin, dtype=np.float64)
    dist2 = np.full(tuple(shape), np.inf)
    nearest = np.full(tuple(shape), -1, dtype=np.int64)
    _band(V, F, o, float(h), float(BAND_CELLS) * h, dist2, nearest)
    for _ in range(SWEEP_ROUNDS):
        for sx in (1, -1):
            for sy in (1, -1):
                for sz in (1, -1):
                    _sweep(V, F, o, float(h), dist2, nearest, sx, sy, sz)
    votes = np.zeros(tuple(shape), dtype=np.int64)
    for axis in range(3):
        perm = [(axis + 1) % 3, (axis + 2) % 3, axis]  # a cyclic (orientation-keeping) relabelling: w = axis
        counts = np.zeros((shape[perm[0]], shape[perm[1]], shape[perm[2]] + 1), dtype=np.int64)
        _crossings(np.ascontiguousarray(V[:, perm]), F, o[perm].copy(), float(h), consistent, counts)
        inside = (counts[:, :, :-1] != 0) if consistent else (counts[:, :, :-1] % 2 != 0)
        votes += np.moveaxis(inside, (0, 1, 2), perm)  # back to (x, y, z)
    phi = np.sqrt(dist2)
    phi[votes >= 2] *= -1.0
    return phi


@njit(cache=True, inline="always")
def _segment_sq(px, py, pz, ax, ay, az, bx, by, bz):
    """|p − q|² for q the point of segment [a, b] nearest p."""
    ex, ey, ez = bx - ax, by - ay, bz - az
    dx, dy, dz = px - ax, py - ay, pz - az
    ee = ex * ex + ey * ey + ez * ez
    s = 0.0
    if ee > 0.0:
        s = min(1.0, max(0.0, (dx * ex + dy * ey + dz * ez) / ee))
    dx -= s * ex
    dy -= s * ey
    dz -= s * ez
    return dx * dx + dy * dy + dz * dz


@njit(cache=True, inline="always")
def _triangle_sq(V, F, f, px, py, pz):
    """Squared distance from p to triangle f of the mesh (V, F).

    When the projection of p on the triangle's plane lies in the triangle (the three signed
    areas ((b − a) × (p − a))·n and its cyclic shifts are >= 0), it is ((p − a)·n)² / |n|²;
    otherwise the nearest point is on the boundary, the nearest of the three edges.
    """
    a, b, c = F[f, 0], F[f, 1], F[f, 2]
    ax, ay, az = V[a, 0], V[a, 1], V[a, 2]
    bx, by, bz = V[b, 0], V[b, 1], V[b, 2]
    cx, cy, cz = V[c, 0], V[c, 1], V[c, 2]
    abx, aby, abz = bx - ax, by - ay, bz - az
    acx, acy, acz = cx - ax, cy - ay, cz - az
    nx = aby * acz - abz * acy
    ny = abz * acx - abx * acz
    nz = abx * acy - aby * acx
    nn = nx * nx + ny * ny + nz * nz
    if nn > 0.0:
        inside = True
        for q in range(3):
            if q == 0:
                ux, uy, uz, wx, wy, wz = abx, aby, abz, px - ax, py - ay, pz - az
            elif q == 1:
                ux, uy, uz, wx, wy, wz = cx - bx, cy - by, cz - bz, px - bx, py - by, pz - bz
            else:
                ux, uy, uz, wx, wy, wz = ax - cx, ay - cy, az - cz, px - cx, py - cy, pz - cz
            s = (uy * wz - uz * wy) * nx + (uz * wx - ux * wz) * ny + (ux * wy - uy * wx) * nz
            if s < 0.0:
                inside = False
                break
        if inside:
            d = (px - ax) * nx + (py - ay) * ny + (pz - az) * nz
            return d * d / nn
    d1 = _segment_sq(px, py, pz, ax, ay, az, bx, by, bz)
    d2 = _segment_sq(px, py, pz, bx, by, bz, cx, cy, cz)
    d3 = _segment_sq(px, py, pz, cx, cy, cz, ax, ay, az)
    return min(d1, min(d2, d3))


@njit(cache=True, parallel=True)
def _band(V, F, origin, h, band, dist2, nearest):
    """Exact squared distances and nearest triangles at the nodes within ``band`` of each triangle's box.

    Parallel over x-planes of nodes: each thread visits every triangle whose grown box meets its
    plane, in triangle order, so the result does not depend on the threads (ties keep the first).
    """
    n0, n1, n2 = dist2.shape
    m = F.shape[0]
    lo = np.empty((m, 3), dtype=np.int64)
    hi = np.empty((m, 3), dtype=np.int64)
    dims = (n0, n1, n2)
    for f in range(m):
        for d in range(3):
            vmin = min(V[F[f, 0], d], min(V[F[f, 1], d], V[F[f, 2], d]))
            vmax = max(V[F[f, 0], d], max(V[F[f, 1], d], V[F[f, 2], d]))
            lo[f, d] = max(0, int(math.ceil((vmin - band - origin[d]) / h)))
            hi[f, d] = min(dims[d] - 1, int(math.floor((vmax + band - origin[d]) / h)))
    for i in prange(n0):
        px = origin[0] + i * h
        for f in range(m):
            if i < lo[f, 0] or i > hi[f, 0]:
                continue
            for j in range(lo[f, 1], hi[f, 1] + 1):
                py = origin[1] + j * h
                for k in range(lo[f, 2], hi[f, 2] + 1):
                    d2 = _triangle_sq(V, F, f, px, py, origin[2] + k * h)
                    if d2 < dist2[i, j, k]:
                        dist2[i, j, k] = d2
                        nearest[i, j, k] = f


@njit(cache=True)
def _sweep(V, F, origin, h, dist2, nearest, sx, sy, sz):
    """One Gauss–Seidel sweep in the octant direction (sx, sy, sz) ∈ {±1}³.

    Each node, in that order, tries the nearest triangles of its 7 neighbours on the upwind side
    (those already visited) and keeps the closest. Serial: the order is the propagation.
    """
    n0, n1, n2 = dist2.shape
    for a in range(n0):
        i = a if sx > 0 else n0 - 1 - a
        for b in range(n1):
            j = b if sy > 0 else n1 - 1 - b
            for c in range(n2):
                k = c if sz > 0 else n2 - 1 - c
                px, py, pz = origin[0] + i * h, origin[1] + j * h, origin[2] + k * h
                for di in range(2):
                    ii = i - di * sx
                    if ii < 0 or ii >= n0:
                        continue
                    for dj in range(2):
                        jj = j - dj * sy
                        if jj < 0 or jj >= n1:
                            continue
                        for dk in range(2):
                            kk = k - dk * sz
                            if kk < 0 or kk >= n2 or di + dj + dk == 0:
                                continue
                            t = nearest[ii, jj, kk]
                            if t < 0 or t == nearest[i, j, k]:
                                continue
                            d2 = _triangle_sq(V, F, t, px, py, pz)
                            if d2 < dist2[i, j, k]:
                                dist2[i, j, k] = d2
                                nearest[i, j, k] = t


@njit(cache=True, inline="always")
def _edge_side(p1x, p1y, p2x, p2y, qx, qy):
    """Sign of orient(p1, p2, q) = (p1 − q) × (p2 − q), at q + (ε, ε²) when it is zero at q.

    orient is linear in q with gradient (p1y − p2y, p2x − p1x), so at zero the sign is that of
    p1y − p2y, or of p2x − p1x when that is zero; both flip exactly with the edge's direction.
    """
    e = (p1x - qx) * (p2y - qy) - (p1y - qy) * (p2x - qx)
    if e > 0.0:
        return 1
    if e < 0.0:
        return -1
    if p1y != p2y:
        return 1 if p1y > p2y else -1
    if p2x != p1x:
        return 1 if p2x > p1x else -1
    return 0


@njit(cache=True, parallel=True)
def _crossings(V, F, origin, h, signed, counts):
    """Crossing numbers of the grid lines parallel to w (the third coordinate) with the mesh.

    ``counts`` (nu, nv, nw + 1) int, zeroed, receives for every node the number of crossings
    above it (w larger), each signed by the orientation of its triangle's projection (the
    winding number) when ``signed``, else counted 1. A triangle whose projection contains the
    line's foot q (its three edge sides, :func:`_edge_side`, equal its own orientation) is
    crossed at the w of its plane over q. Parallel over the u index of the lines.
    """
    nu, nv = counts.shape[0], counts.shape[1]
    nw = counts.shape[2] - 1
    m = F.shape[0]
    for i in prange(nu):
        qx = origin[0] + i * h
        for f in range(m):
            a, b, c = F[f, 0], F[f, 1], F[f, 2]
            ax, ay, bx, by, cx, cy = V[a, 0], V[a, 1], V[b, 0], V[b, 1], V[c, 0], V[c, 1]
            if qx < min(ax, min(bx, cx)) or qx > max(ax, max(bx, cx)):
                continue
            area = (ax - cx) * (by - cy) - (ay - cy) * (bx - cx)
            if area == 0.0:
                continue  # seen edge-on: a line that meets it meets its neighbours
            sign = 1 if area > 0.0 else -1
            # one line more on each side: the tests below decide, exactly
            j0 = max(0, int(math.ceil((min(ay, min(by, cy)) - origin[1]) / h)) - 1)
            j1 = min(nv - 1, int(math.floor((max(ay, max(by, cy)) - origin[1]) / h)) + 1)
            for j in range(j0, j1 + 1):
                qy = origin[1] + j * h
                if _edge_side(ax, ay, bx, by, qx, qy) != sign:
                    continue
                if _edge_side(bx, by, cx, cy, qx, qy) != sign:
                    continue
                if _edge_side(cx, cy, ax, ay, qx, qy) != sign:
                    continue
                # barycentric weights of q, then the height of the plane over it
                la = ((bx - qx) * (cy - qy) - (by - qy) * (cx - qx)) / area
                lb = ((cx - qx) * (ay - qy) - (cy - qy) * (ax - qx)) / area
                w = la * V[a, 2] + lb * V[b, 2] + (1.0 - la - lb) * V[c, 2]
                # nodes k with origin + k h < w lie below the crossing
                below = min(nw, max(0, int(math.ceil((w - origin[2]) / h))))
                while below > 0 and origin[2] + (below - 1) * h >= w:
                    below -= 1
                while below < nw and origin[2] + below * h < w:
                    below += 1
                inc = sign if signed else 1
                counts[i, j, 0] += inc
                counts[i, j, below] -= inc
        for j in range(nv):
            for k in range(1, nw + 1):
                counts[i, j, k] += counts[i, j, k - 1]
