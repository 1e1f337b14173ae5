"""Obstacle shapes: what half-spaces, boxes, capsules, cylinders, ellipsoids and convex meshes cost beside the
spheres, as ratios measured in one run.

- The proximity pass (``ProximityPass.compute``) for the Panda's 7 arm links and 20 obstacles:
  20 spheres, 20 half-spaces, 20 boxes, 20 capsules, 10 spheres with 10 half-spaces, 20 boxes
  none of which penetrates a link (no pair goes to coal), 20 convex meshes (hulls of 12 random
  points), 20 capsules, 20 exact cylinders and 20 exact ellipsoids, none of which penetrates; and the compiled
  primitive solve alone (``primitive_pairs``) for the boxes, the meshes, the cylinders and the
  ellipsoids against the compiled sphere solve.
- ``ReactiveController.compute`` with the safety filter (the compiled step) on the Panda with 10
  moving spheres; with the same 10 spheres plus a table and a wall (two half-spaces); with them
  plus a table and 6 boxes (issue 25's scene); and with the same boards as convex meshes of their
  corners, against ``computeAllTerms``.
- ``compute`` with the min-distance measure and the filter (10 spheres, a table, 6 boxes), its
  pairs solved once a step (the filter reading the measure's pass) and solved twice.
- The look-ahead's distances to 3 moving shapes (a box, a capsule, a mesh) along 50 predicted
  poses: one compiled call against the proximity pass pose by pose.
- The compiled solve of one convex mesh against 7 link ellipsoids, by its corner count (geodesic
  spheres of 162, 642 and 2 562 corners), separated and penetrating, against the 20-box solve.
- The Newton steps of the ellipsoid-ellipsoid solve over random pairs 1 cm apart or more.

    python benchmarks/bench_shapes.py
"""

from __future__ import annotations

import coal
import numpy as np
import pinocchio as pin
from _common import PANDA_ARM_LINKS, PANDA_Q, panda_scene, per_call_us, print_table
from scipy.spatial.transform import Rotation

from collidability.control import MinimumJerkLine, RedundancyController, Subtask
from collidability.control.reactive import ReactiveController
from collidability.control.safety import SafetyFilter
from collidability.geometry._distance_kernel import polish_ellipsoid_sphere
from collidability.geometry._primitive_kernel import PAIR_SIZE, ellipsoid_support_solve, primitive_pairs
from collidability.geometry.distance import NEWTON_ITERATIONS
from collidability.measures import CollidabilityMeasure
from collidability.obstacles import (
    Box,
    Capsule,
    ConvexMesh,
    Cylinder,
    HalfSpace,
    Obstacle,
    Scene,
    SolidEllipsoid,
    SphereObstacle,
    StaticMotion,
    UniformMotion,
)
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


def _primitives(rng, n: int, around: np.ndarray, kind: str) -> list[Obstacle]:
    """``n`` boxes, capsules, cylinders, ellipsoids or convex meshes (hulls of 12 points in such a box) of 4-20
    cm, turned at random, 0.2-0.5 m from ``around``."""
    rotations = [pin.rpy.rpyToMatrix(*rng.uniform(-np.pi, np.pi, 3)) for _ in range(n)]
    directions = rng.normal(size=(n, 3))
    directions /= np.linalg.norm(directions, axis=1, keepdims=True)
    sizes = rng.uniform(0.04, 0.2, (n, 3))
    shapes = {"box": lambda size: Box(tuple(size)), "capsule": lambda size: Capsule(size[0] / 2, size[1]),
              "cylinder": lambda size: Cylinder(size[0] / 2, size[1]),
              "ellipsoid": lambda size: SolidEllipsoid(tuple(size / 2)),
              "mesh": lambda size: ConvexMesh(rng.uniform(-0.5, 0.5, (12, 3)) * size)}
    return [Obstacle(shapes[kind](size), StaticMotion(around + rng.uniform(0.2, 0.5) * u, R), f"{kind}{k}")
            for k, (size, u, R) in enumerate(zip(sizes, directions, rotations))]


def _separated(proximity, state, rng, n: int, around: np.ndarray, kind: str) -> list[Obstacle]:
    """``n`` primitives of ``kind`` drawn as :func:`_primitives` does, each drawn again until it is
    at least 1 cm from every link (no pair penetrates, so none goes to coal)."""
    kept: list[Obstacle] = []
    while len(kept) < n:
        (candidate,) = _primitives(rng, 1, around, kind)
        clearance = proximity.compute(state, Scene([candidate]).sample(0.0)).distance.min()
        if clearance >= 0.01:
            kept.append(Obstacle(candidate.shape, candidate.motion, f"{kind}{len(kept)}"))
    return kept


