"""Half-space obstacles (floors, walls, table tops): the shape, its distances against coal and
by hand, its barrier rows against central differences, and a run that keeps off a table."""

import coal
import numpy as np
import pinocchio as pin
import pytest
from conftest import bundled_config_data, random_q
from test_proximity import coal_link_shapes
from test_safety import central_differences

from collidability.control.half_space_barrier import half_space_rows
from collidability.control.safety import SafetyFilter
from collidability.errors import CollidabilityError
from collidability.geometry import Ellipsoid
from collidability.geometry._primitive_kernel import HALF_SPACE
from collidability.measures import SceneSample
from collidability.obstacles import HalfSpace, Obstacle, Scene, SphereObstacle, StaticMotion, UniformMotion
from collidability.proximity import LinkEllipsoids, ProximityPass, distance_request
from collidability.state import RobotState

I3 = np.eye(3)


def test_a_half_space_normalises_its_normal_and_refuses_a_zero_one():
    assert HalfSpace((0.0, 0.0, 2.0)).normal == (0.0, 0.0, 1.0)
    assert HalfSpace((3.0, 0.0, 4.0)).normal == pytest.approx((0.6, 0.0, 0.8), abs=1e-15)
    assert HalfSpace().bounding_radius == np.inf
    with pytest.raises(CollidabilityError, match="normal must be a nonzero finite 3-vector"):
        HalfSpace((0.0, 0.0, 0.0))
    spinning = Scene([Obstacle(HalfSpace((1.0, 0.0, 0.0)), UniformMotion(np.zeros(3), np.zeros(3),
                                                                          angular_velocity_world=[0, 0, 1.0]), "spinning"),
                      Obstacle(HalfSpace(), UniformMotion(np.zeros(3), [0.0, 0.0, 0.1]), "rising")])
    assert spinning.block_counts == (0, 1, 1)  # the turning one in the primitive block, its normal in its frame
    sample = spinning.sample(np.pi / 2)
    assert sample.primitives.kinds.tolist() == [HALF_SPACE] and sample.primitives.indices.tolist() == [0]
    assert np.allclose(sample.primitives.sizes[0, :3], [1.0, 0.0, 0.0])
    assert np.allclose(sample.primitives.frames[0] @ [1.0, 0.0, 0.0], [0.0, 1.0, 0.0])  # turned a quarter about z
    assert sample.half_spaces.indices.tolist() == [1]


def test_the_scene_packs_half_spaces_with_their_world_normal_and_offset():
    """A wall facing -x at x = 1 (normal (-1, 0, 0) in its frame), and one given by a rotated
    frame: n = R n_local, b = n . origin; a translating floor's offset moves at n . v."""
    wall = Obstacle(HalfSpace((-1.0, 0.0, 0.0)), StaticMotion([1.0, 0.3, 0.0]), "wall")
    tilted = Obstacle(HalfSpace(), StaticMotion([0.0, 0.0, 0.2], pin.rpy.rpyToMatrix(0.0, np.pi / 2, 0.0)), "tilted")
    rising = Obstacle(HalfSpace(), UniformMotion([0.0, 0.0, 0.1], [0.5, 0.0, 0.2]), "rising")
    scene = Scene([SphereObstacle(0.1, StaticMotion(np.zeros(3))), wall, tilted, rising])
    assert scene.kinds == {"sphere", "half_space"}
    sample = scene.sample(2.0)
    planes = sample.half_spaces
    assert np.array_equal(planes.indices, [1, 2, 3]) and np.array_equal(sample.spheres.indices, [0])
    assert np.allclose(planes.normals, [[-1, 0, 0], [1, 0, 0], [0, 0, 1]], atol=1e-15)
    assert np.allclose(planes.offsets, [-1.0, 0.0, 0.1 + 0.2 * 2.0], atol=1e-15)
    assert np.allclose(planes.velocities[2], [0.5, 0.0, 0.2])
    grid = scene.sample_grid([0.0, 2.0])
    assert np.allclose(grid.half_spaces.offsets[1], planes.offsets, atol=1e-15)


