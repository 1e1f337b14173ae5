"""The collidability measure's nearest-point reading of half-spaces, boxes, capsules, cylinders, ellipsoids and meshes
(docs/reading.md): known answers, finite differences, spheres bit for bit, compiled = numpy."""

import numpy as np
import pinocchio as pin
import pytest
from conftest import random_q

from collidability.geometry._hull_kernel import HULL_WORK_ROWS
from collidability.measures import CollidabilityMeasure, SceneSample, pair_collidability
from collidability.measures._collidability_kernel import nearest_shape_point
from collidability.measures._collidability_numpy import nearest_shape_points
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
from collidability.proximity import LinkEllipsoids
from collidability.state import RobotState


def _sample(obstacles, t=0.0, task_velocity=None, robot=None):
    sample = Scene(obstacles).sample(t)
    velocity = np.zeros(robot.task_dim) if task_velocity is None else task_velocity
    return SceneSample.trusted(t, sample, velocity)


def test_nearest_points_by_hand():
    R = pin.rpy.rpyToMatrix(0.0, 0.0, np.pi / 2)  # the box's x along the world's y
    obstacles = [Obstacle(HalfSpace([0, 0, 1]), StaticMotion([0, 0, 0.2]), "floor"),
                 Obstacle(Box((0.4, 0.2, 0.1)), StaticMotion([1, 0, 0], R), "box"),
                 Obstacle(Capsule(0.05, 0.6), StaticMotion([0, 2, 0]), "pole")]
    sample = Scene(obstacles).sample(0.0)
    centers = np.array([[0.3, -0.1, 0.9],    # above the floor; beyond the box's corner region
                        [1.0, 0.1, 0.0],     # inside the box
                        [0.0, 2.5, 0.1]])    # beside the pole, within its axis
    points, projectors, radii, velocities, spins = nearest_shape_points(centers, sample.half_spaces, sample.primitives)
    # the floor: the foot of the centre, free in x and y
    np.testing.assert_allclose(points[0, 0], [0.3, -0.1, 0.2])
    np.testing.assert_allclose(projectors[0, 0], np.diag([1.0, 1.0, 0.0]))
    # the box spans x in [0.9, 1.1], y in [-0.2, 0.2], z in [-0.05, 0.05]: clamped on x and z, free in y
    np.testing.assert_allclose(points[0, 1], [0.9, -0.1, 0.05], atol=1e-15)
    np.testing.assert_allclose(projectors[0, 1], np.diag([0.0, 1.0, 0.0]), atol=1e-15)
    # inside the box: the centre itself, free everywhere
    np.testing.assert_allclose(points[1, 1], centers[1], atol=1e-15)
    np.testing.assert_allclose(projectors[1, 1], np.eye(3), atol=1e-15)
    # the pole's axis point at the centre's height, free along z; its radius
    np.testing.assert_allclose(points[2, 2], [0.0, 2.0, 0.1], atol=1e-15)
    np.testing.assert_allclose(projectors[2, 2], np.diag([0.0, 0.0, 1.0]), atol=1e-15)
    np.testing.assert_array_equal(radii, [0.0, 0.0, 0.05])
    np.testing.assert_array_equal(velocities, np.zeros((3, 3, 3)))
    np.testing.assert_array_equal(spins, np.zeros((3, 3)))
    # the compiled point equals its numpy reference
    half_spaces, primitives = sample.half_spaces, sample.primitives
    point, projector, work = np.zeros(3), np.zeros((3, 3)), np.zeros((HULL_WORK_ROWS + 3, 4))
    for li, center in enumerate(centers):
        rho = nearest_shape_point(center, -1, half_spaces.normals[0], half_spaces.offsets[0], np.zeros(3),
                                  np.zeros(3), np.zeros((3, 3)), point, projector, work)
        assert rho == 0.0
        np.testing.assert_allclose(point, points[li, 0], atol=1e-15)
        np.testing.assert_allclose(projector, projectors[li, 0], atol=1e-15)
        for p in range(2):
            rho = nearest_shape_point(center, primitives.kinds[p], np.zeros(3), 0.0, primitives.sizes[p],
                                      primitives.positions[p], primitives.frames[p], point, projector, work)
            assert rho == radii[1 + p]
            np.testing.assert_allclose(point, points[li, 1 + p], atol=1e-15)
            np.testing.assert_allclose(projector, projectors[li, 1 + p], atol=1e-15)


