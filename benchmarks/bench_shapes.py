"""Obstacle shapes: what a half-space costs beside the spheres, as ratios measured in one run.

- The proximity pass (``ProximityPass.compute``) for the Panda's 7 arm links and 20 obstacles:
  20 spheres, 20 half-spaces, and 10 of each.
- ``ReactiveController.compute`` with the safety filter (the compiled step) on the Panda with 10
  moving spheres, and with the same 10 spheres plus a table and a wall (two half-spaces),
  against ``computeAllTerms``.

    python benchmarks/bench_shapes.py
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin
from _common import PANDA_ARM_LINKS, PANDA_Q, panda_scene, per_call_us, print_table

from collidability.control import MinimumJerkLine, RedundancyController, Subtask
from collidability.control.reactive import ReactiveController
from collidability.control.safety import SafetyFilter
from collidability.measures import CollidabilityMeasure
from collidability.obstacles import HalfSpace, Obstacle, Scene, SphereObstacle, StaticMotion, UniformMotion
from collidability.proximity import LinkEllipsoids, ProximityPass
from collidability.state import RobotState


def _spheres(scene, n: int) -> list[Obstacle]:
    s = scene.spheres
    return [SphereObstacle(float(s.radii[k]), UniformMotion(s.positions[k], s.velocities[k]), f"s{k}")
            for k in range(n)]


def _planes(rng, n: int, around: np.ndarray) -> list[Obstacle]:
    normals = rng.normal(size=(n, 3))
    normals /= np.linalg.norm(normals, axis=1, keepdims=True)
    return [Obstacle(HalfSpace(tuple(normal)), StaticMotion(around - 0.4 * normal), f"p{k}")
            for k, normal in enumerate(normals)]


def main() -> None:
    robot, ellipsoids, state, scene = panda_scene(20)
    rng = np.random.default_rng(1)
    links = LinkEllipsoids(robot, ellipsoids, PANDA_ARM_LINKS)
    proximity = ProximityPass(robot, links)
    scenes = {"20 spheres": Scene(_spheres(scene, 20)),
              "20 half-spaces": Scene(_planes(rng, 20, state.ee_position)),
              "10 spheres + 10 half-spaces": Scene(_spheres(scene, 10) + _planes(rng, 10, state.ee_position))}
    rows = []
    for name, obstacles in scenes.items():
        sample = obstacles.sample(0.0)
        rows.append((f"proximity pass, 7 links x {name}", per_call_us(lambda s=sample: proximity.compute(state, s))))
    print_table("The proximity pass (Python entry, compiled solvers)", rows, "proximity pass, 7 links x 20 spheres")

    model, data = robot.model, robot.model.createData()
    v = state.v.copy()
    rows = [("computeAllTerms", per_call_us(lambda: pin.computeAllTerms(model, data, PANDA_Q, v)))]
    table = Obstacle(HalfSpace(), StaticMotion([0.0, 0.0, 0.0]), "table")
    wall = Obstacle(HalfSpace((-1.0, 0.0, 0.0)), StaticMotion([0.75, 0.0, 0.0]), "wall")
    for name, obstacles in (("10 spheres", _spheres(scene, 10)), ("10 spheres, a table and a wall",
                                                                   _spheres(scene, 10) + [table, wall])):
        measure = CollidabilityMeasure(robot, ellipsoids, links=PANDA_ARM_LINKS)
        law = RedundancyController(robot, [Subtask(measure, -0.05)])
        path = MinimumJerkLine(RobotState(robot).update(PANDA_Q, v).ee_position, [0.0, 0.1, 0.0], 2.0)
        ctrl = ReactiveController(robot, law, path, Scene(obstacles), SafetyFilter(robot, ellipsoids))
        assert ctrl.compiled_step() is not None, ctrl.compiled_reason
        clock = [0.0]

        def step(ctrl=ctrl, clock=clock):
            clock[0] += 1e-3
            ctrl.compute(clock[0], PANDA_Q, v)

        rows.append((f"compute + filter, {name}", per_call_us(step)))
    print_table("ReactiveController.compute with the safety filter (compiled step)", rows, "computeAllTerms")
    base = dict(rows)
    print(f"\nwith a table and a wall / with the spheres alone: "
          f"{base['compute + filter, 10 spheres, a table and a wall'] / base['compute + filter, 10 spheres']:.2f}")


if __name__ == "__main__":
    main()
