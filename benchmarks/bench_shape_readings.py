"""Two readings of the collidability measure for boxes, side by side on one family (docs/reading.md).

The paper's measure is for spheres. For a box or a capsule this compares:

- ``nearest_point`` (the product's): each shape stands, per link, as the sphere at its point
  nearest the link centre (``CollidabilityMeasure(shape_reading="nearest_point")``);
- ``cover``: each shape is covered by spheres that hold it, whose union reaches at most
  ``tolerance`` beyond its faces, and the measure sums them as the paper's spheres
  (:class:`SphereCoverCollidability` below);
- ``spheres``: the shapes are left out (the filter alone keeps the arm off them).

The family is ``configs/panda_shelf.yaml`` with the shelf moved back and the reach into the
compartment changed (4 scenes), run with the paper's law alone and with the safety filter.
It prints a table per run kind and the measure's cost per call as a ratio to the spheres-only
reading. Run: ``python benchmarks/bench_shape_readings.py`` (about 10 minutes on 2 cores).
"""

from __future__ import annotations

import math
import sys
import time

import numpy as np
import yaml
from _common import per_call_us

from collidability.control import Subtask
from collidability.errors import SimulationDiverged
from collidability.experiment.config import bundled_configs, config_from_dict
from collidability.experiment.metrics import clearance_series, compute_metrics
from collidability.experiment.run import build_experiment, self_collision_pairs
from collidability.geometry._primitive_kernel import BOX
from collidability.measures import CollidabilityMeasure, SceneSample


def box_cover(half_extents: np.ndarray, tolerance: float) -> tuple[np.ndarray, float]:
    """Grid centres (N, 3) in the box frame and one radius: spheres that hold their cells, whose
    union reaches at most ``tolerance`` beyond the faces (radius less the thinnest cell half)."""
    size = float(np.max(half_extents))
    while True:
        counts = np.maximum(1, np.ceil(half_extents / size - 1e-12)).astype(int)
        cell = half_extents / counts
        radius = float(np.linalg.norm(cell))
        if radius - cell.min() <= tolerance:
            break
        size *= 0.9
    axes = [(-h + cell_h * (2 * np.arange(n) + 1)) for h, cell_h, n in zip(half_extents, cell, counts)]
    grid = np.stack(np.meshgrid(*axes, indexing="ij"), axis=-1).reshape(-1, 3)
    return grid, radius


def capsule_cover(radius: float, half_length: float, tolerance: float) -> tuple[np.ndarray, float]:
    """Spheres along a capsule's axis (its z) that hold it, reaching at most ``tolerance`` beyond."""
    spacing = math.sqrt((radius + tolerance) ** 2 - radius**2)  # half the gap between centres
    n = max(1, math.ceil(half_length / spacing)) + 1
    z = np.linspace(-half_length, half_length, n)
    return np.stack([np.zeros(n), np.zeros(n), z], axis=1), radius + tolerance


class SphereCoverCollidability(CollidabilityMeasure):
    """The sphere-cover reading: every box and capsule of the sample becomes its cover's spheres
    (moving with it), added to the sphere block; half-spaces are left out."""

    def __init__(self, base: CollidabilityMeasure, ellipsoids: dict, tolerance: float) -> None:
        super().__init__(base.robot, ellipsoids, base.links.names, base.phi_max, base.distance_floor,
                         base.still_speed, base.rim_smoothing, influence_distance=None if not np.isfinite(
                             base.influence_distance) else base.influence_distance, shape_reading="spheres")
        self.tolerance = tolerance
        self._covers: list | None = None

    def covered(self, scene: SceneSample) -> SceneSample:
        primitives = scene.primitives
        if self._covers is None:
            self._covers = [box_cover(size, self.tolerance) if kind == BOX
                            else capsule_cover(size[0], size[1], self.tolerance)
                            for kind, size in zip(primitives.kinds, primitives.sizes)]
        positions, velocities, radii = [scene.spheres.positions], [scene.spheres.velocities], [scene.spheres.radii]
        for (local, radius), position, frame, velocity in zip(self._covers, primitives.positions, primitives.frames,
                                                              primitives.velocities):
            positions.append(position + local @ frame.T)
            velocities.append(np.broadcast_to(velocity, local.shape))
            radii.append(np.full(len(local), radius))
        return SceneSample.of_spheres(scene.time, np.concatenate(positions), np.concatenate(velocities),
                                      np.concatenate(radii), scene.task_velocity)

    def sphere_count(self, scene: SceneSample) -> int:
        return len(self.covered(scene).spheres.radii)

    def evaluate(self, state, scene):
        return super().evaluate(state, self.covered(scene))


