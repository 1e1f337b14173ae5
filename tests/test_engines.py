"""The compiled integrator of Eq. 40 against Pinocchio's ABA and integrate, its reference."""

import numpy as np
import pinocchio as pin
import pytest
from conftest import random_q

from collidability.engines import PinocchioEngine
from collidability.engines.chain import ChainDynamics, unsupported_reason
from collidability.errors import CollidabilityError
from collidability.experiment.config import bundled_configs, load_config
from collidability.experiment.run import build_experiment
from collidability.robot import Robot
from collidability.simulation import integrate_step
from collidability.state import RobotState

ARMS = ["choi_kim_4link", "panda", "xarm7", "ur5", "kinova"]  # the Kinova's three joints are continuous


def _mixed_model() -> pin.Model:
    """A tree with every joint kind the kernel takes: RX, PY, an unaligned revolute, an unaligned
    prismatic, continuous joints (RUBY, and an unaligned one, whose axis Pinocchio's Python API
    fixes to x) and a branch, with offsets, rotated placements and off-centre inertias."""
    model = pin.Model()
    rng = np.random.default_rng(3)

    def placement():
        return pin.SE3(pin.exp3(rng.normal(size=3)), rng.normal(size=3) * 0.3)

    def inertia():
        return pin.Inertia(rng.uniform(0.5, 3.0), rng.normal(size=3) * 0.1,
                           np.diag(rng.uniform(0.01, 0.1, 3)) + 0.001 * np.eye(3))

    axis = rng.normal(size=3)
    axis /= np.linalg.norm(axis)
    j1 = model.addJoint(0, pin.JointModelRX(), placement(), "rx")
    j2 = model.addJoint(j1, pin.JointModelPY(), placement(), "py")
    j3 = model.addJoint(j2, pin.JointModelRevoluteUnaligned(axis), placement(), "r_unaligned")
    j4 = model.addJoint(j1, pin.JointModelPrismaticUnaligned(axis[::-1].copy() / np.linalg.norm(axis)), placement(),
                        "p_unaligned")  # a second branch from joint 1
    j5 = model.addJoint(j3, pin.JointModelRUBY(), placement(), "continuous_y")
    j6 = model.addJoint(j4, pin.JointModelRevoluteUnboundedUnaligned(), placement(), "continuous_unaligned")
    for jid in (j1, j2, j3, j4, j5, j6):
        model.appendBodyToJoint(jid, inertia(), pin.SE3.Identity())
    model.gravity.linear[:] = [0.3, -0.2, -9.81]
    return model


def _models():
    return [(name, Robot.load(name).model) for name in ARMS] + [("mixed tree", _mixed_model())]


@pytest.mark.parametrize("name,model", _models(), ids=lambda x: x if isinstance(x, str) else "")
def test_forward_dynamics_equals_pinocchio_aba_on_random_states(name, model):
    chain = ChainDynamics(model)
    data = model.createData()
    rng = np.random.default_rng(5)
    for _ in range(30):
        q, v = rng.uniform(-3.0, 3.0, model.nq), rng.normal(size=model.nv) * 3.0
        tau = rng.normal(size=model.nv) * 20.0
        reference = pin.aba(model, data, q, v, tau)
        np.testing.assert_allclose(chain.forward_dynamics(q, v, tau), reference,
                                   atol=1e-11 * (1.0 + np.abs(reference).max()), rtol=0)


@pytest.mark.parametrize("name,model", _models(), ids=lambda x: x if isinstance(x, str) else "")
@pytest.mark.parametrize("method", ["rk4", "euler"])
def test_each_step_and_whole_trajectories_equal_integrate_step(name, model, method):
    """One step from the same state agrees to 1e-12; 500 steps of 1 ms under random torques, each
    integrated its own way, stay within 1e-10 (q, v)."""
    chain = ChainDynamics(model)
    data = model.createData()
    rng = np.random.default_rng(6)
    q = rng.uniform(-1.0, 1.0, model.nq)
    v = rng.normal(size=model.nv)
    q_ref, v_ref = q.copy(), v.copy()
    for _ in range(500):
        tau = rng.normal(size=model.nv) * 5.0
        one = chain.step(q_ref, v_ref, tau, 1e-3, method)
        q_ref, v_ref = integrate_step(model, data, q_ref, v_ref, tau, 1e-3, method)
        assert np.abs(one[0] - q_ref).max() <= 1e-12 and np.abs(one[1] - v_ref).max() <= 1e-12
        q, v = chain.step(q, v, tau, 1e-3, method)
        assert np.abs(q - q_ref).max() <= 1e-10 and np.abs(v - v_ref).max() <= 1e-10