def _link_set(robot, ellipsoids):
    return LinkEllipsoids(robot, ellipsoids)


def test_a_ball_above_a_floor_is_its_height_less_its_radius(panda):
    """A ball link of 0.1 m at height z over the floor z = 0.05: d = z - 0.15, the deepest point
    straight below the centre, its projection on the floor the obstacle's witness."""
    names = [link.name for link in panda.moving_links]
    links = LinkEllipsoids(panda, {n: Ellipsoid(np.zeros(3), I3, np.full(3, 0.1)) for n in names}, names)
    state = RobotState(panda).update(random_q(panda, np.random.default_rng(70)), np.zeros(panda.nv))
    scene = Scene([Obstacle(HalfSpace(), StaticMotion([0.0, 0.0, 0.05]), "floor")])
    out = ProximityPass(panda, links).compute(state, scene.sample(0.0))
    z = links.centers[:, 2]
    assert np.allclose(out.distance[:, 0], z - 0.15, atol=1e-14)
    assert np.allclose(out.witness_link[:, 0], links.centers - [0.0, 0.0, 0.1], atol=1e-14)
    assert np.allclose(out.witness_obstacle[:, 0, 2], 0.05, atol=1e-14)
    assert np.allclose(out.normal[:, 0], [0.0, 0.0, -1.0])


@pytest.mark.parametrize("geometry", ["ellipsoid", "collision"])
def test_half_space_distances_equal_coal_separated_and_penetrating(geometry, panda, panda_ellipsoids):
    """Random poses and random planes through the arm's workspace: every link's signed distance
    to each half-space as coal's one-sided Halfspace gives it, within 1e-6 m."""
    rng = np.random.default_rng(71)
    links = _link_set(panda, panda_ellipsoids)
    proximity = ProximityPass(panda, links, geometry)
    request, result = distance_request(), coal.DistanceResult()
    inside = outside = 0
    for _ in range(20):
        state = RobotState(panda).update(random_q(panda, rng), np.zeros(panda.nv))
        normals = rng.normal(size=(3, 3))
        normals /= np.linalg.norm(normals, axis=1, keepdims=True)
        points = state.ee_position + rng.normal(size=(3, 3)) * 0.3
        scene = Scene([Obstacle(HalfSpace(tuple(n)), StaticMotion(p), f"plane{i}")
                       for i, (n, p) in enumerate(zip(normals, points))])
        out = proximity.compute(state, scene.sample(0.0))
        for li in range(len(links)):
            placed = coal_link_shapes(panda, links, state, li, geometry)
            for k in range(3):
                plane = coal.Halfspace(normals[k], float(normals[k] @ points[k]))
                best = np.inf
                for shape, tf in placed:
                    result.clear()
                    best = min(best, coal.distance(shape, tf, plane, coal.Transform3s(), request, result))
                assert out.distance[li, k] == pytest.approx(best, abs=1e-6)
                inside += best < 0
                outside += best > 0
    assert inside > 20 and outside > 20


def _moving_floor_scene(robot, rng):
    """q(t) = q0 (+) (v t + a t^2 / 2) and two half-spaces translating with constant acceleration."""
    q0, v, a = random_q(robot, rng, 1.2), rng.normal(size=robot.nv), rng.normal(size=robot.nv) * 3.0
    state = RobotState(robot).update(q0, v)
    normals = rng.normal(size=(2, 3))
    normals /= np.linalg.norm(normals, axis=1, keepdims=True)
    p0 = state.ee_position + rng.normal(size=(2, 3)) * 0.3
    vo, ao = rng.normal(size=(2, 3)), rng.normal(size=(2, 3))

    def at(t):  # a fresh Data each time
        q = pin.integrate(robot.model, q0, v * t + 0.5 * a * t * t)
        st = RobotState(robot).update(q, v + a * t)
        scene = Scene([Obstacle(HalfSpace(tuple(n)), UniformMotion(p + (vk + 0.5 * ak * t) * t, vk + ak * t, t0=t),
                                f"p{i}")
                       for i, (n, p, vk, ak) in enumerate(zip(normals, p0, vo, ao))])
        sample = scene.sample(t)
        sample.half_spaces.accelerations[:] = ao  # the uniform motion's snapshot, with its acceleration
        return st, SceneSample.trusted(t, sample, np.zeros(robot.task_dim))

    return at, a