def family() -> list[tuple[str, dict]]:
    path = next(p for p in bundled_configs() if p.stem == "panda_shelf")
    base = yaml.safe_load(path.read_text())
    scenes = []
    for back in (0.0, 0.05):
        for dz in (-0.12, -0.09):
            data = yaml.safe_load(yaml.safe_dump(base))
            for obstacle in data["obstacles"]:
                if obstacle["name"].startswith("shelf"):
                    obstacle["pose"]["position"][0] += back
            data["task"]["trajectory"]["displacement"] = [0.22 + back, 0.0, dz]
            data["name"] = f"shelf_back{back:.2f}_dz{dz:.2f}"
            scenes.append((data["name"], data))
    return scenes


def run(data: dict, reading: str, safety: bool) -> dict:
    data = yaml.safe_load(yaml.safe_dump(data))
    data["controller"]["shape_reading"] = "spheres" if reading.startswith("cover") else reading
    config = config_from_dict(data)
    experiment = build_experiment(config, safety=safety, loop="python" if reading.startswith("cover") else "auto")
    if reading.startswith("cover"):
        subtask = experiment.controller.subtasks[0]
        cover = SphereCoverCollidability(subtask.measure, experiment.ellipsoids, float(reading.split("_")[1]) / 100)
        experiment.controller.subtasks[0] = Subtask(cover, subtask.gain)
    simulator = experiment.simulator
    simulator.warm_up(experiment.q0, experiment.v0)
    start = time.perf_counter()
    try:
        log = simulator.run(experiment.q0, experiment.v0, experiment.duration)
    except SimulationDiverged as exc:
        log = exc.log
    wall = time.perf_counter() - start
    clearance = clearance_series(experiment.robot, experiment.ellipsoids, experiment.obstacles, log)
    return compute_metrics(experiment.robot, experiment.controller.torque_limits, log, clearance, wall_time_s=wall,
                           self_pairs=self_collision_pairs(experiment), path_end_s=float(experiment.trajectory.duration),
                           obstacle_names=experiment.obstacles.names)


def measure_cost(data: dict) -> list[tuple[str, float, int]]:
    """Per-call time [us] of the measure's evaluate at the start state, and its pair columns."""
    config = config_from_dict(data)
    experiment = build_experiment(config, safety=False)
    measure = experiment.controller.subtasks[0].measure
    state = experiment.simulator.state.update(experiment.q0, experiment.v0)
    sample = experiment.obstacles.sample(0.0)
    scene = SceneSample.trusted(0.0, sample, np.array([0.1, 0.0, -0.05]))
    rows = []
    for reading in ("spheres", "nearest_point", "cover_5", "cover_2"):
        if reading.startswith("cover"):
            m = SphereCoverCollidability(measure, experiment.ellipsoids, float(reading.split("_")[1]) / 100)
            pairs = m.sphere_count(scene)
        else:
            m = CollidabilityMeasure(measure.robot, experiment.ellipsoids, measure.links.names,
                                     shape_reading=reading)
            pairs = len(scene.spheres.radii) + m.shape_count(scene)
        rows.append((reading, per_call_us(lambda m=m: m.evaluate(state, scene)), pairs))
    return rows


def main() -> None:
    readings = ("spheres", "nearest_point", "cover_5", "cover_2")
    scenes = family()
    print("collidability's cost per call at the start state (Panda, 7 links):")
    rows = measure_cost(scenes[0][1])
    base = rows[0][1]
    print("| reading | obstacle columns | us | x spheres |\n|---|---|---|---|")
    for reading, us, pairs in rows:
        print(f"| {reading} | {pairs} | {us:.1f} | {us / base:.2f} |")
    for safety in (False, True):
        print(f"\n{'with the safety filter' if safety else 'the paper law alone'} (4 scenes; min over scenes of the "
              "clearance, mean of the rest):")
        print("| reading | collided | min clearance cm | peak torque N m | mean |tau|_inf N m | final error m | "
              "filter steps |\n|---|---|---|---|---|---|---|")
        for reading in readings:
            results = [run(data, reading, safety) for _, data in scenes]
            clearances = [r["min_clearance_m"] for r in results]
            print(f"| {reading} | {sum(r['collided'] for r in results)} / {len(results)} | "
                  f"{100 * min(clearances):.2f} | {np.mean([r['peak_torque_inf_norm_nm'] for r in results]):.1f} | "
                  f"{np.mean([r['mean_torque_inf_norm_nm'] for r in results]):.1f} | "
                  f"{np.mean([r['final_tracking_error_m'] for r in results]):.1e} | "
                  f"{np.mean([r.get('safety_active_steps', 0) for r in results]):.0f} |", flush=True)
            for (name, _), r in zip(scenes, results):
                print(f"    {name}: clearance {100 * r['min_clearance_m']:.2f} cm, hit {r['hit_obstacle']}, "
                      f"peak {r['peak_torque_inf_norm_nm']:.1f}", file=sys.stderr)


if __name__ == "__main__":
    main()
