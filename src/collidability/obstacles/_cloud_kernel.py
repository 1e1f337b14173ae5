"""Compiled (numba) point-cloud pipeline: the loop form of :mod:`collidability.obstacles.point_cloud`'s
numpy functions, in two passes over the points and none that sorts.

:func:`cloud_spheres` crops and self-filters each point, and drops it into a voxel of a dense
grid over the crop's cube (the grid is the caller's, kept between frames and reset by the cells
it touched), then takes each voxel's centroid and its farthest point. The spheres come out in
the order their voxels were first touched; :func:`collidability.obstacles.point_cloud.voxel_spheres`
gives the same spheres in another order (``tests/test_point_cloud.py`` checks they agree).
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit


@njit(cache=True, error_model="numpy")
def cloud_spheres(points, base, reach2, centers, rotations, grown, voxel, origin, cells, grid, which, sums, far,
                  counts, touched, out_centres, out_radii, min_radius):
    """The voxel spheres of the points within ``sqrt(reach2)`` of ``base`` and outside every link
    ellipsoid (``centers`` (L, 3), ``rotations`` (L, 3, 3), semi-axes already grown by the margin
    ``grown`` (L, 3)); returns their count ``M`` (the first ``M`` rows of ``out_centres`` (N, 3),
    ``out_radii`` (N,)). ``grid`` (``cells[0] cells[1] cells[2]``,) int32 is -1 everywhere on
    entry and left so; ``origin`` (3,) its corner. Work: ``which`` (N,), ``sums`` (N, 3),
    ``far``, ``counts`` (N,), ``touched`` (N,)."""
    N, L = points.shape[0], centers.shape[0]
    bound = np.empty(L)
    for l in range(L):
        bound[l] = max(grown[l, 0], max(grown[l, 1], grown[l, 2]))
    M = 0
    for p in range(N):
        x, y, z = points[p, 0], points[p, 1], points[p, 2]
        which[p] = -1
        dx, dy, dz = x - base[0], y - base[1], z - base[2]
        if dx * dx + dy * dy + dz * dz > reach2:
            continue
        on_arm = False
        for l in range(L):
            ex, ey, ez = x - centers[l, 0], y - centers[l, 1], z - centers[l, 2]
            if ex * ex + ey * ey + ez * ez > bound[l] * bound[l]:
                continue  # outside its bounding sphere
            level = 0.0
            for i in range(3):
                local = (rotations[l, 0, i] * ex + rotations[l, 1, i] * ey + rotations[l, 2, i] * ez) / grown[l, i]
                level += local * local
            if level <= 1.0:
                on_arm = True
                break
        if on_arm:
            continue
        ix = int(math.floor((x - origin[0]) / voxel))
        iy = int(math.floor((y - origin[1]) / voxel))
        iz = int(math.floor((z - origin[2]) / voxel))
        if ix < 0 or iy < 0 or iz < 0 or ix >= cells[0] or iy >= cells[1] or iz >= cells[2]:
            continue  # outside the grid's cube (beyond the crop)
        flat = (ix * cells[1] + iy) * cells[2] + iz
        s = grid[flat]
        if s < 0:
            s = M
            grid[flat] = s
            touched[s] = flat
            sums[s, 0] = sums[s, 1] = sums[s, 2] = 0.0
            counts[s] = 0.0
            far[s] = 0.0
            M += 1
        which[p] = s
        sums[s, 0] += x
        sums[s, 1] += y
        sums[s, 2] += z
        counts[s] += 1.0
    for s in range(M):
        for i in range(3):
            out_centres[s, i] = sums[s, i] / counts[s]
        grid[touched[s]] = -1
    for p in range(N):
        s = which[p]
        if s >= 0:
            d2 = ((points[p, 0] - out_centres[s, 0]) ** 2 + (points[p, 1] - out_centres[s, 1]) ** 2
                  + (points[p, 2] - out_centres[s, 2]) ** 2)
            far[s] = max(far[s], d2)
    for s in range(M):
        out_radii[s] = max(math.sqrt(far[s]), min_radius)
    return M


@njit(cache=True, error_model="numpy")
def sphere_gaps(centres, radii, link_centers, link_reach, out):
    """``out[s]``: the least over links of the centre distance less the sphere's radius and the
    link's largest semi-axis (a lower bound of the sphere-link gap) [m]; the loop form of
    :func:`collidability.obstacles.point_cloud.near_links`' test."""
    for s in range(centres.shape[0]):
        best = math.inf
        for l in range(link_centers.shape[0]):
            dx = centres[s, 0] - link_centers[l, 0]
            dy = centres[s, 1] - link_centers[l, 1]
            dz = centres[s, 2] - link_centers[l, 2]
            best = min(best, math.sqrt(dx * dx + dy * dy + dz * dz) - link_reach[l])
        out[s] = best - radii[s]