def _shelf() -> list[Obstacle]:
    """A table under the base and 6 boards of a shelf in front of the arm (configs/panda_shelf.yaml's)."""
    boards = [((1.6, 1.2, 0.04), (0.3, 0.0, -0.02)), ((0.3, 0.6, 0.02), (0.8, 0.0, 0.1)),
              ((0.3, 0.6, 0.02), (0.8, 0.0, 0.6)), ((0.3, 0.02, 0.5), (0.8, 0.31, 0.35)),
              ((0.3, 0.02, 0.5), (0.8, -0.31, 0.35)), ((0.02, 0.64, 0.5), (0.96, 0.0, 0.35)),
              ((0.1, 0.1, 0.1), (0.5, -0.5, 0.3))]
    return [Obstacle(Box(size), StaticMotion(position), f"box{k}") for k, (size, position) in enumerate(boards)]


def _corners(box: Box) -> np.ndarray:
    """(8, 3) a box's corners."""
    return np.array([[x, y, z] for x in (-1, 1) for y in (-1, 1) for z in (-1, 1)]) * box.half_extents


def main() -> None:
    robot, ellipsoids, state, scene = panda_scene(20)
    rng = np.random.default_rng(1)
    links = LinkEllipsoids(robot, ellipsoids, PANDA_ARM_LINKS)
    proximity = ProximityPass(robot, links)
    scenes = {"20 spheres": Scene(_spheres(scene, 20)),
              "20 half-spaces": Scene(_planes(rng, 20, state.ee_position)),
              "20 boxes": Scene(_primitives(rng, 20, state.ee_position, "box")),
              "20 capsules": Scene(_primitives(rng, 20, state.ee_position, "capsule")),
              "10 spheres + 10 half-spaces": Scene(_spheres(scene, 10) + _planes(rng, 10, state.ee_position))}
    scenes["20 boxes, none penetrating"] = Scene(_separated(proximity, state, rng, 20, state.ee_position, "box"))
    scenes["20 convex meshes, none penetrating"] = Scene(_separated(proximity, state, rng, 20, state.ee_position,
                                                                    "mesh"))
    scenes["20 cylinders, none penetrating"] = Scene(_separated(proximity, state, rng, 20, state.ee_position,
                                                                "cylinder"))
    scenes["20 ellipsoids, none penetrating"] = Scene(_separated(proximity, state, rng, 20, state.ee_position,
                                                                 "ellipsoid"))
    # drawn last, so the scenes above are the ones earlier sessions measured
    scenes["20 capsules, none penetrating"] = Scene(_separated(proximity, state, rng, 20, state.ee_position,
                                                               "capsule"))
    rows = []
    for name, obstacles in scenes.items():
        sample = obstacles.sample(0.0)
        rows.append((f"proximity pass, 7 links x {name}", per_call_us(lambda s=sample: proximity.compute(state, s))))
    print_table("The proximity pass (Python entry, compiled solvers)", rows, "proximity pass, 7 links x 20 spheres")
    links.update(state)
    spheres, boxes = scenes["20 spheres"].sample(0.0).spheres, scenes["20 boxes, none penetrating"].sample(0.0).primitives
    meshes = scenes["20 convex meshes, none penetrating"].sample(0.0).primitives
    cylinders = scenes["20 cylinders, none penetrating"].sample(0.0).primitives
    heads = scenes["20 ellipsoids, none penetrating"].sample(0.0).primitives
    L, K = len(links), 20
    solved, distance, witness, normal = np.zeros((L, K), np.bool_), np.zeros((L, K)), np.zeros((L, K, 3)), np.zeros((L, K, 3))
    records = np.zeros((L, K, PAIR_SIZE))
    joints = links.joint_ids.astype(np.int64)
    rows = [("compiled sphere solve, 7 x 20", per_call_us(lambda: polish_ellipsoid_sphere(
                links.radii, links.rotations, links.centers, spheres.positions, spheres.radii, NEWTON_ITERATIONS, solved,
                distance, witness, normal))),
            ("compiled box solve, 7 x 20 (none penetrating)", per_call_us(lambda: primitive_pairs(
                links.centers, links.rotations, links.radii, joints, boxes.kinds, boxes.sizes, boxes.positions,
                boxes.frames, NEWTON_ITERATIONS, records))),
            ("compiled mesh solve, 7 x 20 (none penetrating)", per_call_us(lambda: primitive_pairs(
                links.centers, links.rotations, links.radii, joints, meshes.kinds, meshes.sizes, meshes.positions,
                meshes.frames, NEWTON_ITERATIONS, records))),
            ("compiled cylinder solve, 7 x 20 (none penetrating)", per_call_us(lambda: primitive_pairs(
                links.centers, links.rotations, links.radii, joints, cylinders.kinds, cylinders.sizes,
                cylinders.positions, cylinders.frames, NEWTON_ITERATIONS, records))),
            ("compiled ellipsoid solve, 7 x 20 (none penetrating)", per_call_us(lambda: primitive_pairs(
                links.centers, links.rotations, links.radii, joints, heads.kinds, heads.sizes, heads.positions,
                heads.frames, NEWTON_ITERATIONS, records)))]
    print_table("The compiled solvers alone (no Python entry)", rows, "compiled sphere solve, 7 x 20")
    box_pair_us = dict(rows)["compiled box solve, 7 x 20 (none penetrating)"] / 140

    model, data = robot.model, robot.model.createData()
    v = state.v.copy()
    rows = [("computeAllTerms", per_call_us(lambda: pin.computeAllTerms(model, data, PANDA_Q, v)))]
    table = Obstacle(HalfSpace(), StaticMotion([0.0, 0.0, 0.0]), "table")
    wall = Obstacle(HalfSpace((-1.0, 0.0, 0.0)), StaticMotion([0.75, 0.0, 0.0]), "wall")
    for name, obstacles in (("10 spheres", _spheres(scene, 10)),
                            ("10 spheres, a table and a wall", _spheres(scene, 10) + [table, wall]),
                            ("10 spheres, a table and 6 boxes", _spheres(scene, 10) + _shelf()),
                            ("10 spheres, a table and 6 boxes as meshes",
                             _spheres(scene, 10) + [Obstacle(ConvexMesh(_corners(o.shape)), o.motion, o.name)
                                                    for o in _shelf()])):
        measure = CollidabilityMeasure(robot, ellipsoids, links=PANDA_ARM_LINKS)
        law = RedundancyController(robot, [Subtask(measure, -0.05)])
        path = MinimumJerkLine(RobotState(robot).update(PANDA_Q, v).ee_position, [0.0, 0.1, 0.0], 2.0)
        ctrl = ReactiveController(robot, law, path, Scene(obstacles), SafetyFilter(robot, ellipsoids))
        assert ctrl.compiled_step() is not None, ctrl.compiled_reason
        calls = [0]

        def step(ctrl=ctrl, calls=calls):  # the same 50 times over and over: the same work in every batch
            calls[0] += 1
            ctrl.compute(1e-3 * (calls[0] % 50), PANDA_Q, v)

        rows.append((f"compute + filter, {name}", per_call_us(step, number=200)))
    print_table("ReactiveController.compute with the safety filter (compiled step)", rows, "computeAllTerms")
    base = dict(rows)
    for name in ("a table and a wall", "a table and 6 boxes", "a table and 6 boxes as meshes"):
        print(f"\nwith {name} / with the spheres alone: "
              f"{base[f'compute + filter, 10 spheres, {name}'] / base['compute + filter, 10 spheres']:.2f}")
    _shared_pass(robot, ellipsoids, scene, v)
    _lookahead_distances(rng)
    _mesh_corners(box_pair_us)
    _ellipsoid_steps()


