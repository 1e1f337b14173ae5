"""The Panda's full ellipsoid fit (issue 2 goal: under 1 s), as a ratio to loading the robot.

Run: python benchmarks/bench_fit.py
"""

from __future__ import annotations

import time

from _common import print_table

from collidability.geometry import fit_link_ellipsoids
from collidability.robot import Robot


def timed(fn, repeat: int = 3) -> float:
    best = float("inf")
    for _ in range(repeat):
        t0 = time.perf_counter()
        fn()
        best = min(best, time.perf_counter() - t0)
    return best * 1e6


def main() -> None:
    robot = Robot.load("panda")
    rows = [
        ("Robot.load('panda') (URDF, meshes, reduction)", timed(lambda: Robot.load("panda"))),
        ("fit_link_ellipsoids(panda) (mvee, 11 links)", timed(lambda: fit_link_ellipsoids(robot))),
        ("fit_link_ellipsoids(panda, 'spheroid')", timed(lambda: fit_link_ellipsoids(robot, "spheroid"))),
    ]
    print_table("Ellipsoid fitting", rows, "Robot.load('panda') (URDF, meshes, reduction)")
    print(f"\nPanda MVEE fit: {rows[1][1] / 1e6:.2f} s (goal < 1 s)")


if __name__ == "__main__":
    main()
