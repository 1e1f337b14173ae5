"""Turning boxes, capsules and meshes (a UniformMotion with an angular velocity): the scene's
frames and angular velocities, the YAML key, the compiled loop against the Python loop, MuJoCo's
mocap orientations and the filter on both engines. The rows and the collidability reading of
turning shapes are held against central differences in tests/test_primitives.py and
tests/test_shape_reading.py."""

import numpy as np
import pinocchio as pin
import pytest
from conftest import bundled_config_data

from collidability.errors import CollidabilityError
from collidability.geometry._primitive_kernel import HALF_SPACE
from collidability.obstacles import Box, HalfSpace, Obstacle, Scene, SphereObstacle, StaticMotion, UniformMotion

SPIN = np.array([0.0, 0.0, 3.0])  # rad/s about the world's z


def _turning_wall(**changes):
    """configs/panda_wall.yaml with its crate turning at 3 rad/s about z as it slides."""
    data, parse = bundled_config_data("panda_wall", **changes)
    data["obstacles"][2]["motion"]["angular_velocity"] = SPIN.tolist()
    return data, parse


def test_a_turning_box_or_half_space_samples_its_frame_and_spin():
    R0 = pin.rpy.rpyToMatrix(0.1, 0.2, 0.3)
    box = Obstacle(Box((0.2, 0.1, 0.1)), UniformMotion([1.0, 0.0, 0.0], [0.0, 0.1, 0.0], angular_velocity_world=SPIN,
                                                       start_rotation_world=R0), "crate")
    scene = Scene([SphereObstacle(0.05, StaticMotion([0.0, 1.0, 0.0]), "ball"), box])
    sample = scene.sample(0.5)
    turned = pin.exp3(SPIN * 0.5) @ R0
    np.testing.assert_allclose(sample.primitives.frames[0], turned, atol=1e-15)
    np.testing.assert_array_equal(sample.primitives.angular_velocities[0], SPIN)
    grid = scene.sample_grid([0.0, 0.5])
    np.testing.assert_allclose(grid.primitives.frames[1, 0], turned, atol=1e-15)
    np.testing.assert_allclose(grid.row(1).primitives.frames[0], turned, atol=1e-15)
    logged = scene.at_poses(grid.poses[1])  # a log row: the frame from the pose's quaternion
    np.testing.assert_allclose(logged.primitives.frames[0], turned, atol=1e-12)
    floor = Scene([Obstacle(HalfSpace(), UniformMotion([0, 0, 0], [0, 0, 0], angular_velocity_world=SPIN), "floor")])
    tilted = floor.sample(0.5).primitives  # a turning half-space is a primitive, its normal turned with its frame
    assert floor.block_counts == (0, 0, 1) and tilted.kinds.tolist() == [HALF_SPACE]
    np.testing.assert_allclose(tilted.frames[0] @ tilted.sizes[0, :3], pin.exp3(SPIN * 0.5)[:, 2], atol=1e-15)
    np.testing.assert_allclose(floor.at_poses(floor.sample_grid([0.5]).poses[0]).primitives.frames[0],
                               pin.exp3(SPIN * 0.5), atol=1e-12)


def test_the_yaml_takes_an_angular_velocity():
    from collidability.experiment.run import build_obstacles

    data, parse = _turning_wall()
    scene = build_obstacles(parse(data, "t.yaml"))
    np.testing.assert_array_equal(scene.sample(0.2).primitives.angular_velocities[0], SPIN)
    data["obstacles"][0]["pose"] = None
    data["obstacles"][0]["motion"] = {"type": "uniform", "start": [0, 0, 0], "velocity": [0, 0, 0],
                                      "angular_velocity": [1.0, 0.0, 0.0]}
    turning_table = build_obstacles(parse(data, "t.yaml"))  # a half-space may turn too: a primitive
    assert turning_table.block_counts == (0, 1, 2)  # the wall stays a half-space; the table is a primitive
    np.testing.assert_array_equal(turning_table.sample(0.2).primitives.angular_velocities[0], [1.0, 0.0, 0.0])


@pytest.mark.slow
def test_the_compiled_loop_logs_what_the_python_loop_logs_with_a_turning_crate():
    """The wall scene with the crate turning, with the filter: the compiled loop against the
    per-step Python loop, every logged field step by step."""
    from test_compiled_loop import _assert_same_log, _both

    from collidability.experiment.run import build_experiment

    data, parse = _turning_wall()
    python, compiled = _both(build_experiment(parse(data, "t.yaml"), safety=True, duration=1.5), 1.5)
    assert compiled.python_steps == 0 and compiled.safety_intervened.any()
    _assert_same_log(python, compiled, tol=1e-9)


@pytest.mark.slow
def test_with_a_turning_crate_the_filter_keeps_clear_on_both_engines():
    """The turning crate in MuJoCo turns with its mocap body, and the filter keeps every link
    clear of it within every limit on both engines."""
    pytest.importorskip("mujoco")
    from test_primitives import _filter_keeps_clear_on_both_engines

    from collidability.engines.mujoco_engine import MujocoEngine
    from collidability.experiment.run import build_experiment

    data, parse = _turning_wall()
    experiment = build_experiment(parse(data, "t.yaml"))
    engine = MujocoEngine(experiment.robot, experiment.obstacles, 1e-3)
    engine.step(experiment.q0, experiment.v0, np.zeros(experiment.robot.nv), 0.4)
    crate = engine.mj_model.nbody - 1
    mujoco_rotation = engine.mj_data.xmat[crate].reshape(3, 3)
    np.testing.assert_allclose(mujoco_rotation, experiment.obstacles.sample(0.4).primitives.frames[0], atol=1e-9)
    _filter_keeps_clear_on_both_engines(lambda engine: _turning_wall(simulation__engine=engine))