@pytest.mark.parametrize("name", ["panda", "xarm7"])
def test_half_space_barrier_derivatives_match_central_differences(name, panda, panda_ellipsoids, xarm7,
                                                                  xarm7_ellipsoids):
    """hdot and hddot = drift + jacobian qddot against central differences of h, separated and
    penetrating (the closed form is smooth everywhere)."""
    robot, ell = (panda, panda_ellipsoids) if name == "panda" else (xarm7, xarm7_ellipsoids)
    filt = SafetyFilter(robot, ell)
    rng = np.random.default_rng(72)
    eps = 1e-4
    checked = 0
    for _ in range(8):
        at, a = _moving_floor_scene(robot, rng)

        def rows_at(t, at=at):
            state, scene = at(t)
            filt.links.update(state)
            return half_space_rows(filt, state, scene, select=False)[0]

        rows = rows_at(0.0)
        _, hdot_fd, hddot_fd = central_differences(lambda t, rows_at=rows_at: rows_at(t).h, eps)
        scale = 1.0 + np.abs(hddot_fd)
        assert np.allclose(rows.hdot, hdot_fd, rtol=1e-6, atol=1e-6)
        assert np.all(np.abs(rows.drift + rows.jacobian @ a - hddot_fd) <= 1e-4 * scale)
        checked += len(rows.h)
    assert checked >= 8 * 2 * 6


def test_the_filter_keeps_a_link_off_a_floor_it_would_hit(panda, panda_ellipsoids):
    """Hand down (a ready pose), at rest 3 cm above a floor: a nominal torque that drives the hand
    down at 5 m/s^2 breaks the floor's rows; the filter acts, a link-obstacle row binds, and every
    floor row holds."""
    filt = SafetyFilter(panda, panda_ellipsoids)
    ready = np.array([0.0, 0.6, 0.0, -2.0, 0.0, 2.6, 0.785])
    state = RobotState(panda).update(ready, np.zeros(panda.nv))
    at_zero = Scene([Obstacle(HalfSpace(), StaticMotion(np.zeros(3)), "floor")])
    filt.links.update(state)
    moving = filt.constants.moving
    lowest = float(ProximityPass(panda, filt.links).compute(state, at_zero.sample(0.0)).distance[moving].min())
    floor = Scene([Obstacle(HalfSpace(), StaticMotion([0.0, 0.0, lowest - 0.03]), "floor")])
    scene = SceneSample.trusted(0.0, floor.sample(0.0), np.zeros(panda.task_dim))
    J = panda.task.jacobian(state)
    tau_down = state.N + state.M @ (np.linalg.pinv(J) @ np.array([0.0, 0.0, -5.0]))
    record = filt.filter(state, scene, tau_down, keep_task=False)
    assert record.intervened and record.active_rows[0] >= 1
    assert record.min_obstacle_distance == pytest.approx(0.03, abs=1e-12)
    qddot = np.linalg.solve(state.M, record.tau - state.N)
    filt.links.update(state)
    rows, _ = half_space_rows(filt, state, scene, select=False)
    assert np.all(rows.jacobian @ qddot >= rows.lower - 1e-6 * (1 + np.abs(rows.lower)))
    unfiltered = np.linalg.solve(state.M, tau_down - state.N)
    assert np.any(rows.jacobian @ unfiltered < rows.lower - 1e-3)


def _table_config(**changes):
    return bundled_config_data("panda_table", **changes)