def _compiled_point_matches(primitives, centers, points, projectors, atol, derivative_atol):
    """The compiled nearest point and its ``d point / d center`` of the block's first shape equal
    the numpy ones (to ``atol`` and ``derivative_atol``), and the derivative equals central
    differences of the compiled point."""
    point, projector, work = np.zeros(3), np.zeros((3, 3)), np.zeros((HULL_WORK_ROWS + 3, 4))

    def compiled(center):
        nearest_shape_point(center, primitives.kinds[0], np.zeros(3), 0.0, primitives.sizes[0],
                            primitives.positions[0], primitives.frames[0], point, projector, work)
        return point.copy(), projector.copy()

    for li, center in enumerate(centers):
        at, jacobian = compiled(center)
        np.testing.assert_allclose(at, points[li, 0], atol=atol)
        np.testing.assert_allclose(jacobian, projectors[li, 0], atol=derivative_atol)
        step = 1e-6
        columns = [(compiled(center + step * e)[0] - compiled(center - step * e)[0]) / (2 * step) for e in np.eye(3)]
        np.testing.assert_allclose(np.column_stack(columns), jacobian, atol=1e-8)


def test_a_cylinders_nearest_points_by_hand_and_their_derivative():
    """A cylinder of radius 0.1 and length 0.4 along the world's x: beside its side, past a cap,
    past a rim and inside; the compiled points equal the numpy ones, and ``d point / d center``
    equals central differences of the point."""
    R = pin.rpy.rpyToMatrix(0.0, np.pi / 2, 0.0)  # its z along the world's x
    sample = Scene([Obstacle(Cylinder(0.1, 0.4), StaticMotion([0, 0, 1], R), "can")]).sample(0.0)
    centers = np.array([[0.1, 0.3, 1.4],    # beside the side: rho = 0.5
                        [0.5, 0.05, 1.0],   # past the cap at x = 0.2, within the radius
                        [0.5, 0.0, 1.3],    # past the rim
                        [0.0, 0.02, 1.03]])  # inside
    points, projectors, radii, _, _ = nearest_shape_points(centers, sample.half_spaces, sample.primitives)
    side = np.array([0.3, 0.4]) / 0.5
    np.testing.assert_allclose(points[0, 0], [0.1, 0.1 * side[0], 1.0 + 0.1 * side[1]], atol=1e-15)
    np.testing.assert_allclose(points[1, 0], [0.2, 0.05, 1.0], atol=1e-15)
    np.testing.assert_allclose(points[2, 0], [0.2, 0.0, 1.1], atol=1e-15)
    np.testing.assert_allclose(points[3, 0], centers[3], atol=1e-15)
    np.testing.assert_allclose(projectors[3, 0], np.eye(3), atol=1e-15)
    assert radii.tolist() == [0.0]
    _compiled_point_matches(sample.primitives, centers, points, projectors, atol=1e-15, derivative_atol=1e-15)


