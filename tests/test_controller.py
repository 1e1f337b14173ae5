"""The controller's proven properties, the simulator, and trajectories."""

import numpy as np
import pinocchio as pin
import pytest
from conftest import random_q

from collidability.control import (
    BangBangLine,
    ControllerGains,
    MinimumJerkLine,
    PoseTrajectory,
    RedundancyController,
    Subtask,
    WaypointPath,
    saturate_nullspace_torque,
)
from collidability.errors import CollidabilityError, SimulationDiverged
from collidability.measures import CollidabilityMeasure, ManipulabilityMeasure, SceneSample
from collidability.obstacles import Scene, SphereObstacle, UniformMotion
from collidability.robot import Robot
from collidability.simulation import Simulator, integrate_step
from collidability.state import RobotState


def test_saturation_on_random_states():
    """Proposition 3 on 1000 seeded random states."""
    rng = np.random.default_rng(20)
    infeasible_seen = feasible_seen = 0
    for _ in range(1000):
        n = rng.integers(3, 8)
        tau_max = rng.uniform(10, 300, n)
        tau_R = rng.uniform(-1.2, 1.2, n) * tau_max
        tau_N = rng.normal(size=n) * tau_max * rng.choice([0.01, 0.5, 3.0])
        res = saturate_nullspace_torque(tau_R, tau_N, tau_max)
        assert 0.0 <= res.scale <= 1.0
        if np.all(np.abs(tau_R) <= tau_max):
            feasible_seen += 1
            assert not res.infeasible
            assert np.all(np.abs(res.tau) <= tau_max * (1 + 1e-12))
            assert np.allclose(res.tau, tau_R + res.scale * tau_N)
            if res.scale < 1.0:  # the largest feasible scale: a little more breaks the bound
                more = tau_R + (res.scale + 1e-6) * tau_N
                assert np.any(np.abs(more) > tau_max)
        else:
            infeasible_seen += 1
            assert res.infeasible
            assert np.all(np.abs(res.tau) <= tau_max * (1 + 1e-12))  # last-resort clipping
    assert infeasible_seen > 50 and feasible_seen > 50


def test_zero_nullspace_torque_is_unsaturated():
    res = saturate_nullspace_torque(np.array([1.0, -2.0]), np.zeros(2), np.array([5.0, 5.0]))
    assert res.scale == 1.0 and not res.saturated and np.isinf(res.alpha)


@pytest.mark.parametrize("name", ["choi_kim_4link", "panda"])
def test_nullspace_torque_leaves_the_task_acceleration_alone(name, paper_ellipsoids, panda_ellipsoids):
    robot = Robot.load(name)
    ell = paper_ellipsoids if name == "choi_kim_4link" else panda_ellipsoids
    controller = RedundancyController(robot, [Subtask(ManipulabilityMeasure(), 0.1),
                                              Subtask(CollidabilityMeasure(robot, ell), -0.292)])
    rng = np.random.default_rng(21)
    tested = 0
    for _ in range(30):
        state = RobotState(robot).update(random_q(robot, rng), rng.normal(size=robot.nv))
        if state.damped:
            continue
        desired = BangBangLine(state.ee_position, [0.1, 0.1, 0], 2.0).sample(0.3)
        scene = SceneSample(0.3, state.ee_position + rng.normal(size=(4, 3)) * 0.5, rng.normal(size=(4, 3)),
                            np.full(4, 0.1), robot.task.desired_velocity(desired))
        controller.reset()
        controller.compute(state, 0.299, desired, scene)
        rec = controller.compute(state, 0.3, desired, scene)
        task_acc = state.J @ np.linalg.solve(state.M, rec.tau_N)
        assert np.linalg.norm(task_acc) <= 1e-9 * max(1.0, np.linalg.norm(np.linalg.solve(state.M, rec.tau_N)))
        tested += 1
    assert tested >= 10


