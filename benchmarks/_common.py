"""Shared set-up for the benchmarks: the Panda with 10 moving obstacles."""

from __future__ import annotations

import time

import numpy as np

from collidability.geometry import fit_link_ellipsoids
from collidability.measures import SceneSample
from collidability.robot import Robot
from collidability.state import RobotState

PANDA_Q = np.array([0.0, -0.3, 0.0, -2.2, 0.0, 2.0, 0.8])
PANDA_ARM_LINKS = [f"panda_link{i}" for i in range(1, 8)]


def panda_scene(n_obstacles: int = 10, seed: int = 0):
    robot = Robot.load("panda")
    ellipsoids = fit_link_ellipsoids(robot)
    rng = np.random.default_rng(seed)
    state = RobotState(robot).update(PANDA_Q, rng.normal(size=7) * 0.3)
    scene = SceneSample(0.0, state.ee_position + rng.normal(size=(n_obstacles, 3)) * 0.4,
                        rng.normal(size=(n_obstacles, 3)) * 0.3, rng.uniform(0.04, 0.1, n_obstacles),
                        np.array([0.1, 0.05, -0.02]))
    return robot, ellipsoids, state, scene


def per_call_us(fn, repeat: int = 7, number: int | None = None) -> float:
    """Median over ``repeat`` batches of the per-call time [us]; batch size auto-chosen ~0.1 s."""
    fn()
    if number is None:
        t0 = time.perf_counter()
        fn()
        one = max(time.perf_counter() - t0, 1e-7)
        number = max(1, int(0.1 / one))
    times = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        for _ in range(number):
            fn()
        times.append((time.perf_counter() - t0) / number)
    return float(np.median(times)) * 1e6


def print_table(title: str, rows: list[tuple[str, float]], baseline: str) -> None:
    base = dict(rows)[baseline]
    print(f"\n{title}")
    print(f"| {'what':52s} | {'us':>9s} | {'x ' + baseline:>22s} |")
    print(f"|{'-' * 54}|{'-' * 11}|{'-' * 24}|")
    for name, us in rows:
        print(f"| {name:52s} | {us:9.1f} | {us / base:22.2f} |")