def test_the_yaml_takes_shapes_with_poses_and_keeps_the_sphere_short_form():
    from collidability.errors import ConfigError
    from collidability.experiment.run import build_obstacles

    data, parse = _table_config()
    data["obstacles"] += [
        {"name": "ramp", "shape": {"type": "half_space"}, "pose": {"position": [0, 0, -0.5], "rpy": [0.3, 0, 0]}},
        {"name": "side", "shape": {"type": "half_space", "normal": [0, 0, 2]},
         "pose": {"position": [0, -1, 0], "quaternion": [0.7071067811865476, 0, 0, 0.7071067811865476]}},
        {"name": "ball", "shape": {"type": "sphere", "radius": 0.05}, "motion": {"type": "static", "position": [2, 2, 2]}},
        {"name": "crate", "shape": {"type": "box", "size": [0.1, 0.2, 0.3]},
         "motion": {"type": "uniform", "start": [1, 1, 1], "velocity": [0, 0.5, 0], "quaternion": [0, 0, 1, 1]}},
    ]
    scene = build_obstacles(parse(data, "t.yaml"))
    assert scene.names == ["obstacle_a", "obstacle_b", "table", "wall", "ramp", "side", "ball", "crate"]
    crate = scene.sample(2.0).primitives  # a uniform motion keeps the orientation it is given
    assert np.allclose(crate.frames[0], pin.rpy.rpyToMatrix(0, 0, np.pi / 2), atol=1e-12)
    assert np.allclose(crate.positions[0], [1, 2, 1]) and np.allclose(crate.velocities[0], [0, 0.5, 0])
    planes = scene.sample(0.0).half_spaces
    assert np.array_equal(planes.indices, [2, 3, 4, 5])
    assert np.allclose(planes.normals[:2], [[0, 0, 1], [-1, 0, 0]], atol=1e-15)
    assert np.allclose(planes.normals[2], pin.rpy.rpyToMatrix(0.3, 0, 0) @ [0, 0, 1], atol=1e-15)
    assert np.allclose(planes.normals[3], [0, -1, 0], atol=1e-12)  # +z turned 90 deg about x
    assert np.allclose(planes.offsets[3], 1.0, atol=1e-12)
    assert np.allclose(scene.radii, [0.06, 0.06, 0.05])
    bad = [({"radius": 0.1, "shape": {"type": "sphere", "radius": 0.1}, "motion": {"type": "static", "position": [0, 0, 1]}},
            "give radius or shape, not both"),
           ({"motion": {"type": "static", "position": [0, 0, 1]}}, "give the sphere's radius"),
           ({"shape": {"type": "half_space"}}, "give a motion"),
           ({"shape": {"type": "half_space"}, "pose": {"position": [0, 0, 0]},
             "motion": {"type": "static", "position": [0, 0, 0]}}, "give motion or pose, not both"),
           ({"shape": {"type": "half_space"}, "pose": {"position": [0, 0, 0], "rpy": [0, 0, 0],
                                                        "quaternion": [0, 0, 0, 1]}}, "rpy or as quaternion"),
           ({"shape": {"type": "half_space", "normal": [0, 0, 0]}, "pose": {"position": [0, 0, 0]}}, "nonzero vector"),
           ({"shape": {"type": "box", "size": [1, 1, 1]}, "motion": {"type": "uniform", "start": [0, 0, 0],
                                                                  "velocity": [0, 0, 0], "rpy": [0, 0, 0],
                                                                  "quaternion": [0, 0, 0, 1]}}, "rpy or as quaternion"),
           ({"shape": {"type": "torus", "size": [1, 1, 1]}, "pose": {"position": [0, 0, 0]}},
            "'sphere', 'half_space', 'box', 'capsule'")]
    for obstacle, message in bad:
        data, parse = _table_config()
        data["obstacles"] = [{"name": "x", **obstacle}]
        with pytest.raises(ConfigError, match=message):
            parse(data, "t.yaml")


def test_a_table_the_arm_stands_on_is_its_mount_and_one_it_starts_in_is_refused():
    from collidability.errors import ObstacleInsideLink
    from collidability.experiment.run import build_experiment

    data, parse = _table_config()
    build_experiment(parse(data, "t.yaml"))  # the base on the table top: its mount, allowed
    data["obstacles"][2]["pose"]["position"] = [0.0, 0.0, 0.3]  # through the arm
    with pytest.raises(ObstacleInsideLink, match="obstacle 'table'.*move its plane below the arm"):
        build_experiment(parse(data, "t.yaml"))