def _simulate(robot, q0, subtasks, duration, displacement, kn=10.0, dt=1e-3, obstacles=(), gdot_filter_time=0.0,
              start=None):
    state = RobotState(robot).update(q0, np.zeros(robot.nv))
    start = state.ee_position.copy() if start is None else start
    traj = BangBangLine(start, displacement, 1.5)
    controller = RedundancyController(robot, subtasks, ControllerGains(kn=kn), gdot_filter_time=gdot_filter_time)
    sim = Simulator(robot, controller, traj, Scene(list(obstacles)), dt=dt)
    return sim.run(q0, None, duration)


@pytest.mark.parametrize("name,q0,disp", [
    ("choi_kim_4link", [0.0, 0.6, 1.2, 0.9], [-0.4, 0.4, 0.0]),
    ("panda", [0.0, -0.3, 0.0, -2.2, 0.0, 2.0, 0.8], [0.1, 0.2, -0.1]),
])
def test_tracking_converges_and_nullspace_error_vanishes(name, q0, disp):
    """Proposition 2 with the manipulability subtask alone."""
    robot = Robot.load(name)
    robot.model.gravity.linear[:] = [0, 0, -9.81] if name == "panda" else [0, 0, 0]
    # Start with a tracking error of 2 cm: the transient decays, then tracking stays below 1 mm.
    state = RobotState(robot).update(q0, np.zeros(robot.nv))
    q_offset = pin.integrate(robot.model, np.asarray(q0, float), 0.02 * state.J_pinv @ np.ones(3))
    log = _simulate(robot, q_offset, [Subtask(ManipulabilityMeasure(), 0.1)], 3.0, disp,
                    start=state.ee_position.copy())
    err = np.linalg.norm(log.error, axis=1)
    assert err[0] > 0.01
    assert np.all(err[log.t > 1.0] < 1e-3)
    assert err[-1] < 1e-5
    edot_N = np.linalg.norm(log.edot_N, axis=1)
    assert edot_N[-1] < 0.05 * max(edot_N.max(), 1e-9) + 1e-6
    assert np.all(np.abs(log.tau) <= robot.torque_limits * (1 + 1e-12))


def test_subtask_speed_limit_scales_g_and_keeps_its_direction(paper_arm, paper_ellipsoids):
    """On seeded random states near an obstacle: |g_i| <= v_max,i, g parallel to the unlimited
    g with a factor in (0, 1], the flag set exactly when it acts, and gdot formed from the
    limited g."""
    from collidability.control.trajectories import TaskSample

    rng = np.random.default_rng(31)
    limits = np.array([0.5, 1.0, 2.0, 4.0])

    def controllers():
        subtasks = [Subtask(CollidabilityMeasure(paper_arm, paper_ellipsoids), -0.292),
                    Subtask(ManipulabilityMeasure(), 0.1)]
        return (RedundancyController(paper_arm, subtasks),
                RedundancyController(paper_arm, subtasks, subtask_speed_limits=limits))

    acted = idle = 0
    for _ in range(60):
        q, v = random_q(paper_arm, rng), rng.normal(size=4)
        state = RobotState(paper_arm).update(q, v)
        link = state.link_placement(f"link{rng.integers(2, 5)}").translation
        centre = link + rng.normal(size=3) * rng.choice([0.4, 3.0])
        scene = SceneSample(0.0, centre[None], rng.normal(size=(1, 3)), np.array([0.1]), np.zeros(3))
        desired = TaskSample(state.ee_position.copy(), np.zeros(3), np.zeros(3))
        free, limited = controllers()
        g0 = free.compute(state, 0.0, desired, scene).g
        rec = limited.compute(state, 0.0, desired, scene)
        ratio = np.max(np.abs(g0) / limits)
        assert np.all(np.abs(rec.g) <= limits * (1 + 1e-12))
        np.testing.assert_allclose(rec.g, g0 / max(1.0, ratio), rtol=1e-12, atol=1e-12)
        assert rec.speed_limited == (ratio > 1.0)
        acted += ratio > 1.0
        idle += ratio <= 1.0
        rec2 = limited.compute(state, 1e-3, desired, scene)  # same g target: gdot from the limited g
        np.testing.assert_allclose(rec2.gdot, 0.0, atol=1e-9)
    assert acted > 5 and idle > 5, (acted, idle)