def _ellipsoid_steps(draws: int = 20_000) -> None:
    """The Newton steps of the ellipsoid-ellipsoid solve (``ellipsoid_support_solve``) over random pairs 1 cm
    apart or more (by coal): semi-axes 2-15 cm and 1-20 cm, turned at random, centres 0.3 m apart at random."""
    rng = np.random.default_rng(5)
    steps, result, request = [], coal.DistanceResult(), coal.DistanceRequest()
    for _ in range(draws):
        radii, b = rng.uniform(0.02, 0.15, 3), rng.uniform(0.01, 0.2, 3)
        rotation = Rotation.random(random_state=rng).as_matrix()
        center = rng.normal(size=3) * 0.3
        result.clear()
        if coal.distance(coal.Ellipsoid(*radii), coal.Transform3s(rotation, center), coal.Ellipsoid(*b),
                         coal.Transform3s(), request, result) < 0.01:
            continue
        sigma = rotation @ np.diag(radii**2) @ rotation.T
        steps.append(ellipsoid_support_solve(sigma, center, np.diag(b**2), np.zeros(3))[1])
    print(f"\nellipsoid_support_solve over {len(steps)} random pairs 1 cm apart or more: "
          f"{np.median(steps):.0f} Newton steps at the median, {max(steps)} at most")


