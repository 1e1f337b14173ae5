"""Point clouds: what a camera frame costs and what the cloud costs the control step, as ratios
measured in one run.

- ``ReactiveController.set_point_cloud`` on a 50 000-point frame (a crate near the hand, a
  table top under the arm, and points on the arm itself, as a depth camera sees them): crop,
  self-filter, voxel cover (3 cm) and the near-link selection, against ``computeAllTerms``.
- ``ReactiveController.compute`` with the filter (the compiled step) with the cloud's spheres,
  against the same step with 10 moving spheres (the Panda crossing scene's law), with the
  min-distance measure (whose distance pass the filter's rows share) and with the collidability
  measure (the filter then solves its own pairs).

    python benchmarks/bench_point_cloud.py
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin
from _common import PANDA_Q, per_call_us, print_table

from collidability.experiment.config import bundled_configs, load_config
from collidability.experiment.run import build_experiment


def _frame(rng, hand: np.ndarray, link_centers: np.ndarray, n: int = 50_000) -> np.ndarray:
    """A depth camera's frame: a 20 cm crate 25 cm beside the hand, a table top, the arm."""
    crate_n, arm_n = n // 5, n // 10
    face = rng.integers(0, 3, crate_n)
    crate = rng.uniform(-0.5, 0.5, (crate_n, 3))
    crate[np.arange(crate_n), face] = rng.choice([-0.5, 0.5], crate_n)
    crate = hand + np.array([0.0, 0.25, 0.0]) + 0.2 * crate
    table = np.column_stack([rng.uniform(-0.8, 1.2, n - crate_n - arm_n), rng.uniform(-1.0, 1.0, n - crate_n - arm_n),
                             np.full(n - crate_n - arm_n, -0.01)])
    arm = link_centers[rng.integers(0, len(link_centers), arm_n)] + 0.02 * rng.normal(size=(arm_n, 3))
    return np.vstack([crate, table, arm])


def _cloud_step_ratio(config, measure: str) -> float:
    """Print the table for ``measure``; the cloud's step over the 10 spheres' step (the same draws
    for each measure)."""
    rng = np.random.default_rng(3)
    experiment = build_experiment(config, measure=measure, safety=True)
    reactive = experiment.simulator.reactive
    robot = experiment.robot
    v = np.zeros(robot.nv)
    reactive.compute(0.0, PANDA_Q, v)
    centers, _ = reactive.safety.links.placed_at(reactive.state)
    frame = _frame(rng, reactive.state.ee_position.copy(), centers)
    model, data = robot.model, robot.model.createData()
    rows = [("computeAllTerms", per_call_us(lambda: pin.computeAllTerms(model, data, PANDA_Q, v)))]
    if measure == "min_distance":
        rows.append(("set_point_cloud, 50 000 points", per_call_us(lambda: reactive.set_point_cloud(frame, voxel=0.03),
                                                                   repeat=5)))
    count = reactive.set_point_cloud(frame, voxel=0.03)
    calls = [0]

    def step():  # the same 50 times over and over: the same work in every batch
        calls[0] += 1
        reactive.compute(1e-3 * (calls[0] % 50), PANDA_Q, v)

    cloud_row = f"compute + filter ({measure}), the cloud's {count} spheres"
    rows.append((cloud_row, per_call_us(step, number=200)))
    reactive.set_point_cloud(None)
    sphere_positions = reactive.state.ee_position + rng.normal(size=(10, 3)) * 0.3
    reactive.set_obstacles(sphere_positions, rng.normal(size=(10, 3)) * 0.3, radii=0.05)
    sphere_row = f"compute + filter ({measure}), 10 moving spheres"
    rows.append((sphere_row, per_call_us(step, number=200)))
    print_table(f"Point clouds: the camera frame and the control step ({measure})", rows, "computeAllTerms")
    base = dict(rows)
    return base[cloud_row] / base[sphere_row]


def main() -> None:
    config = load_config(next(p for p in bundled_configs() if p.stem == "panda_crossing"))
    ratios = {measure: _cloud_step_ratio(config, measure) for measure in ("min_distance", "collidability")}
    for measure, ratio in ratios.items():
        print(f"the cloud's step / the 10 spheres' step, {measure}: {ratio:.2f}")


if __name__ == "__main__":
    main()