def test_bad_subtask_speed_limits_are_refused(paper_arm):
    with pytest.raises(CollidabilityError, match="finite and > 0 rad/s for joints"):
        RedundancyController(paper_arm, [], subtask_speed_limits=[1.0, 0.0, 1.0, 1.0])
    with pytest.raises(CollidabilityError, match="one per joint .* got 2 values"):
        RedundancyController(paper_arm, [], subtask_speed_limits=[1.0, 2.0])


def test_gdot_matches_finite_differences_along_the_motion(paper_arm):
    log = _simulate(paper_arm, [0.0, 0.6, 1.2, 0.9], [Subtask(ManipulabilityMeasure(), 0.1)], 1.0,
                    [-0.4, 0.4, 0.0], dt=1e-3)
    central = (log.g[2:] - log.g[:-2]) / (log.t[2:, None] - log.t[:-2, None])
    recorded = log.gdot[1:-1]
    scale = np.abs(central).max()
    # Backward vs central difference: O(dt) apart on smooth motion.
    assert np.max(np.abs(recorded - central)) < 0.05 * scale


def test_gdot_filter_lags_by_its_time_constant(paper_arm):
    plain = _simulate(paper_arm, [0.0, 0.6, 1.2, 0.9], [Subtask(ManipulabilityMeasure(), 0.1)], 1.0, [-0.4, 0.4, 0])
    filtered = _simulate(paper_arm, [0.0, 0.6, 1.2, 0.9], [Subtask(ManipulabilityMeasure(), 0.1)], 1.0,
                         [-0.4, 0.4, 0], gdot_filter_time=0.01)
    lag = int(round(0.01 / plain.dt))
    err = np.abs(filtered.gdot[200 + lag:] - plain.gdot[200:-lag]).max()
    assert err < 0.1 * np.abs(plain.gdot[200:]).max()


def test_energy_is_conserved_without_torque_or_gravity(paper_arm):
    model = paper_arm.model
    data = model.createData()
    rng = np.random.default_rng(22)
    q, v = random_q(paper_arm, rng), rng.normal(size=4)

    def energy(q, v):
        return 0.5 * v @ pin.crba(model, data, q) @ v

    e0 = energy(q, v)
    for _ in range(2000):
        q, v = integrate_step(model, data, q, v, np.zeros(4), 1e-3, "rk4")
    assert abs(energy(q, v) - e0) < 1e-6 * e0  # stated tolerance: 1e-6 relative over 2 s


def test_rk4_converges_at_fourth_order(paper_arm):
    model = paper_arm.model
    data = model.createData()
    rng = np.random.default_rng(23)
    q0, v0 = random_q(paper_arm, rng), rng.normal(size=4)
    tau = rng.normal(size=4) * 5

    def run(dt, T=0.5):
        q, v = q0.copy(), v0.copy()
        for _ in range(int(round(T / dt))):
            q, v = integrate_step(model, data, q, v, tau, dt, "rk4")
        return np.concatenate([q, v])

    ref = run(1e-4)
    errors = [np.linalg.norm(run(dt) - ref) for dt in (0.02, 0.01, 0.005)]
    orders = np.log2(np.array(errors[:-1]) / np.array(errors[1:]))
    assert np.all(orders > 3.7), orders


def test_divergence_keeps_the_partial_log(paper_arm):
    state = RobotState(paper_arm).update([0.0, 0.6, 1.2, 0.9], np.zeros(4))
    traj = BangBangLine(state.ee_position.copy(), [-0.5, 0.5, 0], 1.0)
    controller = RedundancyController(paper_arm, [], ControllerGains(kp=1e7, kv=1e5), torque_limits=1e12)
    sim = Simulator(paper_arm, controller, traj, Scene([]), dt=0.01, integrator="euler")
    with pytest.raises(SimulationDiverged) as info:
        sim.run([0.0, 0.6, 1.2, 0.9], None, 2.0)
    log = info.value.log
    assert 0 < log.steps < 201 and np.all(np.isfinite(log.q))