def test_other_joints_fall_back_to_pinocchio_and_say_why():
    free = pin.Model()  # a free-flying base: not a chain joint the kernel takes
    free.appendBodyToJoint(free.addJoint(0, pin.JointModelFreeFlyer(), pin.SE3.Identity(), "base"),
                           pin.Inertia.Random(), pin.SE3.Identity())
    reason = unsupported_reason(free)
    assert reason is not None and "JointModelFreeFlyer" in reason and "revolute, prismatic and continuous" in reason
    with pytest.raises(CollidabilityError, match="compiled dynamics: joint"):
        ChainDynamics(free)
    engine = PinocchioEngine(free, 1e-3)
    assert engine.backend == "python" and engine.fallback_reason == reason
    kinova = Robot.load("kinova").model  # continuous joints (nq = 2 each) run compiled
    assert unsupported_reason(kinova) is None and PinocchioEngine(kinova, 1e-3).backend == "compiled"
    assert PinocchioEngine(Robot.load("panda").model, 1e-3).backend == "compiled"
    assert PinocchioEngine(Robot.load("panda").model, 1e-3, backend="python").backend == "python"
    with pytest.raises(CollidabilityError, match="valid choices"):
        PinocchioEngine(kinova, 1e-3, backend="fortran")


@pytest.mark.parametrize("stem", ["choi_kim_4link", "panda_crossing", "xarm7_crossing", "kinova_crossing"])
def test_the_compiled_loop_follows_the_python_reference_step_by_step(stem):
    """The bundled scene for 0.5 s under the full controller: the compiled loop (compiled state
    update, engine and law) against Pinocchio's own calls in the per-step Python loop: q, v and tau
    of every step within 1e-10."""
    path = [p for p in bundled_configs() if p.stem == stem][0]
    logs = {}
    for backend in ("compiled", "python"):
        experiment = build_experiment(load_config(path), duration=0.5, backend=backend)
        assert experiment.simulator.state.backend == backend
        assert isinstance(experiment.simulator.engine, PinocchioEngine)
        assert experiment.simulator.engine.backend == backend
        logs[backend] = experiment.simulator.run(experiment.q0, experiment.v0, 0.5)
    a, b = logs["compiled"], logs["python"]
    assert (a.loop, b.loop) == ("compiled", "python")
    assert a.steps == b.steps > 100
    for field in ("q", "dq", "tau"):
        scale = 1.0 + np.abs(getattr(b, field)).max()
        assert np.abs(getattr(a, field) - getattr(b, field)).max() <= 1e-10 * scale, field


@pytest.mark.parametrize("name", ARMS)
def test_the_compiled_state_update_equals_pinocchios_on_random_states(name):
    robot = Robot.load(name)
    compiled, python = RobotState(robot), RobotState(robot, backend="python")
    assert compiled.backend == "compiled" and python.backend == "python"
    rng = np.random.default_rng(8)
    for _ in range(20):
        q, v = random_q(robot, rng, 2.5), rng.normal(size=robot.nv) * 2.0  # continuous joints: (cos, sin)
        compiled.update(q, v)
        python.update(q, v)
        for attr in ("M", "N", "J", "task_drift", "joint_jacobians", "joint_jacobians_dot", "joint_poses",
                     "ee_position", "ee_rotation", "J_pinv"):
            a, b = getattr(compiled, attr), getattr(python, attr)
            assert np.abs(a - b).max() <= 1e-12 * (1.0 + np.abs(b).max()), attr
        assert compiled.manipulability == pytest.approx(python.manipulability, rel=1e-12, abs=1e-15)
        link = robot.moving_links[-1].name
        assert np.allclose(compiled.link_placement(link).homogeneous, python.link_placement(link).homogeneous,
                           atol=1e-13)
        M = compiled.M.copy()  # place() moves the placements only
        shifted = pin.integrate(robot.model, q, np.full(robot.nv, 0.1))
        compiled.place(shifted)
        python.place(shifted)
        assert np.abs(compiled.joint_poses - python.joint_poses).max() <= 1e-13
        assert np.array_equal(compiled.M, M)


def test_a_state_with_continuous_joints_runs_compiled():
    robot = Robot.load("kinova")
    assert RobotState(robot).backend == "compiled" and RobotState(robot, backend="python").backend == "python"
    with pytest.raises(CollidabilityError, match="valid choices"):
        RobotState(robot, backend="c++")
