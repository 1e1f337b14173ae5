"""Robot loading, errors, and RobotState against finite differences and RNEA."""

import numpy as np
import pinocchio as pin
import pytest
from conftest import random_q

from collidability.errors import InvalidFrame, InvalidJoint, InvalidState, RobotLoadError
from collidability.robot import Robot
from collidability.robot_registry import registry
from collidability.state import RobotState

ARMS = ["choi_kim_4link", "panda", "ur5", "kinova", "xarm7", "z1", "talos_left_arm"]


def test_registry_paths_exist():
    for name, spec in registry().items():
        assert spec.urdf.is_file(), name


@pytest.mark.parametrize("name", ARMS)
def test_every_registry_arm_loads_with_meshes(name):
    robot = Robot.load(name)
    assert robot.nv >= 4
    assert len(robot.collision_model.geometryObjects) > 0
    assert robot.end_effector_id < len(robot.model.frames)
    assert np.all(robot.torque_limits > 0)


def test_paper_arm_matches_the_paper(paper_arm):
    model = paper_arm.model
    for jid in range(1, 5):
        inertia = model.inertias[jid]
        assert inertia.mass == pytest.approx(10.0)
        assert inertia.inertia[0, 0] == pytest.approx(5 / 6)  # about the centre of mass
    assert np.allclose(paper_arm.torque_limits, 300.0)
    data = model.createData()
    pin.forwardKinematics(model, data, np.zeros(4))
    pin.updateFramePlacements(model, data)
    assert np.allclose(data.oMf[paper_arm.end_effector_id].translation, [0, 0, 4.0])


def test_locked_joints_reduce_the_panda(panda):
    assert panda.nv == 7
    assert "panda_finger_joint1" not in panda.joint_names


def test_missing_file():
    with pytest.raises(RobotLoadError, match="not found"):
        Robot.load("/nonexistent/arm.urdf")


def test_malformed_xml(tmp_path):
    bad = tmp_path / "bad.urdf"
    bad.write_text("<robot name='x'><link name='a'></robot>")
    with pytest.raises(RobotLoadError, match="malformed XML"):
        Robot.load(bad)


def test_missing_mesh(tmp_path):
    urdf = tmp_path / "arm.urdf"
    urdf.write_text("""<robot name="x"><link name="base"/>
      <joint name="j1" type="revolute"><parent link="base"/><child link="l1"/><axis xyz="0 0 1"/>
      <limit lower="-1" upper="1" effort="1" velocity="1"/></joint>
      <link name="l1"><collision><geometry><mesh filename="package://nowhere/missing.stl"/></geometry></collision></link>
    </robot>""")
    with pytest.raises(RobotLoadError, match="l1.*missing.stl"):
        Robot.load(urdf)


def test_unknown_robot_name_lists_choices():
    with pytest.raises(RobotLoadError, match="panda"):
        Robot.load("pandaa")


def test_unknown_frame_lists_choices():
    with pytest.raises(InvalidFrame, match="panda_hand"):
        Robot.load("panda", end_effector="no_such_frame")


def test_unknown_joint_lists_choices():
    with pytest.raises(InvalidJoint, match="panda_joint1"):
        Robot.load("panda", locked_joints=["no_such_joint"])


def test_nan_state_is_refused(paper_arm):
    with pytest.raises(InvalidState, match="non-finite"):
        RobotState(paper_arm).update([0, np.nan, 0, 0], np.zeros(4))
    with pytest.raises(InvalidState, match="shape"):
        RobotState(paper_arm).update([0, 0, 0], np.zeros(4))


@pytest.mark.parametrize("name", ["choi_kim_4link", "panda", "kinova"])
def test_dynamics_against_rnea(name):
    robot = Robot.load(name)
    rng = np.random.default_rng(0)
    check = robot.model.createData()
    for _ in range(5):
        q, v = random_q(robot, rng), rng.normal(size=robot.nv)
        state = RobotState(robot).update(q, v)
        zero = np.zeros(robot.nv)
        N = pin.rnea(robot.model, check, q, v, zero)
        assert np.allclose(state.N, N, atol=1e-9)
        g = pin.rnea(robot.model, check, q, zero, zero)
        for k in range(robot.nv):
            e = np.zeros(robot.nv)
            e[k] = 1.0
            assert np.allclose(state.M[:, k], pin.rnea(robot.model, check, q, zero, e) - g, atol=1e-9)


@pytest.mark.parametrize("name,task", [("choi_kim_4link", "position"), ("panda", "pose"), ("kinova", "position")])
def test_drift_and_jacobian_derivatives_against_finite_differences(name, task):
    robot = Robot.load(name, task=task)
    rng = np.random.default_rng(1)
    h = 1e-6
    for _ in range(4):
        q, v = random_q(robot, rng), rng.normal(size=robot.nv)
        state = RobotState(robot).update(q, v)
        other = RobotState(robot)
        Jp = other.update(pin.integrate(robot.model, q, h * v), v).J.copy()
        Jm = other.update(pin.integrate(robot.model, q, -h * v), v).J.copy()
        assert np.allclose(state.task_drift, (Jp - Jm) / (2 * h) @ v, atol=1e-6)
        dJ = state.task_jacobian_derivative()
        for k in range(robot.nv):
            dq = np.zeros(robot.nv)
            dq[k] = h
            Jp = other.update(pin.integrate(robot.model, q, dq), v).J.copy()
            Jm = other.update(pin.integrate(robot.model, q, -dq), v).J.copy()
            assert np.allclose(dJ[:, :, k], (Jp - Jm) / (2 * h), atol=1e-6)