def test_avoidance_subtask_is_what_saves_the_arm(paper_arm, paper_ellipsoids):
    """An obstacle sweeps across the path: no avoidance collides, the collidability subtask does not."""
    from collidability.experiment.metrics import clearance_series

    q0 = [0.0, 0.6, 1.2, 0.9]
    state = RobotState(paper_arm).update(q0, np.zeros(4))
    elbow = state.link_placement("link3").translation
    obstacle = SphereObstacle(0.15, UniformMotion(elbow + np.array([0.2, 1.2, 0.1]), np.array([0.0, -0.6, 0.0])))
    results = {}
    for label, subtasks in [("none", [Subtask(ManipulabilityMeasure(), 0.1)]),
                            ("collidability", [Subtask(ManipulabilityMeasure(), 0.1),
                                               Subtask(CollidabilityMeasure(paper_arm, paper_ellipsoids), -0.292)])]:
        log = _simulate(paper_arm, q0, subtasks, 4.0, [-0.3, 0.3, 0.0], obstacles=[obstacle], gdot_filter_time=0.02)
        clearance = clearance_series(paper_arm, paper_ellipsoids, np.array([0.15]), log)
        results[label] = clearance["collision"].min()
        assert np.all(np.abs(log.tau) <= 300 * (1 + 1e-12))
    assert results["none"] < 0.0 < results["collidability"], results


def test_trajectories_are_consistent():
    for traj in (BangBangLine([0, 0, 0], duration=2.0, acceleration=[-1, 1, 0]),
                 MinimumJerkLine([0, 0, 0], [1, 2, 3], 2.0),
                 WaypointPath([0, 1, 2.5], [[0, 0, 0], [1, 0, 0], [1, 1, 0]])):
        ts = np.linspace(0.01, traj.duration - 0.01, 300)
        h = 1e-5
        for t in ts:
            s, sp, sm = traj.sample(t), traj.sample(t + h), traj.sample(t - h)
            assert np.allclose(s.velocity, (sp.position - sm.position) / (2 * h), atol=1e-6)
            if abs(t - traj.duration / 2) > 2 * h or not isinstance(traj, BangBangLine):
                assert np.allclose(s.acceleration, (sp.velocity - sm.velocity) / (2 * h), atol=1e-4)
        end = traj.sample(traj.duration + 1)
        assert np.allclose(end.velocity, 0) and np.allclose(traj.sample(0).velocity, 0)
    bb = BangBangLine([0, 0, 0], duration=2.0, acceleration=[-1, 1, 0])
    assert np.allclose(bb.sample(2.0).position, [-1, 1, 0])
    assert np.allclose(bb.sample(0.5).acceleration, [-1, 1, 0])


def test_pose_trajectory_interpolates_on_so3():
    R0, R1 = np.eye(3), pin.exp3(np.array([0.0, 0.0, 1.0]))
    traj = PoseTrajectory(MinimumJerkLine([0, 0, 0], [0.1, 0, 0], 1.0), R0, R1)
    assert np.allclose(traj.sample(1.0).rotation, R1)
    h = 1e-6
    s = traj.sample(0.4)
    dR = (traj.sample(0.4 + h).rotation - traj.sample(0.4 - h).rotation) / (2 * h)
    omega = pin.unSkew(dR @ s.rotation.T)
    assert np.allclose(omega, s.angular_velocity, atol=1e-6)


def test_pose_task_tracking_on_panda():
    robot = Robot.load("panda", task="pose")
    q0 = np.array([0.0, -0.3, 0.0, -2.2, 0.0, 2.0, 0.8])
    state = RobotState(robot).update(q0, np.zeros(7))
    traj = PoseTrajectory(MinimumJerkLine(state.ee_position.copy(), [0.1, 0.1, 0], 1.5), state.ee_rotation.copy(),
                          pin.exp3(np.array([0, 0, 0.3])) @ state.ee_rotation)
    sim = Simulator(robot, RedundancyController(robot, [Subtask(ManipulabilityMeasure(), 0.05)]), traj,
                    Scene([]), dt=1e-3)
    log = sim.run(q0, None, 2.5)
    assert np.linalg.norm(log.error[-1]) < 1e-4


