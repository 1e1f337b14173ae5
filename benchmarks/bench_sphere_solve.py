"""The ellipsoid-sphere solve's start: Newton from a lower bound of its root against Newton from 0,
as ratios and step counts measured in one run.

:func:`collidability.geometry._distance_kernel.point_in_axes` starts Newton on
``sum (a_i p_i / (a_i^2 + t))^2 = 1`` at the largest of 0, ``max_i (a_i |p_i| - a_i^2)`` and
``sqrt(sum a_i^2 p_i^2) - max a_i^2`` for a point outside. This script counts the steps from
that start and from 0 (the kernel's own iteration, ``newton_root``), and times both, on the points outside of
200 at each of several distances from the centre of an ellipsoid of semi-axes 6, 5 and 12 cm.
Its last column times ``polish_ellipsoid_sphere`` (a link's spheres four at a time, their Newton
steps in lockstep) against the same pairs solved one at a time by ``polish_pair``.

    python benchmarks/bench_sphere_solve.py
"""

from __future__ import annotations

import time

import numpy as np
from numba import njit

from collidability.geometry._distance_kernel import (
    newton_root,
    point_in_axes,
    polish_ellipsoid_sphere,
    polish_pair,
    root_lower_bound,
)

RADII = np.array([0.06, 0.05, 0.12])


@njit(cache=True)
def _solve_all(points, reps):
    """point_in_axes on every point, ``reps`` times; the sum of the distances."""
    a2 = RADII * RADII
    y, n = np.empty(3), np.empty(3)
    total = 0.0
    for _ in range(reps):
        for k in range(points.shape[0]):
            total += point_in_axes(RADII, a2, points[k], 40, y, n)[1]
    return total


@njit(cache=True)
def _roots(points, reps, from_bound):
    """Newton's root for every point (outside), ``reps`` times, from point_in_axes' start or from 0:
    the sum of the roots, and the steps per point."""
    a2 = RADII * RADII
    total, steps = 0.0, 0
    for _ in range(reps):
        for k in range(points.shape[0]):
            start = root_lower_bound(RADII, a2, points[k], True) if from_bound else 0.0
            t, taken = newton_root(a2, points[k], start, 40)
            total += t
            steps += taken
    return total, steps / (reps * points.shape[0])


@njit(cache=True)
def _pairs_one_by_one(points, reps):
    """``polish_pair`` on every point as a zero-radius sphere of one link, ``reps`` times."""
    radii, rotations, centers = RADII.reshape(1, 3), np.eye(3).reshape(1, 3, 3), np.zeros((1, 3))
    K = points.shape[0]
    solved, distance = np.zeros((1, K), np.bool_), np.zeros((1, K))
    witness, normal, scratch = np.zeros((1, K, 3)), np.zeros((1, K, 3)), np.empty((4, 3))
    for _ in range(reps):
        for k in range(K):
            polish_pair(radii, rotations, centers, points, np.zeros(K), 40, 0, k, scratch, solved, distance,
                        witness, normal)
    return distance.sum()


@njit(cache=True)
def _pairs_in_lockstep(points, reps):
    """``polish_ellipsoid_sphere`` on the same pairs, ``reps`` times."""
    radii, rotations, centers = RADII.reshape(1, 3), np.eye(3).reshape(1, 3, 3), np.zeros((1, 3))
    K = points.shape[0]
    solved, distance = np.zeros((1, K), np.bool_), np.zeros((1, K))
    witness, normal = np.zeros((1, K, 3)), np.zeros((1, K, 3))
    for _ in range(reps):
        polish_ellipsoid_sphere(radii, rotations, centers, points, np.zeros(K), 40, solved, distance, witness, normal)
    return distance.sum()


def _from_zero_all(points, reps):
    return _roots(points, reps, False)


def _from_bound_all(points, reps):
    return _roots(points, reps, True)


def _ns_per_point(fn, points, reps=2000) -> float:
    fn(points, 1)
    start = time.perf_counter()
    fn(points, reps)
    return (time.perf_counter() - start) / (reps * len(points)) * 1e9


def main() -> None:
    rng = np.random.default_rng(0)
    print("| distance from the centre [m] | steps from 0 | steps from the bound | Newton from 0 [ns] | "
          "from the bound [ns] | ratio | point_in_axes [ns] | lockstep / one by one |")
    print("|---|---|---|---|---|---|---|---|")
    for distance in (0.1, 0.15, 0.3, 0.8):
        directions = rng.normal(size=(200, 3))
        points = distance * directions / np.linalg.norm(directions, axis=1, keepdims=True)
        points = np.ascontiguousarray(points[np.sum(points**2 / RADII**2, axis=1) > 1.0])  # outside
        (zero, zero_steps), (bound, bound_steps) = _from_zero_all(points, 1), _from_bound_all(points, 1)
        assert abs(zero - bound) <= 1e-12 * (1.0 + abs(zero))  # the same roots
        t_zero, t_bound = _ns_per_point(_from_zero_all, points), _ns_per_point(_from_bound_all, points)
        print(f"| {distance} | {zero_steps:.1f} | {bound_steps:.1f} | "
              f"{t_zero:.0f} | {t_bound:.0f} | {t_bound / t_zero:.2f} | {_ns_per_point(_solve_all, points):.0f} | "
              f"{_ns_per_point(_pairs_in_lockstep, points) / _ns_per_point(_pairs_one_by_one, points):.2f} |")


if __name__ == "__main__":
    main()