def test_an_ellipsoids_nearest_points_by_hand_and_their_derivative():
    """An ellipsoid of semi-axes (0.3, 0.2, 0.1) turned a quarter about z: beyond its vertices (the
    vertex, and the derivative known in closed form: 0 along the normal, ``r / (r + dist)`` across
    it with ``r`` the curvature radius there), off its axes (on the surface, the normal through
    the centre) and inside; the compiled points equal the numpy ones, and ``d point / d center``
    equals central differences of the point."""
    R = pin.rpy.rpyToMatrix(0.0, 0.0, np.pi / 2)  # its x along the world's y
    axes = np.array([0.3, 0.2, 0.1])
    sample = Scene([Obstacle(SolidEllipsoid(tuple(axes)), StaticMotion([0, 0, 1], R), "head")]).sample(0.0)
    centers = np.array([[0.0, 0.7, 1.0],     # beyond the x vertex (world y), 0.4 away
                        [0.0, 0.0, 1.5],     # beyond the z vertex, 0.4 away
                        [0.25, -0.4, 1.2],   # off the axes
                        [0.01, 0.05, 1.02]])  # inside
    points, projectors, radii, _, _ = nearest_shape_points(centers, sample.half_spaces, sample.primitives)
    np.testing.assert_allclose(points[0, 0], [0.0, 0.3, 1.0], atol=1e-12)
    np.testing.assert_allclose(points[1, 0], [0.0, 0.0, 1.1], atol=1e-12)
    # at the x vertex the curvature radii are b^2 / a (across y, world -x) and c^2 / a (across z)
    np.testing.assert_allclose(projectors[0, 0], np.diag([(0.04 / 0.3) / (0.04 / 0.3 + 0.4), 0.0,
                                                          (0.01 / 0.3) / (0.01 / 0.3 + 0.4)]), atol=1e-12)
    local = R.T @ (points[2, 0] - [0, 0, 1])
    assert np.sum(local ** 2 / axes ** 2) == pytest.approx(1.0, abs=1e-12)
    normal = local / axes ** 2
    offset = R.T @ (centers[2] - points[2, 0])
    np.testing.assert_allclose(np.cross(offset, normal), 0.0, atol=1e-12)  # the centre on the normal
    np.testing.assert_allclose(points[3, 0], centers[3], atol=1e-15)
    np.testing.assert_allclose(projectors[3, 0], np.eye(3), atol=1e-15)
    assert radii.tolist() == [0.0]
    _compiled_point_matches(sample.primitives, centers, points, projectors, atol=1e-12, derivative_atol=1e-10)


def _at_rest(robot, ellipsoids, link: str):
    """The arm at rest in its neutral pose: its state, the measure, the placed link ellipsoids and
    ``link``'s row."""
    state = RobotState(robot).update(robot.neutral(), np.zeros(robot.nv))
    links = LinkEllipsoids(robot, ellipsoids)
    links.update(state)
    return state, CollidabilityMeasure(robot, ellipsoids), links, links.names.index(link)


def test_a_capsule_reads_as_the_sphere_of_its_axis(panda, panda_ellipsoids):
    """Beside the capsule's side, its c_ij is the sphere's at the axis point level with the centre."""
    state, measure, links, li = _at_rest(panda, panda_ellipsoids, "panda_link4")
    center, rotation, radii = links.centers[li], links.rotations[li], links.radii[li]
    axis_point = center + np.array([0.0, 0.35, 0.0])
    capsule = Obstacle(Capsule(0.04, 0.5), UniformMotion(axis_point + [0, 0, 0.1], [0.0, -0.4, 0.0]), "pole")
    detail = measure.evaluate_detailed(state, _sample([capsule], robot=panda))
    link_velocity = state.link_jacobians(links.joint_ids)[li, :3] @ np.zeros(panda.nv)
    expected = pair_collidability(center, rotation, radii, axis_point, 0.04, np.array([0.0, -0.4, 0.0]) - link_velocity)
    assert detail.pair_values[li, 0] == pytest.approx(expected, rel=1e-12)
    assert detail.pair_values[li, 0] > 0


def test_spheres_read_the_same_bit_for_bit(panda, panda_ellipsoids):
    rng = np.random.default_rng(4)
    state = RobotState(panda).update(random_q(panda, rng), np.zeros(panda.nv))
    ee = state.ee_position
    spheres = [SphereObstacle(0.08, UniformMotion(ee + rng.normal(size=3) * 0.4, rng.normal(size=3)), f"s{i}")
               for i in range(3)]
    shapes = [Obstacle(Box((0.3, 0.2, 0.1)), UniformMotion(ee + [0.3, 0.2, -0.3], [0.0, -0.2, 0.1]), "box"),
              Obstacle(HalfSpace([0, 0, 1]), StaticMotion([0, 0, -0.05]), "floor")]
    task_velocity = rng.normal(size=panda.task_dim)
    with_shapes = _sample(spheres + shapes, task_velocity=task_velocity, robot=panda)
    alone = _sample(spheres, task_velocity=task_velocity, robot=panda)
    for backend in ("numba", "numpy"):
        reading = CollidabilityMeasure(panda, panda_ellipsoids, backend=backend).evaluate_detailed(state, with_shapes)
        spheres_only = CollidabilityMeasure(panda, panda_ellipsoids, backend=backend).evaluate_detailed(state, alone)
        np.testing.assert_array_equal(reading.pair_values[:, :3], spheres_only.pair_values)
        assert reading.pair_values.shape == (len(spheres_only.pair_values), 5)
        assert np.any(reading.pair_values[:, 3:] > 0)
        left = CollidabilityMeasure(panda, panda_ellipsoids, backend=backend, shape_reading="spheres")
        ignored = left.evaluate_detailed(state, with_shapes)
        assert ignored.value == spheres_only.value
        np.testing.assert_array_equal(ignored.gradient, spheres_only.gradient)