def test_joint_limit_crossings_are_reported_not_clipped(paper_arm):
    state = RobotState(paper_arm).update([0.0, 0.6, 1.2, 0.9], np.zeros(4))
    traj = BangBangLine(state.ee_position.copy(), [0, 0, 0], 1.0)
    controller = RedundancyController(paper_arm, [], torque_limits=300.0)
    sim = Simulator(paper_arm, controller, traj, Scene([]), dt=1e-3)
    # Joint 3 starts just inside its upper limit (pi) and moves out: the crossing is logged and q goes past it.
    q0 = np.array([0.0, 0.6, np.pi - 0.01, 0.9])
    log = sim.run(q0, np.array([0.0, 0.0, 2.0, 0.0]), 0.05)
    events = [e for e in log.joint_limit_events if e["joint"] == "joint3"]
    assert events and events[0]["upper"] == pytest.approx(np.pi)
    assert log.q[:, 2].max() > np.pi


def test_an_error_inside_a_step_keeps_the_partial_log(paper_arm):
    class Failing(ManipulabilityMeasure):
        calls = 0

        def evaluate(self, state, scene=None):
            Failing.calls += 1
            if Failing.calls > 30:
                raise np.linalg.LinAlgError("boom")
            return super().evaluate(state, scene)

    state = RobotState(paper_arm).update([0.0, 0.6, 1.2, 0.9], np.zeros(4))
    traj = BangBangLine(state.ee_position.copy(), [-0.1, 0.1, 0], 1.0)
    sim = Simulator(paper_arm, RedundancyController(paper_arm, [Subtask(Failing(), 0.1)]), traj, Scene([]))
    with pytest.raises(SimulationDiverged, match="LinAlgError: boom") as info:
        sim.run([0.0, 0.6, 1.2, 0.9], None, 1.0)
    assert info.value.log.steps == 30


def test_scene_samples_every_motion_alike():
    """The scene's packed sample (sphere block, poses, twists) is each motion's own values, on the
    vectorised uniform path and the per-obstacle path, turning obstacles included."""
    from collidability.obstacles import StaticMotion, WaypointMotion, quaternion_xyzw

    rng = np.random.default_rng(40)
    uniform = [UniformMotion(rng.normal(size=3), rng.normal(size=3), t0=float(rng.uniform(-1, 1))) for _ in range(4)]
    turning = [UniformMotion(rng.normal(size=3), rng.normal(size=3), angular_velocity_world=rng.normal(size=3),
                             start_rotation_world=pin.rpy.rpyToMatrix(*rng.normal(size=3)))]
    mixed = uniform[:2] + [StaticMotion(rng.normal(size=3), pin.rpy.rpyToMatrix(0.3, -0.2, 1.0)),
                           WaypointMotion([0, 1, 2], rng.normal(size=(3, 3)))]
    for motions in (uniform, mixed, uniform + turning):
        obstacles = Scene([SphereObstacle(0.1, m, f"o{i}") for i, m in enumerate(motions)])
        for t in (0.0, 0.37, 1.5, 3.0):
            sample = obstacles.sample(t)
            assert np.allclose(sample.spheres.positions, [m.position(t) for m in motions], rtol=1e-15, atol=1e-15)
            assert np.allclose(sample.spheres.velocities, [m.velocity(t) for m in motions], rtol=1e-15, atol=1e-15)
            assert np.array_equal(sample.spheres.accelerations, np.zeros((len(motions), 3)))
            assert np.array_equal(sample.spheres.indices, np.arange(len(motions)))
            assert np.allclose(sample.poses, [m.pose(t) for m in motions], rtol=1e-15, atol=1e-15)
            assert np.allclose(sample.twists, [m.twist(t) for m in motions], rtol=1e-15, atol=1e-15)
            for pose, m in zip(sample.poses, motions):  # the quaternion is the rotation's, x y z w
                assert np.allclose(pin.Quaternion(pose[6], *pose[3:6]).matrix(), m.rotation(t), atol=1e-14)
                assert pose[6] >= 0.0 and np.allclose(quaternion_xyzw(m.rotation(t)), pose[3:])


