"""Value + gradient of the measures on the Panda's 7 arm links x 10 moving obstacles.

Prints a table in microseconds and as ratios to Pinocchio's own floor (FK + joint
Jacobians) measured in the same run. Goals (issue 3): collidability <= 60 us and <= 2x the
coal baseline. Run: python benchmarks/bench_measures.py
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin
from _common import PANDA_ARM_LINKS, PANDA_Q, panda_scene, per_call_us, print_table

from collidability.measures import CollidabilityMeasure, ManipulabilityMeasure, MinDistanceMeasure
from collidability.measures._collidability_kernel import collidability_pairs


def pair_kernel(measure: CollidabilityMeasure, state, scene):
    """The compiled pair loop alone (values, branches and the per-link gradient sums), on the
    link placements and link velocities of one ``measure.evaluate`` call."""
    measure.evaluate(state, scene)
    L, K = len(measure.links), len(scene.spheres.radii)
    link_velocity = measure._buffers[6]
    args = (measure.links.centers, measure.links.rotations, measure.links.radii, link_velocity,
            np.ascontiguousarray(scene.spheres.positions), np.ascontiguousarray(scene.spheres.velocities),
            np.ascontiguousarray(scene.spheres.radii), measure.phi_max, measure.distance_floor, measure.still_speed,
            measure.rim_smoothing, measure.influence_distance, np.zeros((L, K)), np.zeros((L, K), np.int8), np.zeros((L, K)), np.zeros((L, 3)),
            np.zeros((L, 3)), np.zeros((L, 3)))
    collidability_pairs(*args)
    return lambda: collidability_pairs(*args)


def main() -> None:
    robot, ellipsoids, state, scene = panda_scene(10)
    model, data = robot.model, robot.model.createData()
    coll = CollidabilityMeasure(robot, ellipsoids, links=PANDA_ARM_LINKS)
    coll_numpy = CollidabilityMeasure(robot, ellipsoids, links=PANDA_ARM_LINKS, backend="numpy")
    dist = MinDistanceMeasure(robot, ellipsoids, links=PANDA_ARM_LINKS)
    dist_real = MinDistanceMeasure(robot, ellipsoids, links=PANDA_ARM_LINKS, geometry="collision")
    manip = ManipulabilityMeasure()

    def floor():
        pin.computeJointJacobians(model, data, PANDA_Q)

    def fresh_manipulability():
        state._hessian = state._task_hessian = None
        manip.evaluate(state, scene)

    rows = [
        ("pinocchio floor: FK + joint Jacobians", per_call_us(floor)),
        ("RobotState.update (CRBA, NLE, J, dJ, J+)", per_call_us(lambda: state.update(PANDA_Q, state.v))),
        ("collidability value + gradient (70 pairs)", per_call_us(lambda: coll.evaluate(state, scene))),
        ("  the same, numpy reference backend", per_call_us(lambda: coll_numpy.evaluate(state, scene))),
        ("  its pair kernel alone (70 pairs)", per_call_us(pair_kernel(coll, state, scene))),
        ("min-distance (coal, ellipsoids) value + gradient", per_call_us(lambda: dist.evaluate(state, scene))),
        ("min-distance (coal, real geometry) value + gradient", per_call_us(lambda: dist_real.evaluate(state, scene))),
        ("manipulability value + gradient (incl. Hessian)", per_call_us(fresh_manipulability)),
    ]
    print_table("Measures on the Panda, 7 arm links x 10 moving obstacles", rows,
                "pinocchio floor: FK + joint Jacobians")
    c, d = rows[2][1], rows[5][1]
    print(f"\ncompiled / numpy reference: {c / rows[3][1]:.3f}")
    print(f"collidability / coal baseline (ellipsoids): {c / d:.2f}  (goal <= 2)")
    print(f"collidability: {c:.0f} us (goal <= 60 us)")


if __name__ == "__main__":
    main()