def _random_shape_scene(robot, state, rng, turning=False):
    """A box, a capsule, a half-space, a convex mesh, a cylinder and an ellipsoid near the hand
    (``turning``: all of them turn at random constant rates too; the turning half-space packs as
    a primitive)."""
    ee = state.ee_position
    R = pin.exp3(rng.normal(size=3))
    normal = rng.normal(size=3)
    normal /= np.linalg.norm(normal)
    obstacles = [
        SphereObstacle(0.06, UniformMotion(ee + rng.normal(size=3) * 0.4, rng.normal(size=3)), "ball"),
        Obstacle(Box(rng.uniform(0.05, 0.4, 3)), UniformMotion(ee + rng.normal(size=3) * 0.4, rng.normal(size=3),
                                                              start_rotation_world=R), "box"),
        Obstacle(Capsule(0.05, 0.3), UniformMotion(ee + rng.normal(size=3) * 0.4, rng.normal(size=3),
                                                   start_rotation_world=R.T), "pole"),
        Obstacle(HalfSpace(normal), UniformMotion(ee - 0.6 * normal, rng.normal(size=3)), "wall"),
        Obstacle(ConvexMesh(rng.normal(size=(12, 3)) * 0.1), UniformMotion(ee + rng.normal(size=3) * 0.4,
                                                                           rng.normal(size=3)), "rock"),
        Obstacle(Cylinder(0.06, 0.3), UniformMotion(ee + rng.normal(size=3) * 0.4, rng.normal(size=3),
                                                    start_rotation_world=R), "can"),
        Obstacle(SolidEllipsoid((0.15, 0.1, 0.06)), UniformMotion(ee + rng.normal(size=3) * 0.4, rng.normal(size=3),
                                                                  start_rotation_world=R.T), "head")]
    if turning:
        obstacles = [Obstacle(o.shape, UniformMotion(o.motion.start_world, o.motion.velocity_world,
                                                     angular_velocity_world=rng.normal(size=3) * 2.0,
                                                     start_rotation_world=o.motion.start_rotation_world), o.name)
                     if o.name in ("box", "pole", "wall", "rock", "can", "head") else o for o in obstacles]
    return obstacles


def _reading_state(measure, state, scene):
    """The branches and which directions each shape's point is free in (a change is a kink)."""
    detail = measure.evaluate_detailed(state, scene)
    _, projectors, _, _, _ = nearest_shape_points(measure.links.centers, scene.half_spaces, scene.primitives)
    return np.concatenate([detail.branches.ravel(), np.round(np.trace(projectors, axis1=2, axis2=3)).ravel()])