def test_live_spheres_keep_the_scenes_half_spaces(panda, panda_ellipsoids):
    """set_obstacles replaces the spheres; the table stays in the step's sample and the filter
    still keeps the arm off it."""
    from collidability.experiment.run import build_experiment

    data, parse = _table_config()
    experiment = build_experiment(parse(data, "t.yaml"))
    reactive = experiment.simulator.reactive
    reactive.set_obstacles([[2.0, 2.0, 2.0]], radii=0.05)
    sample = reactive._obstacles_at(0.0)
    assert np.array_equal(sample.spheres.indices, [0]) and np.array_equal(sample.half_spaces.indices, [1, 2])
    assert np.allclose(sample.poses[0, :3], [2, 2, 2]) and np.allclose(sample.half_spaces.normals[0], [0, 0, 1])
    assert reactive.compiled_step() is not None, reactive.compiled_reason
    tau = reactive.compute(0.0, experiment.q0, experiment.v0)
    assert reactive.last_obstacle_poses.shape == (3, 7) and reactive.last_safety is not None
    reference = build_experiment(parse(data, "t.yaml")).simulator.reactive
    reference.compiled = False  # the per-step Python path
    reference.set_obstacles([[2.0, 2.0, 2.0]], radii=0.05)
    assert np.abs(reference.compute(0.0, experiment.q0, experiment.v0) - tau).max() <= 1e-9 * (1 + np.abs(tau).max())


def test_the_playback_draws_each_shape_in_its_frame():
    import meshcat

    from collidability.experiment.run import build_experiment
    from collidability.simulation_log import SimulationLog
    from collidability.viz.playback import RecordingWindow, build_scene

    data, parse = _table_config()
    experiment = build_experiment(parse(data, "t.yaml"))
    robot = experiment.robot
    log = SimulationLog.allocate(3, robot.nq, robot.nv, robot.task_dim, len(experiment.obstacles), [], 0.01)
    log.q[:] = experiment.q0
    log.record_obstacles(slice(0, 3), experiment.obstacles.sample_grid([0.0, 0.01, 0.02]).poses)
    log.steps = 3
    window = RecordingWindow()
    build_scene(meshcat.Visualizer(window=window), robot, experiment.ellipsoids, log, experiment.obstacles)
    obstacles = window.tree["meshcat"]["obstacles"]
    drawn = {name: obstacles[name]["shape"].object is not None for name in ("obstacle1", "obstacle2", "obstacle3",
                                                                            "obstacle4")}
    assert all(drawn.values()), drawn
    assert b"BoxGeometry" in obstacles["obstacle3"]["shape"].object
    assert b"SphereGeometry" in obstacles["obstacle1"]["shape"].object
    import umsgpack

    (command,) = [umsgpack.unpackb(c) for c in window.tree["Cameras"]["default"]["rotated"]["<object>"].properties]
    x, z, minus_y = command["value"]  # meshcat's y-up frame
    camera = np.array([x, -minus_y, z])
    assert camera[0] <= 0.75 - 0.3 + 1e-9 and camera[2] >= 0.3  # on the free side of the wall and the table
    assert camera[0] < 0.0  # the default view's mirror image across x, not a view pushed against the arm


def test_mujoco_gets_the_half_spaces_as_planes():
    mujoco = pytest.importorskip("mujoco")
    from collidability.engines.mujoco_engine import MujocoEngine
    from collidability.experiment.run import build_experiment

    data, parse = _table_config()
    experiment = build_experiment(parse(data, "t.yaml"))
    engine = MujocoEngine(experiment.robot, experiment.obstacles, 1e-3)
    model = engine.mj_model
    planes = [g for g in range(model.ngeom) if model.geom_type[g] == mujoco.mjtGeom.mjGEOM_PLANE]
    assert len(planes) == 2
    data_mj = mujoco.MjData(model)
    mujoco.mj_forward(model, data_mj)
    normals = np.array([data_mj.geom_xmat[g].reshape(3, 3)[:, 2] for g in planes])
    assert np.allclose(normals, [[0, 0, 1], [-1, 0, 0]], atol=1e-12)
    assert np.allclose(data_mj.geom_xpos[planes[1]], [0.75, 0.0, 0.0])