def _shared_pass(robot, ellipsoids, scene, v) -> None:
    """``compute`` with the min-distance measure and the filter, 10 moving spheres, a table and 6
    boxes: the filter's rows reading the measure's pass (each pair solved once a step) against
    the same step with the sharing turned off (the rows solve their pairs again)."""
    from collidability.compiled_loop import StepKernel
    from collidability.measures import MinDistanceMeasure

    rows = []
    share = StepKernel._share_the_pass
    for name, sharing in (("compute + filter + min-distance, pass shared", share),
                          ("compute + filter + min-distance, solved twice", lambda self: None)):
        StepKernel._share_the_pass = sharing  # type: ignore[method-assign]
        try:
            measure = MinDistanceMeasure(robot, ellipsoids)
            law = RedundancyController(robot, [Subtask(measure, -0.05)])
            path = MinimumJerkLine(RobotState(robot).update(PANDA_Q, v).ee_position, [0.0, 0.1, 0.0], 2.0)
            ctrl = ReactiveController(robot, law, path, Scene(_spheres(scene, 10) + _shelf()),
                                      SafetyFilter(robot, ellipsoids))
            assert ctrl.compiled_step() is not None, ctrl.compiled_reason
            calls = [0]

            def step(ctrl=ctrl, calls=calls):
                calls[0] += 1
                ctrl.compute(1e-3 * (calls[0] % 50), PANDA_Q, v)

            rows.append((name, per_call_us(step, number=200)))
        finally:
            StepKernel._share_the_pass = share  # type: ignore[method-assign]
    print_table("One solve per pair and step: the min-distance measure's pass read by the filter", rows,
                "compute + filter + min-distance, solved twice")


def _mesh_corners(box_pair_us: float) -> None:
    """One geodesic-sphere mesh of radius 0.2 m against 7 link ellipsoids placed 0.5 m (apart) and
    0.15 m (through it) from its centre: us per pair, against a box pair of the solve above."""
    import trimesh

    rows = []
    rng = np.random.default_rng(3)
    for subdivisions in (2, 3, 4):
        mesh = ConvexMesh(trimesh.creation.icosphere(subdivisions, 0.2).vertices)
        for label, reach in (("separated", 0.5), ("penetrating", 0.15)):
            centers = rng.normal(size=(7, 3))
            centers *= reach / np.linalg.norm(centers, axis=1, keepdims=True)
            records = np.zeros((7, 1, PAIR_SIZE))
            args = (centers, np.tile(np.eye(3), (7, 1, 1)), np.tile([0.06, 0.05, 0.1], (7, 1)), np.ones(7, np.int64),
                    np.array([2]), mesh.packed()[None].copy(), np.zeros((1, 3)), np.eye(3)[None].copy(),
                    NEWTON_ITERATIONS, records)
            rows.append((f"{len(mesh.vertices)} corners, {label}, per pair", per_call_us(lambda a=args: primitive_pairs(*a)) / 7))
    rows.insert(0, ("a box pair (the 20-box solve above / 140)", box_pair_us))
    print_table("The compiled mesh solve by corner count", rows, "a box pair (the 20-box solve above / 140)")


def _lookahead_distances(rng) -> None:
    """The bundled shelf scene's look-ahead (the Panda's moving links), timed on its own."""
    from collidability.experiment.config import bundled_configs, load_config
    from collidability.experiment.run import build_experiment

    path = next(p for p in bundled_configs() if p.stem == "panda_shelf")
    supervisor = build_experiment(load_config(path), lookahead=True).simulator.reactive.lookahead
    qs = np.array([PANDA_Q + 0.01 * k for k in range(50)])
    times = np.linspace(0.0, 0.5, len(qs))
    moving = Scene([Obstacle(Box((0.1, 0.2, 0.1)), UniformMotion([0.5, 0.9, 0.4], [0.0, -0.3, 0.0]), "box"),
                    Obstacle(Capsule(0.03, 0.3), UniformMotion([0.4, -0.9, 0.5], [0.1, 0.2, 0.0]), "pole"),
                    Obstacle(ConvexMesh(rng.uniform(-0.05, 0.05, (12, 3))), UniformMotion([0.3, 0.6, 1.2], [0.0, 0.0, -0.2]),
                             "rock")])
    assert supervisor._shape_distances_per_pose(qs, times, moving).min() > 0  # nothing penetrates: no pose left
    rows = [("proximity pass pose by pose, 50 poses x 3 shapes",
             per_call_us(lambda: supervisor._shape_distances_per_pose(qs, times, moving))),
            ("one compiled call, 50 poses x 3 shapes", per_call_us(lambda: supervisor._shape_distances(qs, times, moving)))]
    print_table("The look-ahead's distances to moving shapes", rows, "proximity pass pose by pose, 50 poses x 3 shapes")


if __name__ == "__main__":
    main()