def test_a_scene_at_rest_or_in_uniform_motion_samples_each_motion_exactly():
    """The compiled path of :meth:`Scene.sample` (every obstacle static or uniform, none turning)
    gives each motion's own numbers bit for bit, in every block, and keeps them after other times."""
    from collidability.obstacles import Box, HalfSpace, Obstacle, StaticMotion

    rng = np.random.default_rng(42)
    motions = [UniformMotion(rng.normal(size=3), rng.normal(size=3), t0=float(rng.uniform(-1, 1))),
               StaticMotion(rng.normal(size=3), pin.rpy.rpyToMatrix(0.3, -0.2, 1.0)),
               UniformMotion(rng.normal(size=3), rng.normal(size=3), t0=0.4), StaticMotion(rng.normal(size=3)),
               UniformMotion(rng.normal(size=3), rng.normal(size=3))]
    shapes = [SphereObstacle(0.1, motions[0], "ball"), Obstacle(Box((0.1, 0.2, 0.3)), motions[1], "box"),
              Obstacle(HalfSpace((0.0, 0.0, 1.0)), motions[2], "floor"), SphereObstacle(0.05, motions[3], "rest"),
              Obstacle(Box((0.2, 0.1, 0.1)), motions[4], "moving box")]
    scene = Scene(shapes)
    assert scene._linear is not None  # the compiled path is the one under test
    for t in (0.0, 0.37, -0.2, 1.5, 0.37):
        sample = scene.sample(t)
        assert np.array_equal(sample.poses[:, :3], [m.position(t) for m in motions])
        assert np.array_equal(sample.twists[:, :3], [m.velocity(t) for m in motions])
        assert np.array_equal(sample.spheres.positions, [motions[0].position(t), motions[3].position(t)])
        assert np.array_equal(sample.spheres.velocities, [motions[0].velocity(t), motions[3].velocity(t)])
        assert np.array_equal(sample.primitives.positions, [motions[1].position(t), motions[4].position(t)])
        assert np.array_equal(sample.primitives.velocities, [motions[1].velocity(t), motions[4].velocity(t)])
        assert sample.half_spaces.offsets[0] == pytest.approx(motions[2].position(t)[2], rel=1e-15, abs=1e-15)
        assert np.array_equal(sample.half_spaces.velocities[0], motions[2].velocity(t))
        for block in (sample.spheres, sample.half_spaces, sample.primitives):
            assert not np.any(block.accelerations)
            block.velocities[:] = np.nan  # a consumer that writes into the buffers: the next sample heals them
        sample.twists[:, :3] = np.nan
    turning = Scene([SphereObstacle(0.1, UniformMotion(np.zeros(3), np.ones(3), angular_velocity_world=np.ones(3)))])
    assert turning._linear is None  # a turning obstacle takes the per-obstacle path


def test_trajectory_sample_into_writes_what_sample_gives():
    """``sample_into`` (the control step's, no allocation) is ``sample``'s numbers bit for bit, on
    the lines' own path and the default one, before, during and after the motion."""
    R0, R1 = np.eye(3), pin.exp3(np.array([0.0, 0.0, 1.0]))
    for traj in (BangBangLine([0.1, -0.2, 0.3], duration=2.0, acceleration=[-1, 1, 0.5]),
                 MinimumJerkLine([0.3, 0.1, 0.2], [1, 2, 3], 2.0),
                 WaypointPath([0, 1, 2.5], [[0, 0, 0], [1, 0, 0], [1, 1, 0]]),
                 PoseTrajectory(MinimumJerkLine([0, 0, 0], [0.1, 0, 0], 1.0), R0, R1)):
        out = np.full((3, 2, 3), np.nan)[:, 1]  # a strided view, as the compiled step's
        for t in (-0.5, 0.0, 0.3, 0.999, 1.0, 1.7, 2.0, 3.0):
            traj.sample_into(t, out)
            sample = traj.sample(t)
            assert np.array_equal(out, [sample.position, sample.velocity, sample.acceleration]), (traj, t)