@pytest.mark.slow
def test_on_the_table_the_law_touches_it_and_the_filter_keeps_clear(tmp_path):
    """The bundled table scene: the paper's law alone, blind to the table (``shape_reading:
    spheres``), takes a link into it (hit_obstacle names it); reading it by its nearest point, the
    law keeps off; with the filter every link keeps clear, within every limit."""
    from collidability.experiment.run import run_experiment

    blind, parse = _table_config(simulation__duration=2.5, controller__shape_reading="spheres")
    law = run_experiment(parse(blind, "t.yaml"), None, None, safety=False).metrics
    assert law["collided"] and law["hit_obstacle"] == "table", (law["min_clearance_m"], law["hit_obstacle"])
    data, parse = _table_config(simulation__duration=2.5)
    reading = run_experiment(parse(data, "t.yaml"), None, None, safety=False).metrics
    assert not reading["collided"] and reading["min_clearance_m"] > 0.0, reading["min_clearance_m"]
    filtered = run_experiment(parse(data, "t.yaml"), None, None, safety=True)
    m = filtered.metrics
    assert not m["collided"] and m["min_clearance_m"] > 0.01 and m["torque_bound_violations"] == 0
    assert m["final_tracking_error_m"] < 1e-3
    assert filtered.log.loop == "compiled" and filtered.log.python_steps == 0


def test_the_compiled_distances_equal_their_numpy_reference(panda, panda_ellipsoids):
    from collidability.geometry._distance_kernel import half_space_pairs
    from collidability.reference.geometry import half_space_pairs as reference_pairs

    rng = np.random.default_rng(74)
    links = LinkEllipsoids(panda, panda_ellipsoids, [link.name for link in panda.moving_links] + ["panda_link0"])
    fixed = links.joint_ids == 0
    assert fixed.sum() == 1
    for _ in range(10):
        links.update(RobotState(panda).update(random_q(panda, rng), np.zeros(panda.nv)))
        normals = rng.normal(size=(4, 3))
        normals /= np.linalg.norm(normals, axis=1, keepdims=True)
        offsets = rng.normal(size=4) * 0.3
        L = len(links)
        d, w, n = np.zeros((L, 6)), np.zeros((L, 6, 3)), np.zeros((L, 6, 3))
        half_space_pairs(links.centers, links.rotations, links.radii, links.joint_ids.astype(np.int64), normals,
                         offsets, 2, d, w, n)
        rd, rw, rn = reference_pairs(links.centers, links.rotations, links.radii, fixed, normals, offsets)
        assert np.array_equal(d[:, :2], np.zeros((L, 2)))  # the columns before start are left alone
        assert np.allclose(d[~fixed, 2:], rd[~fixed], rtol=0, atol=1e-14) and np.all(np.isinf(d[fixed, 2:]))
        assert np.allclose(w[:, 2:], rw, atol=1e-14) and np.array_equal(n[:, 2:], rn)