def test_point_jacobian_against_finite_differences(panda):
    rng = np.random.default_rng(2)
    q = random_q(panda, rng)
    state = RobotState(panda).update(q, np.zeros(7))
    other = RobotState(panda)
    link = "panda_link5"
    local = np.array([0.03, -0.02, 0.1])
    point = state.link_placement(link).act(local)
    J = state.point_jacobian(link, point)
    h = 1e-6
    for k in range(7):
        dq = np.zeros(7)
        dq[k] = h
        pp = other.update(pin.integrate(panda.model, q, dq), np.zeros(7)).link_placement(link).act(local)
        pm = other.update(pin.integrate(panda.model, q, -dq), np.zeros(7)).link_placement(link).act(local)
        assert np.allclose(J[:, k], (pp - pm) / (2 * h), atol=1e-7)


def test_yourdfpy_lists_links_and_joints():
    robot = Robot.load("panda")
    assert "panda_leftfinger" in robot.urdf_links
    assert ("panda_finger_joint1", "prismatic") in robot.urdf_joints
    assert ("panda_joint1", "revolute") in robot.urdf_joints


def test_top_level_pair_function():
    import collidability

    assert collidability.pair_collidability([0, 0, 0], np.eye(3), [0.8] * 3, [3, 0, 0], 0.2, [-1, 0, 0]) == \
        pytest.approx(0.5)


# ---- robots from anywhere ---------------------------------------------------------------------

def _erd_copy(tmp_path, layout):
    """A second example-robot-data tree (the Panda's description, linked) in ``layout``:
    'prefix' (prefix/share/example-robot-data/robots), 'share', or 'robots' (the robots folder)."""
    from collidability.robot_registry import _pip_share

    real = _pip_share() / "example-robot-data" / "robots"
    prefix = tmp_path / "prefix"
    robots = prefix / "share" / "example-robot-data" / "robots"
    robots.mkdir(parents=True)
    (robots / "panda_description").symlink_to(real / "panda_description", target_is_directory=True)
    return {"prefix": prefix, "share": prefix / "share", "robots": robots}[layout], prefix / "share"


@pytest.mark.parametrize("layout", ["prefix", "share", "robots"])
def test_the_robot_path_variable_adds_a_search_folder_in_any_layout(tmp_path, monkeypatch, layout):
    from typer.testing import CliRunner

    from collidability.cli import app

    folder, share = _erd_copy(tmp_path, layout)
    monkeypatch.setenv("COLLIDABILITY_ROBOT_PATH", str(folder))
    spec = registry()["panda"]
    assert spec.found_by == "$COLLIDABILITY_ROBOT_PATH" and spec.package_dirs == (share.resolve(),)
    assert spec.urdf == share.resolve() / "example-robot-data/robots/panda_description/urdf/panda.urdf"
    assert registry()["ur5"].found_by == "pip wheel"  # not in the extra folder: the next place has it
    robot = Robot.load("panda")
    assert robot.nv == 7 and len(robot.collision_model.geometryObjects) > 0
    meshes = [g.meshPath for g in robot.collision_model.geometryObjects if g.meshPath not in ("", "BOX")]
    assert meshes and all(m.startswith(str(share.resolve())) for m in meshes)  # package:// resolved here
    out = CliRunner().invoke(app, ["robots"]).output
    assert f"example-robot-data ($COLLIDABILITY_ROBOT_PATH): {spec.urdf}" in out


def test_a_conda_layout_is_found_when_the_pip_wheel_is_not(tmp_path, monkeypatch):
    from collidability import robot_registry

    _, share = _erd_copy(tmp_path, "prefix")
    monkeypatch.setattr(robot_registry, "_pip_share", lambda: None)
    monkeypatch.setattr(robot_registry, "_api_share", lambda: None)
    monkeypatch.setenv("CONDA_PREFIX", str(tmp_path / "prefix"))
    monkeypatch.delenv("COLLIDABILITY_ROBOT_PATH", raising=False)
    specs = registry()
    assert specs["panda"].found_by == "conda ($CONDA_PREFIX)" and specs["panda"].package_dirs == (share.resolve(),)
    assert Robot.load("panda").nv == 7


def test_a_missing_example_robot_data_names_where_it_looked(monkeypatch):
    from typer.testing import CliRunner

    from collidability import robot_registry
    from collidability.cli import app

    monkeypatch.setattr(robot_registry, "robot_search_folders", lambda: [])
    assert set(registry()) == {"choi_kim_4link", "planar_3link"}  # the bundled arms still load
    with pytest.raises(RobotLoadError, match="example-robot-data.*searched \\$COLLIDABILITY_ROBOT_PATH.*"
                                             "/opt/openrobots/share"):
        Robot.load("panda")
    assert Robot.load("choi_kim_4link").nv == 4
    res = CliRunner().invoke(app, ["robots"])
    assert "not found: panda, ur5" in res.output and "found in: nowhere" in res.output