def test_a_turning_motion_rotates_at_its_angular_velocity():
    """dR/dt R^T = [w] (world axes) by central differences, and R(t0) is the start rotation."""
    rng = np.random.default_rng(41)
    w, start = rng.normal(size=3), pin.rpy.rpyToMatrix(*rng.normal(size=3))
    motion = UniformMotion(rng.normal(size=3), rng.normal(size=3), t0=0.4, angular_velocity_world=w,
                           start_rotation_world=start)
    assert np.allclose(motion.rotation(0.4), start, atol=1e-15)
    h = 1e-6
    for t in (0.0, 0.4, 2.3):
        R = motion.rotation(t)
        assert np.allclose(R.T @ R, np.eye(3), atol=1e-12)
        dR = (motion.rotation(t + h) - motion.rotation(t - h)) / (2 * h)
        assert np.allclose(pin.unSkew(dR @ R.T), w, atol=1e-7)
        assert np.allclose(motion.twist(t), np.concatenate([motion.velocity_world, w]))
    with pytest.raises(CollidabilityError, match="rotation matrix"):
        UniformMotion(np.zeros(3), np.zeros(3), start_rotation_world=2 * np.eye(3))


def test_obstacles_are_shapes_with_motions_and_refuse_what_is_not():
    from collidability.obstacles import Obstacle, Sphere, StaticMotion

    obstacle = SphereObstacle(0.2, StaticMotion(np.zeros(3)), "ball")
    assert obstacle == Obstacle(Sphere(0.2), obstacle.motion, "ball") and obstacle.shape.bounding_radius == 0.2
    with pytest.raises(CollidabilityError, match="obstacle 'ball': radius must be positive, got -1"):
        SphereObstacle(-1, StaticMotion(np.zeros(3)), "ball")
    with pytest.raises(CollidabilityError, match="shape must be a collidability.obstacles Shape"):
        Obstacle(0.2, StaticMotion(np.zeros(3)), "ball")  # type: ignore[arg-type]
    with pytest.raises(CollidabilityError, match=r"obstacles\[1\] must be an Obstacle"):
        Scene([obstacle, 0.3])  # type: ignore[list-item]


def test_tasks_are_objects_with_rows_errors_and_desired_samples(panda):
    """position, pose and position_xy: rows, error (Eq. 41) and desired velocity and acceleration;
    with_task changes the task without reloading the model."""
    from collidability.control.trajectories import TaskSample
    from collidability.tasks import PlanarPositionTask, PoseTask, PositionTask, make_task

    rng = np.random.default_rng(50)
    q = random_q(panda, rng)
    rotation = pin.rpy.rpyToMatrix(0.1, -0.2, 0.3)
    desired = TaskSample(np.array([0.3, 0.1, 0.5]), np.array([1.0, 2.0, 3.0]), np.array([4.0, 5.0, 6.0]),
                         rotation, np.array([7.0, 8.0, 9.0]), np.array([10.0, 11.0, 12.0]))
    for kind, cls, rows in (("position", PositionTask, (0, 1, 2)), ("pose", PoseTask, (0, 1, 2, 3, 4, 5)),
                            ("position_xy", PlanarPositionTask, (0, 1))):
        robot = panda.with_task(kind)
        assert robot.model is panda.model and isinstance(robot.task, cls) and robot.task == make_task(kind)
        state = RobotState(robot).update(q, np.zeros(robot.nv))
        frame_jacobian = pin.computeFrameJacobian(robot.model, robot.model.createData(), q, robot.end_effector_id,
                                                  pin.LOCAL_WORLD_ALIGNED)
        assert np.allclose(robot.task.jacobian(state), frame_jacobian[list(rows)])
        error = robot.task.error(state, desired)
        full = np.concatenate([desired.position - state.ee_position, pin.log3(rotation @ state.ee_rotation.T)])
        assert np.allclose(error, full[list(rows)])
        velocity6, acceleration6 = np.array([1.0, 2, 3, 7, 8, 9]), np.array([4.0, 5, 6, 10, 11, 12])
        assert np.array_equal(robot.task.desired_velocity(desired), velocity6[list(rows)])
        assert np.array_equal(robot.task.desired_acceleration(desired), acceleration6[list(rows)])
    assert panda.task.kind == "position"  # the original is untouched
    with pytest.raises(CollidabilityError, match="position_xy"):
        make_task("orientation")
