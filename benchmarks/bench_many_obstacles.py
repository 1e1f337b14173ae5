"""``ReactiveController.compute`` with the safety filter on, fed many far obstacles, as perception
would feed it: the Panda crossing scene's controller, live spheres (``set_obstacles``) 3-6 m from
the base, against the same step with 10 of them, with the paper's measure (every pair) and with
``controller.influence_distance: 1.0``. Goal (issue 24): 500 far obstacles cost at most 1.5x the
step with 10. Ratios are to one ``computeAllTerms`` pass measured in the same run.

Run: python benchmarks/bench_many_obstacles.py
"""

from __future__ import annotations

import time

import numpy as np
import pinocchio as pin

from collidability.experiment.config import load_config
from collidability.experiment.run import build_experiment
from collidability.robot_registry import bundled_data_dir

STEPS = 600


def far_spheres(count: int, rng: np.random.Generator) -> np.ndarray:
    direction = rng.normal(size=(count, 3))
    direction /= np.linalg.norm(direction, axis=1)[:, None]
    return direction * rng.uniform(3.0, 6.0, (count, 1))


def compute_p50_us(controller, q0, v0, positions, velocities) -> float:
    controller.set_obstacles(positions, velocities, 0.05)
    controller.reset()
    times = []
    for k in range(STEPS):
        start = time.perf_counter()
        controller.compute(k * 1e-3, q0, v0)
        times.append(time.perf_counter() - start)
    return float(np.median(times[STEPS // 5:])) * 1e6


def main() -> None:
    config = load_config(bundled_data_dir("configs") / "panda_crossing.yaml")
    print("| measure | far obstacles | compute p50 [us] | x computeAllTerms | x the step with 10 |")
    print("|---|---|---|---|---|")
    for influence in (None, 1.0):
        config.controller.influence_distance = influence
        experiment = build_experiment(config, safety=True)
        controller, robot = experiment.simulator.reactive, experiment.robot
        q0, v0 = experiment.q0, np.full(robot.nv, 0.2)
        data = robot.model.createData()
        start = time.perf_counter()
        for _ in range(2000):
            pin.computeAllTerms(robot.model, data, q0, v0)
        floor = (time.perf_counter() - start) / 2000 * 1e6
        rng = np.random.default_rng(0)
        rows = []
        for count in (10, 500):
            positions = far_spheres(count, rng)
            velocities = rng.normal(size=(count, 3)) * 0.3
            rows.append((count, compute_p50_us(controller, q0, v0, positions, velocities)))
        name = "collidability, every pair" if influence is None else f"collidability, influence {influence} m"
        for count, us in rows:
            print(f"| {name} | {count} | {us:.0f} | {us / floor:.0f} | {us / rows[0][1]:.2f} |")
    print("goal: 500 / 10 <= 1.5")


if __name__ == "__main__":
    main()
