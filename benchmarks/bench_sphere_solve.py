"""The ellipsoid-sphere solve's start: Newton from a lower bound of its root against Newton from 0,
as ratios and step counts measured in one run.

:func:`collidability.geometry._distance_kernel.point_in_axes` starts Newton on
``sum (a_i p_i / (a_i^2 + t))^2 = 1`` at the largest of 0, ``max_i (a_i |p_i| - a_i^2)`` and
``sqrt(sum a_i^2 p_i^2) - max a_i^2`` for a point outside. This script counts the steps from
that start and from 0 (a copy of the iteration, here), and times both, on the points outside of
200 at each of several distances from the centre of an ellipsoid of semi-axes 6, 5 and 12 cm.

    python benchmarks/bench_sphere_solve.py
"""

from __future__ import annotations

import math
import time

import numpy as np
from numba import njit

from collidability.geometry._distance_kernel import point_in_axes

RADII = np.array([0.06, 0.05, 0.12])


@njit(cache=True)
def _steps_from_zero(radii, p, iterations):
    """Newton from t = 0 (a point outside): the root and the steps taken, as point_in_axes stops."""
    a2 = radii * radii
    t = 0.0
    steps = 0
    for _ in range(iterations):
        f, df = -1.0, 0.0
        for i in range(3):
            q = p[i] / (a2[i] + t)
            f += a2[i] * q * q
            df -= 2.0 * a2[i] * q * q / (a2[i] + t)
        if not df < 0.0:
            break
        step = f / df
        t -= step
        steps += 1
        if abs(step) <= 1e-16 * (1.0 + abs(t)):
            break
    return t, steps


@njit(cache=True)
def _steps_from_bound(radii, p, iterations):
    """The same from point_in_axes' start."""
    a2 = radii * radii
    t = radii[0] * abs(p[0]) - a2[0]
    for i in range(1, 3):
        t = max(t, radii[i] * abs(p[i]) - a2[i])
    spread = math.sqrt(a2[0] * p[0] * p[0] + a2[1] * p[1] * p[1] + a2[2] * p[2] * p[2])
    t = max(t, max(0.0, spread - max(a2[0], max(a2[1], a2[2]))))
    steps = 0
    for _ in range(iterations):
        f, df = -1.0, 0.0
        for i in range(3):
            q = p[i] / (a2[i] + t)
            f += a2[i] * q * q
            df -= 2.0 * a2[i] * q * q / (a2[i] + t)
        if not df < 0.0:
            break
        step = f / df
        t -= step
        steps += 1
        if abs(step) <= 1e-16 * (1.0 + abs(t)):
            break
    return t, steps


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
def _from_zero_all(points, reps):
    total = 0.0
    for _ in range(reps):
        for k in range(points.shape[0]):
            total += _steps_from_zero(RADII, points[k], 40)[0]
    return total


@njit(cache=True)
def _from_bound_all(points, reps):
    total = 0.0
    for _ in range(reps):
        for k in range(points.shape[0]):
            total += _steps_from_bound(RADII, points[k], 40)[0]
    return total


def _ns_per_point(fn, points, reps=2000) -> float:
    fn(points, 1)
    start = time.perf_counter()
    fn(points, reps)
    return (time.perf_counter() - start) / (reps * len(points)) * 1e9


def main() -> None:
    rng = np.random.default_rng(0)
    print("| distance from the centre [m] | steps from 0 | steps from the bound | Newton from 0 [ns] | "
          "from the bound [ns] | ratio | point_in_axes [ns] |")
    print("|---|---|---|---|---|---|---|")
    for distance in (0.1, 0.15, 0.3, 0.8):
        directions = rng.normal(size=(200, 3))
        points = distance * directions / np.linalg.norm(directions, axis=1, keepdims=True)
        points = np.ascontiguousarray(points[np.sum(points**2 / RADII**2, axis=1) > 1.0])  # outside
        zero = [_steps_from_zero(RADII, p, 40) for p in points]
        bound = [_steps_from_bound(RADII, p, 40) for p in points]
        assert max(abs(a[0] - b[0]) / (1.0 + abs(a[0])) for a, b in zip(zero, bound)) < 1e-12  # the same root
        t_zero, t_bound = _ns_per_point(_from_zero_all, points), _ns_per_point(_from_bound_all, points)
        print(f"| {distance} | {np.mean([s for _, s in zero]):.1f} | {np.mean([s for _, s in bound]):.1f} | "
              f"{t_zero:.0f} | {t_bound:.0f} | {t_bound / t_zero:.2f} | {_ns_per_point(_solve_all, points):.0f} |")


if __name__ == "__main__":
    main()