@pytest.mark.parametrize("turning", [False, True])
@pytest.mark.parametrize("backend", ["numba", "numpy"])
@pytest.mark.parametrize("arm", ["panda", "xarm7"])
def test_gradient_matches_finite_differences(arm, backend, turning, panda, panda_ellipsoids, xarm7, xarm7_ellipsoids):
    robot, ellipsoids = (panda, panda_ellipsoids) if arm == "panda" else (xarm7, xarm7_ellipsoids)
    rng = np.random.default_rng(21)
    measure = CollidabilityMeasure(robot, ellipsoids, backend=backend)
    other = RobotState(robot)  # the differences on a separate Data
    h, margin, checked = 1e-6, 1e-3, 0
    for _ in range(16):
        q = random_q(robot, rng)
        state = RobotState(robot).update(q, np.zeros(robot.nv))
        if state.damped:
            continue
        scene = _sample(_random_shape_scene(robot, state, rng, turning), t=0.3,
                        task_velocity=rng.normal(size=robot.task_dim), robot=robot)
        result = measure.evaluate(state, scene)
        base = _reading_state(measure, state, scene)
        fd, kink = np.zeros(robot.nv), False
        for k in range(robot.nv):
            dq = np.zeros(robot.nv)
            dq[k] = 1.0
            for s in (margin, -margin):
                kink |= not np.array_equal(_reading_state(measure, other.update(pin.integrate(robot.model, q, s * dq),
                                                                                np.zeros(robot.nv)), scene), base)
            plus = measure.evaluate(other.update(pin.integrate(robot.model, q, h * dq), np.zeros(robot.nv)), scene)
            minus = measure.evaluate(other.update(pin.integrate(robot.model, q, -h * dq), np.zeros(robot.nv)), scene)
            fd[k] = (plus.value - minus.value) / (2 * h)
        if kink:
            continue
        error = np.linalg.norm(fd - result.gradient) / max(np.linalg.norm(fd), 1e-9)
        assert error < 1e-5, f"relative gradient error {error:.2e}"
        checked += 1
    assert checked >= 5


@pytest.mark.parametrize("turning", [False, True])
def test_compiled_equals_numpy_and_the_mount_reads_nothing(turning, panda, panda_ellipsoids):
    rng = np.random.default_rng(8)
    compiled, reference = (CollidabilityMeasure(panda, panda_ellipsoids, backend=b) for b in ("numba", "numpy"))
    mesh_read = cylinder_read = ellipsoid_read = 0
    for _ in range(16):
        state = RobotState(panda).update(random_q(panda, rng), np.zeros(panda.nv))
        scene = _sample(_random_shape_scene(panda, state, rng, turning), t=0.2,
                        task_velocity=rng.normal(size=panda.task_dim), robot=panda)
        a, b = compiled.evaluate_detailed(state, scene), reference.evaluate_detailed(state, scene)
        assert a.value == pytest.approx(b.value, rel=1e-12)
        np.testing.assert_allclose(a.gradient, b.gradient, rtol=1e-10, atol=1e-10 * np.abs(b.gradient).max())
        np.testing.assert_array_equal(a.branches, b.branches)
        mount = compiled.links.joint_ids == 0
        assert not np.any(a.pair_values[mount][:, 1:]), "a link on the base and a shape are the mount"
        mesh_read += int(np.any(a.pair_values[:, -3] > 0))  # the mesh, the cylinder, the ellipsoid: the last columns
        cylinder_read += int(np.any(a.pair_values[:, -2] > 0))
        ellipsoid_read += int(np.any(a.pair_values[:, -1] > 0))
    assert mesh_read >= 5 and cylinder_read >= 5 and ellipsoid_read >= 5


def test_a_box_moving_away_contributes_less(panda, panda_ellipsoids):
    state, measure, links, li = _at_rest(panda, panda_ellipsoids, "panda_link5")
    start = links.centers[li] + np.array([0.0, 0.45, 0.0])
    box = Box((0.2, 0.2, 0.2))
    towards = measure.evaluate_detailed(state, _sample([Obstacle(box, UniformMotion(start, [0, -0.5, 0]))], robot=panda))
    away = measure.evaluate_detailed(state, _sample([Obstacle(box, UniformMotion(start, [0, 0.5, 0]))], robot=panda))
    assert towards.pair_values[li, 0] > 0
    assert away.pair_values[li, 0] < 0.05 * towards.pair_values[li, 0]
    # a centre inside the box: the flat deepest value, flagged
    inside = measure.evaluate_detailed(state, _sample([Obstacle(box, StaticMotion(links.centers[li]))], robot=panda))
    assert inside.branches[li, 0] == 3 and measure.penetration
    assert inside.pair_values[li, 0] == pytest.approx(2 / 0.01 + links.radii[li].min() / 0.01**2)
