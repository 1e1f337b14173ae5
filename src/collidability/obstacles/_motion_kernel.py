"""Compiled (numba) sampling of obstacles at rest or in uniform motion, for :meth:`Scene.sample`.

One call moves every origin to ``t`` and copies the sphere and primitive blocks' positions out of
them: a handful of numpy operations on (K, 3) arrays cost about a microsecond each, this call
about as much as one of them.
"""

from __future__ import annotations

from numba import njit


@njit(cache=True)
def advance_linear(t, velocities, t0, starts, poses, twists, sphere_indices, sphere_positions, sphere_velocities,
                   primitive_indices, primitive_positions, primitive_velocities):
    """``poses[k, :3] = velocities[k] (t - t0[k]) + starts[k]`` and ``twists[k, :3] =
    velocities[k]`` for each of the K obstacles (world frame [m]; ``velocities`` [m/s], ``t0``
    (K,) [s]), then the spheres' and the primitives' (K_s, 3) and (K_p, 3) positions and
    velocities gathered from them by their (K_s,) and (K_p,) indices."""
    for k in range(velocities.shape[0]):
        dt = t - t0[k]
        for j in range(3):
            poses[k, j] = velocities[k, j] * dt + starts[k, j]
            twists[k, j] = velocities[k, j]
    for r in range(sphere_indices.shape[0]):
        for j in range(3):
            sphere_positions[r, j] = poses[sphere_indices[r], j]
            sphere_velocities[r, j] = velocities[sphere_indices[r], j]
    for r in range(primitive_indices.shape[0]):
        for j in range(3):
            primitive_positions[r, j] = poses[primitive_indices[r], j]
            primitive_velocities[r, j] = velocities[primitive_indices[r], j]