def test_waypoints_of_poses_turn_at_a_constant_rate_per_segment():
    """Waypoints with orientations: on each segment the rotation is exp([w] (t - t_i)) R_i with
    w = log(R_{i+1} R_i^T) / dt, so mid-segment the scene samples what a turning UniformMotion
    from the segment's start samples (frames, spins, positions, velocities); at rest outside."""
    from collidability.obstacles import WaypointMotion

    R = [np.eye(3), pin.rpy.rpyToMatrix(0.0, 0.0, 1.0), pin.rpy.rpyToMatrix(0.5, 0.0, 1.0)]
    times, positions = [0.0, 1.0, 3.0], [[0.0, 0.0, 0.5], [0.2, 0.0, 0.5], [0.2, 0.4, 0.5]]
    motion = WaypointMotion(times, positions, R)
    assert motion.turns
    np.testing.assert_allclose(motion.rotation(0.5), pin.rpy.rpyToMatrix(0.0, 0.0, 0.5), atol=1e-12)
    np.testing.assert_allclose(motion.angular_velocity(0.5), [0.0, 0.0, 1.0], atol=1e-12)
    np.testing.assert_allclose(motion.rotation(3.0), R[2], atol=1e-12)
    np.testing.assert_array_equal(motion.angular_velocity(3.5), np.zeros(3))
    spin = pin.log3(R[2] @ R[1].T) / 2.0
    np.testing.assert_allclose(motion.angular_velocity(2.0), spin, atol=1e-12)
    box = Box((0.2, 0.1, 0.1))
    by_waypoints = Scene([Obstacle(box, motion, "crate")]).sample(2.0).primitives
    uniform = UniformMotion(positions[1], [0.0, 0.2, 0.0], t0=1.0, angular_velocity_world=spin, start_rotation_world=R[1])
    by_uniform = Scene([Obstacle(box, uniform, "crate")]).sample(2.0).primitives
    for a, b in ((by_waypoints.frames, by_uniform.frames), (by_waypoints.angular_velocities, by_uniform.angular_velocities),
                 (by_waypoints.positions, by_uniform.positions), (by_waypoints.velocities, by_uniform.velocities)):
        np.testing.assert_allclose(a, b, atol=1e-12)
    with pytest.raises(CollidabilityError, match="one rotation"):
        WaypointMotion(times, positions, R[:2])


def test_the_yaml_takes_waypoint_orientations():
    from collidability.errors import ConfigError
    from collidability.experiment.run import build_obstacles

    data, parse = bundled_config_data("panda_wall")
    data["obstacles"][2]["motion"] = {"type": "waypoints", "times": [0.0, 2.0], "positions": [[0.3, -0.3, 0.72],
                                                                                             [0.3, 0.2, 0.72]],
                                      "rpy": [[0.0, 0.0, 0.0], [0.0, 0.0, 1.5]]}
    scene = build_obstacles(parse(data, "t.yaml"))
    np.testing.assert_allclose(scene.sample(1.0).primitives.angular_velocities[0], [0.0, 0.0, 0.75], atol=1e-12)
    data["obstacles"][2]["motion"]["quaternions"] = [[0, 0, 0, 1], [0, 0, 0, 1]]
    with pytest.raises(ConfigError, match="rpy or as quaternions, not both"):
        build_obstacles(parse(data, "t.yaml"))
    del data["obstacles"][2]["motion"]["quaternions"]
    data["obstacles"][2]["motion"]["rpy"] = [[0.0, 0.0, 0.0]]
    with pytest.raises(ConfigError, match="rpy: one per time, 2 in all, got 1"):
        build_obstacles(parse(data, "t.yaml"))


def test_mujoco_turns_a_shape_whose_waypoints_start_still():
    """A crate at rest on its first segment, turning on its second: MuJoCo's mocap body takes the
    orientation of every step, not only of a shape turning at t = 0."""
    pytest.importorskip("mujoco")
    from collidability.engines.mujoco_engine import MujocoEngine
    from collidability.experiment.run import build_experiment

    data, parse = bundled_config_data("panda_wall")
    data["obstacles"][2]["motion"] = {"type": "waypoints", "times": [0.0, 1.0, 2.0],
                                      "positions": [[0.3, -0.3, 0.72]] * 3,
                                      "rpy": [[0.0, 0.0, 0.0], [0.0, 0.0, 0.0], [0.0, 0.0, 1.0]]}
    experiment = build_experiment(parse(data, "t.yaml"))
    engine = MujocoEngine(experiment.robot, experiment.obstacles, 1e-3)
    engine.step(experiment.q0, experiment.v0, np.zeros(experiment.robot.nv), 1.5)
    rotation = engine.mj_data.xmat[engine.mj_model.nbody - 1].reshape(3, 3)
    np.testing.assert_allclose(rotation, pin.rpy.rpyToMatrix(0.0, 0.0, 0.5), atol=1e-9)