def test_the_compiled_filter_step_keeps_the_references_half_space_rows(panda, panda_ellipsoids):
    """With spheres and half-spaces, the compiled filter step (its rows, QP and record) against the
    Python reference (numpy rows, quadprog), state by state."""
    from collidability.control.safety import SafetySettings

    compiled = SafetyFilter(panda, panda_ellipsoids, SafetySettings(self_collision=False))
    reference = SafetyFilter(panda, panda_ellipsoids, SafetySettings(self_collision=False, solver="quadprog"))
    rng = np.random.default_rng(75)
    solved = 0
    for _ in range(30):
        at, _ = _moving_floor_scene(panda, rng)
        state, planes = at(0.0)
        spheres = rng.normal(size=(2, 3)) * 0.3 + state.ee_position
        scene_obstacles = Scene([SphereObstacle(0.05, UniformMotion(c, rng.normal(size=3)), f"s{i}")
                                 for i, c in enumerate(spheres)]
                                + [Obstacle(HalfSpace(tuple(n)), StaticMotion(n * b), f"p{i}") for i, (n, b) in
                                   enumerate(zip(planes.half_spaces.normals, planes.half_spaces.offsets))])
        scene = SceneSample.trusted(0.0, scene_obstacles.sample(0.0), np.zeros(panda.task_dim))
        nominal = np.clip(state.N + rng.normal(size=panda.nv) * 20.0, -panda.torque_limits, panda.torque_limits)
        a, b = compiled.filter(state, scene, nominal), reference.filter(state, scene, nominal)
        assert np.abs(a.tau - b.tau).max() <= 1e-9 * (1.0 + np.abs(b.tau).max())
        assert (a.intervened, a.infeasible, a.pair_rows) == (b.intervened, b.infeasible, b.pair_rows)
        assert np.array_equal(a.active_rows, b.active_rows)
        assert a.min_obstacle_distance == pytest.approx(b.min_obstacle_distance, abs=1e-12)
        solved += a.intervened
    assert solved >= 10


@pytest.mark.slow
@pytest.mark.parametrize("measure", ["collidability", "min_distance"])
def test_the_compiled_loop_logs_what_the_python_loop_logs_on_the_table(measure):
    """The table scene with the filter: the compiled loop against the per-step Python loop, every
    logged field step by step (the min-distance measure reads the half-spaces too)."""
    from test_compiled_loop import _assert_same_log, _both

    from collidability.experiment.run import build_experiment

    data, parse = _table_config()
    python, compiled = _both(build_experiment(parse(data, "t.yaml"), measure=measure, duration=1.2), 1.2)
    assert compiled.python_steps == 0 and compiled.safety_intervened.any()
    _assert_same_log(python, compiled, tol=1e-9)


def test_the_look_ahead_predicts_the_backup_with_the_half_spaces():
    """The prediction's backup runs among the scene's half-spaces: its scene holds the spheres,
    then each half-space where it is now (a point on the plane, its normal, its velocity)."""
    from collidability.experiment.run import build_experiment

    data, parse = _table_config()
    experiment = build_experiment(parse(data, "t.yaml"), lookahead=True)
    reactive = experiment.simulator.reactive
    supervisor = reactive.lookahead
    sample = experiment.obstacles.sample(0.5)
    spheres = sample.spheres
    clearance = supervisor.predicted_clearance(experiment.q0, experiment.v0, spheres.positions, spheres.velocities,
                                               spheres.radii, half_spaces=sample.half_spaces)
    predicted = supervisor._prediction_simulator.obstacles.sample(0.0)
    assert np.isfinite(clearance) and np.array_equal(predicted.half_spaces.indices, [2, 3])
    assert np.allclose(predicted.half_spaces.normals, sample.half_spaces.normals)
    assert np.allclose(predicted.half_spaces.offsets, sample.half_spaces.offsets, atol=1e-15)


def test_the_own_loop_pages_table_and_wall_build_as_written():
    import re
    from pathlib import Path

    import collidability as co

    page = (Path(__file__).resolve().parents[1] / "docs" / "own-loop.md").read_text()
    (block,) = [b for b in re.findall(r"```python\n(.*?)```", page, re.S) if "co.HalfSpace" in b]
    namespace = {"co": co}
    exec(block, namespace)
    planes = namespace["scene"].sample(0.0).half_spaces
    assert np.allclose(planes.normals, [[0, 0, 1], [-1, 0, 0]]) and np.allclose(planes.offsets, [0.0, -0.75])


def test_the_scene_families_refuse_a_base_with_half_spaces():
    from collidability.experiment.scene_families import generate_scenes

    data, parse = _table_config()
    with pytest.raises(CollidabilityError, match=r"sphere obstacles only.*\['table', 'wall'\]"):
        generate_scenes(parse(data, "t.yaml"), 1, seed=0)
