"""Reliability, round 2: each bad input or fault that once ran out of memory, wrote outside its
folder, was silently half-used or gave a traceback, fed here and held to a named outcome."""

from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest
import yaml
from typer.testing import CliRunner

from collidability.cli import app
from collidability.control.lookahead import LookaheadSettings
from collidability.control.redundancy import ControllerGains, RedundancyController
from collidability.errors import CollidabilityError, ConfigError, InvalidState, RobotLoadError
from collidability.experiment.config import config_from_dict, default_config_path, load_config
from collidability.experiment.run import (
    RUN_OUTPUT_FILES,
    build_experiment,
    load_controller,
    output_folder,
    run_experiment,
    safe_folder_name,
)
from collidability.experiment.run_store import read_table
from collidability.robot import Robot, inertia_ellipsoid
from collidability.simulation import MAX_LOG_BYTES, joint_limit_events

runner = CliRunner()


def paper_dict() -> dict:
    return yaml.safe_load(default_config_path().read_text())


def paper(**changes) -> dict:
    """The paper's config as a dict (its robot path absolute), short, with ``changes`` merged in
    by key path (``"simulation.dt": 1e-9``)."""
    data = paper_dict()
    data["robot"] = {**data["robot"]}
    data["simulation"]["duration"] = 0.05
    data["outputs"] = {"plots": False, "playback": False}
    for path, value in changes.items():
        node = data
        *parents, last = path.split(".")
        for key in parents:
            node = node.setdefault(key, {})
        node[last] = value
    return data


def paper_config(**changes):
    return config_from_dict(paper(**changes), str(default_config_path()))


def write_yaml(path: Path, data: dict) -> Path:
    path.write_text(yaml.safe_dump(data, sort_keys=False))
    return path


# ---- 1. a run's size is checked before anything is allocated --------------------------------

@pytest.mark.parametrize("changes", [{"simulation.dt": 1e-9}, {"simulation.duration": 1e9}])
def test_a_run_too_large_for_memory_is_refused_before_any_allocation_naming_size_and_bound(changes):
    with pytest.raises(CollidabilityError, match=r"GiB .*more than the bound of 2 GiB.*MAX_LOG_BYTES.*at most"):
        build_experiment(paper_config(**changes))


def test_the_cli_refuses_a_huge_run_with_exit_code_2_and_leaves_no_folder(tmp_path):
    cfg = write_yaml(tmp_path / "huge.yaml", paper(**{"simulation.dt": 1e-9}))
    result = runner.invoke(app, ["run", str(cfg), "--out", str(tmp_path / "out"), "-q"])
    assert result.exit_code == 2 and "MAX_LOG_BYTES" in result.output and not (tmp_path / "out").exists()
    assert MAX_LOG_BYTES == 2 * 2**30


@pytest.mark.parametrize("duration", ["nan", "inf", "-1"])
def test_a_duration_that_is_no_finite_positive_time_is_named(tmp_path, duration):
    result = runner.invoke(app, ["run", "--duration", duration, "--out", str(tmp_path / "o"), "-q"])
    assert result.exit_code == 2 and "duration must be a finite number of seconds > 0" in result.output


# ---- 2. output folders stay where the user asked ---------------------------------------------

@pytest.mark.parametrize("name, folder", [("../../escaped_name", "escaped_name"), ("a/b c", "a_b_c"),
                                          ("..", "experiment"), ("/etc/passwd", "etc_passwd"),
                                          ("paper+safety-1.0", "paper+safety-1.0")])
def test_a_config_name_becomes_one_safe_folder_name(name, folder):
    assert safe_folder_name(name) == folder


def test_run_and_sweep_with_an_escaping_name_write_inside_the_output_folder(tmp_path):
    data = paper(name="../../escaped_name", **{"outputs.dir": str(tmp_path / "root" / "results")})
    cfg = config_from_dict(data, str(tmp_path / "c.yaml"))
    assert output_folder(cfg) == tmp_path / "root" / "results" / "escaped_name"
    assert output_folder(cfg, "_sweep") == tmp_path / "root" / "results" / "escaped_name_sweep"
    path = write_yaml(tmp_path / "c.yaml", data)
    result = runner.invoke(app, ["run", str(path), "-q", "--duration", "0.01"])
    assert result.exit_code == 0, result.output
    assert (tmp_path / "root" / "results" / "escaped_name" / "metrics.json").is_file()
    assert not (tmp_path / "escaped_name").exists() and not (tmp_path.parent / "escaped_name").exists()


# ---- 3, 12. links without collision geometry are never silently dropped ----------------------

def test_the_inertia_ellipsoid_of_a_solid_ellipsoid_is_that_ellipsoid():
    mass, a, b, c = 2.0, 0.1, 0.2, 0.3
    inertia = mass / 5.0 * np.diag([b * b + c * c, a * a + c * c, a * a + b * b])
    rotation = pin.rpy.rpyToMatrix(0.3, -0.2, 1.1)
    semi_axes, axes = inertia_ellipsoid(mass, rotation @ inertia @ rotation.T)
    np.testing.assert_allclose(semi_axes, [c, b, a], rtol=1e-12)  # ascending moments: the longest axis first
    np.testing.assert_allclose(np.abs(axes.T @ rotation), np.eye(3)[::-1], atol=1e-12)  # those axes, up to sign
    assert np.linalg.det(axes) == pytest.approx(1.0)


def test_a_rod_keeps_the_thinnest_semi_axis():
    semi_axes, _ = inertia_ellipsoid(1.0, np.diag([0.1, 0.1, 0.0]))  # all mass on the z axis
    assert semi_axes.min() == pytest.approx(0.005)


BODYLESS = """<?xml version="1.0"?>
<robot name="bodyless">
  <link name="base"/>
  <joint name="j1" type="revolute"><parent link="base"/><child link="l1"/><axis xyz="0 0 1"/>
    <limit lower="-3" upper="3" effort="50" velocity="5"/></joint>
  <link name="l1">
    <inertial><origin xyz="0.25 0 0"/><mass value="2.0"/><inertia ixx="0.0026" ixy="0" ixz="0" iyy="0.0455" iyz="0" izz="0.0455"/></inertial>
    <visual><origin xyz="0.25 0 0"/><geometry><box size="0.5 0.05 0.05"/></geometry></visual>
    <collision><origin xyz="0.25 0 0"/><geometry><box size="0.5 0.05 0.05"/></geometry></collision>
  </link>
  <joint name="j2" type="revolute"><parent link="l1"/><child link="l2"/><origin xyz="0.5 0 0"/><axis xyz="0 0 1"/>
    <limit lower="-3" upper="3" effort="50" velocity="5"/></joint>
  <link name="l2">
    <inertial><origin xyz="0.2 0 0"/><mass value="1.0"/><inertia ixx="0.001" ixy="0" ixz="0" iyy="0.0135" iyz="0" izz="0.0135"/></inertial>
  </link>
  <joint name="j3" type="revolute"><parent link="l2"/><child link="l3"/><origin xyz="0.4 0 0"/><axis xyz="0 0 1"/>
    <limit lower="-3" upper="3" effort="50" velocity="5"/></joint>
  <link name="l3">
    <inertial><origin xyz="0.15 0 0"/><mass value="0.5"/><inertia ixx="0.0005" ixy="0" ixz="0" iyy="0.004" iyz="0" izz="0.004"/></inertial>
    <visual><origin xyz="0.15 0 0"/><geometry><cylinder radius="0.03" length="0.3"/></geometry></visual>
  </link>
  <joint name="tool" type="fixed"><parent link="l3"/><child link="tool0"/><origin xyz="0.3 0 0"/></joint>
  <link name="tool0"/>
</robot>
"""


@pytest.fixture(scope="module")
def bodyless(tmp_path_factory):
    path = tmp_path_factory.mktemp("urdf") / "bodyless.urdf"
    path.write_text(BODYLESS)
    return path


def test_links_with_visual_geometry_or_mass_only_get_collision_geometry_and_a_note(bodyless):
    robot = Robot.load(bodyless, end_effector="tool0")
    assert robot.link_names == ["l1", "l2", "l3"]  # tool0 is a massless frame
    visual, inertia = robot.notes
    assert "visual geometry only" in visual and "l3" in visual
    assert "inertia ellipsoid" in inertia and "l2 (1 kg" in inertia
    # l2's ellipsoid reproduces its inertia: I_xx = m (b^2 + c^2) / 5
    geom = robot.collision_model.geometryObjects[robot.link("l2").geometry_ids[0]]
    a, b, c = sorted(np.asarray(geom.geometry.radii))[::-1]
    assert 1.0 / 5 * (b * b + c * c) == pytest.approx(0.001, rel=1e-9)
    np.testing.assert_allclose(geom.placement.translation, [0.2, 0, 0], atol=1e-12)


def test_an_override_makes_a_massless_frame_a_link(bodyless, tmp_path):
    data = {"robot": {"urdf": str(bodyless), "end_effector": "tool0", "initial_q": [0.3, 0.6, 0.4]},
            "ellipsoids": {"overrides": {"tool0": {"radii": [0.03, 0.03, 0.03]}}},
            "task": {"kind": "position_xy", "trajectory": {"type": "minimum_jerk", "duration": 1.0,
                                                          "displacement": [0.05, 0, 0]}},
            "simulation": {"duration": 0.02}}
    experiment = build_experiment(config_from_dict(data, str(tmp_path / "c.yaml")))
    assert "tool0" in experiment.robot.link_names
    np.testing.assert_allclose(experiment.ellipsoids["tool0"].radii, 0.03)
    data["ellipsoids"]["overrides"] = {"nowhere": {"radii": [0.03, 0.03, 0.03]}}
    with pytest.raises(ConfigError, match="overrides.nowhere: unknown link.*without geometry.*tool0"):
        build_experiment(config_from_dict(data, str(tmp_path / "c.yaml")))


# ---- 4. initial_q within the URDF's limits ---------------------------------------------------

def test_initial_q_outside_the_urdf_limits_is_refused_naming_the_joint():
    with pytest.raises(ConfigError, match=r"outside the URDF's position limits: joint4 = 4 \(limits \[-3.14159"):
        build_experiment(paper_config(**{"robot.initial_q": [0, 0.6, 1.2, 4.0]}))


def test_without_initial_q_a_neutral_pose_outside_the_limits_or_singular_is_moved_and_said(bodyless, tmp_path):
    data = {"robot": {"urdf": str(bodyless), "end_effector": "tool0"},  # neutral: stretched out, singular
            "task": {"kind": "position_xy", "trajectory": {"type": "minimum_jerk", "duration": 1.0,
                                                          "displacement": [-0.05, 0, 0]}},
            "simulation": {"duration": 0.02}}
    experiment = build_experiment(config_from_dict(data, str(tmp_path / "c.yaml")))
    assert any("neutral pose is singular" in w for w in experiment.warnings)
    assert experiment.simulator.state.update(experiment.q0, experiment.v0).manipulability > 2e-3
    again = build_experiment(config_from_dict(data, str(tmp_path / "c.yaml")))
    np.testing.assert_array_equal(again.q0, experiment.q0)  # seeded: the same start every time


# ---- 5. gains of the wrong sign --------------------------------------------------------------

@pytest.mark.parametrize("key, value, message", [
    ("controller.kp", -100.0, "controller.kp: Value error, kp must be > 0"),
    ("controller.kp", [100.0, 0.0, 100.0], "kp must be > 0"),
    ("controller.kv", -20.0, "kv must be >= 0"),
    ("controller.kn", [10.0, -1.0, 10.0, 10.0], "kn must be >= 0"),
    ("controller.alpha_avoid", 0.3, "alpha_avoid must be <= 0"),
    ("controller.alpha_manipulability", -0.1, "alpha_manipulability must be >= 0"),
    ("controller.safety.joint_limit_gain", -10.0, "joint_limit_gain: Input should be greater than 0"),
    ("controller.safety.barrier_gain", -1.0, "barrier_gain: Input should be greater than 0"),
])
def test_a_gain_of_the_wrong_sign_is_refused_by_key_path(key, value, message):
    with pytest.raises(ConfigError, match=message):
        paper_config(**{key: value})


def test_the_library_refuses_a_negative_gain_too(paper_arm):
    with pytest.raises(CollidabilityError, match="kv must be finite and >= 0"):
        RedundancyController(paper_arm, gains=ControllerGains(kv=-1.0))


# ---- 6. a missing URDF ------------------------------------------------------------------------

def test_a_missing_urdf_is_named_with_exit_code_2_and_leaves_no_folder(tmp_path):
    cfg = write_yaml(tmp_path / "c.yaml", paper(robot={"urdf": "nowhere/arm.urdf"}))
    with pytest.raises(RobotLoadError, match=r"robot.urdf: URDF file not found: .*nowhere/arm.urdf"):
        run_experiment(load_config(cfg), tmp_path / "out")
    assert not (tmp_path / "out").exists()
    result = runner.invoke(app, ["run", str(cfg), "-q", "--out", str(tmp_path / "out")])
    assert result.exit_code == 2 and "URDF file not found" in result.output and not (tmp_path / "out").exists()


# ---- 8. a run into an earlier run's folder ---------------------------------------------------

def test_a_run_into_an_earlier_runs_folder_leaves_none_of_its_plots_or_playback(tmp_path):
    out = tmp_path / "run"
    first = run_experiment(paper_config(**{"outputs.plots": True, "outputs.playback": True}), out)
    written = {p.name for p in first.files}
    assert written <= set(RUN_OUTPUT_FILES) and {"paths.png", "playback.html"} <= written  # the list cannot drift
    (out / "notes.txt").write_text("mine")
    second = run_experiment(paper_config(), out)
    assert {p.name for p in out.iterdir()} == {p.name for p in second.files} | {"notes.txt"}


# ---- 9, 10. the CLI's named errors -------------------------------------------------------------

@pytest.mark.parametrize("args, message", [
    (["sweep", "--workers", "0"], "Invalid value for '--workers'"),
    (["sweep", "--workers", "-2"], "Invalid value for '--workers'"),
    (["sweep", "--seed", "-5"], "Invalid value for '--seed'"),
    (["sweep", "--controllers", ","], "names no variant"),
    (["compare", "--measures", ",,,"], "names no measure"),
])
def test_cli_options_that_make_no_sense_are_named_with_exit_code_2(tmp_path, args, message):
    result = runner.invoke(app, [*args, "--out", str(tmp_path / "o"), "-q"] if args[0] == "sweep"
                           else [*args, "--out", str(tmp_path / "o")])
    assert result.exit_code == 2 and message in result.output, result.output
    assert not (tmp_path / "o" / "results.csv").exists()


def test_an_unreachable_dask_scheduler_is_named(tmp_path, monkeypatch):
    from collidability.experiment import sweep

    monkeypatch.setattr(sweep, "DASK_CONNECT_TIMEOUT", 1)
    result = runner.invoke(app, ["sweep", "--dask-scheduler", "tcp://127.0.0.1:9", "--out", str(tmp_path), "-q"])
    assert result.exit_code == 2 and "cannot reach the Dask scheduler at 'tcp://127.0.0.1:9' within 1 s" in result.output


def test_report_only_on_a_bad_cell_names_the_file_line_and_column(tmp_path):
    path = tmp_path / "results.csv"
    path.write_text("scene,measure,collided,min_clearance_m\n0,none,False,0.1\n1,none,maybe,0.2\n")
    with pytest.raises(CollidabilityError, match=r"results.csv, line 3, column 'collided': 'maybe' is not True or False"):
        read_table(path)
    path.write_text("scene,measure,collided,min_clearance_m\n0,none,False,lots\n")
    result = runner.invoke(app, ["sweep", "--report-only", "--out", str(tmp_path), "--controllers", "none"])
    assert result.exit_code == 2 and "column 'min_clearance_m': 'lots' is not a number" in result.output


def test_compute_with_a_non_finite_time_blames_the_time():
    controller = load_controller(paper_config())
    q = controller.state.q.copy()
    with pytest.raises(InvalidState, match="the time t must be a finite number"):
        controller.compute(float("nan"), q, np.zeros(4))


def test_a_lookahead_enabled_in_yaml_with_the_filter_off_is_refused_unless_the_filter_is_switched_on():
    config = paper_config(**{"controller.safety": {"enabled": False, "lookahead": {"enabled": True}}})
    with pytest.raises(ConfigError, match="lookahead.enabled is true .* but the filter is off"):
        build_experiment(config)
    assert build_experiment(config, safety=True).simulator.lookahead is not None  # run --safety
    assert build_experiment(config, safety=False).simulator.lookahead is None  # a plain compare column


def test_a_prediction_step_longer_than_the_horizon_is_refused():
    with pytest.raises(ConfigError, match=r"prediction_dt \(0.8 s\) must be <= horizon \(0.5 s\)"):
        paper_config(**{"controller.safety": {"enabled": True, "lookahead": {"enabled": True, "horizon": 0.5,
                                                                            "prediction_dt": 0.8}}})


def test_the_library_refuses_a_prediction_step_longer_than_the_horizon():
    with pytest.raises(CollidabilityError, match="prediction_dt"):
        LookaheadSettings(horizon=0.5, prediction_dt=0.8)


def test_duplicate_obstacle_names_are_refused():
    obstacles = paper()["obstacles"]
    for o in obstacles:
        o["name"] = "ball"
    with pytest.raises(ConfigError, match=r"obstacle names must be unique.*\['ball'\] repeat"):
        paper_config(obstacles=obstacles)


def test_a_yaml_key_given_twice_is_refused_naming_the_key_and_both_lines(tmp_path):
    text = default_config_path().read_text().replace("simulation:\n", "simulation:\n  dt: 0.002\n", 1)
    path = tmp_path / "twice.yaml"
    path.write_text(text)
    with pytest.raises(ConfigError, match=r"malformed YAML .* key 'dt' is given twice \(first on line \d+\)"):
        load_config(path)


# ---- 12. joint-limit events with continuous joints -------------------------------------------

CONTINUOUS = """<?xml version="1.0"?>
<robot name="wheel_arm">
  <link name="base"/>
  <joint name="wheel" type="continuous"><parent link="base"/><child link="l1"/><axis xyz="0 0 1"/></joint>
  <link name="l1"><inertial><mass value="1"/><inertia ixx="0.01" ixy="0" ixz="0" iyy="0.01" iyz="0" izz="0.01"/></inertial></link>
  <joint name="lift" type="prismatic"><parent link="l1"/><child link="l2"/><axis xyz="0 0 1"/>
    <limit lower="0" upper="0.31" effort="50" velocity="1"/></joint>
  <link name="l2"><inertial><mass value="1"/><inertia ixx="0.01" ixy="0" ixz="0" iyy="0.01" iyz="0" izz="0.01"/></inertial></link>
</robot>
"""


def test_joint_limit_events_count_on_models_with_continuous_joints(tmp_path):
    path = tmp_path / "wheel_arm.urdf"
    path.write_text(CONTINUOUS)
    robot = Robot.load(path, end_effector="l2")
    assert (robot.nq, robot.nv) == (3, 2)  # the wheel's (cos, sin) shift q's indices from v's
    q = np.tile(robot.neutral(), (5, 1))
    q[1:5, 2] = [0.5, 0.4, 0.1, -0.2]  # above its 0.31 m for two steps (one crossing), back, then below 0
    events = joint_limit_events(robot, q, np.array([0.0, 0.1, 0.2, 0.3, 0.4]))
    assert [(e["joint"], e["time"], e["value"]) for e in events] == [("lift", 0.1, 0.5), ("lift", 0.4, -0.2)]


MIMIC = """<?xml version="1.0"?>
<robot name="mimic_arm">
  <link name="base"/>
  <joint name="j1" type="revolute"><parent link="base"/><child link="l1"/><axis xyz="0 0 1"/>
    <limit lower="-3" upper="3" effort="50" velocity="5"/></joint>
  <link name="l1"><collision><origin xyz="0.2 0 0"/><geometry><box size="0.4 0.05 0.05"/></geometry></collision></link>
  <joint name="j2" type="revolute"><parent link="l1"/><child link="l2"/><origin xyz="0.4 0 0"/><axis xyz="0 0 1"/>
    <limit lower="-3" upper="3" effort="50" velocity="5"/><mimic joint="j1" multiplier="2" offset="0.1"/></joint>
  <link name="l2"><collision><origin xyz="0.2 0 0"/><geometry><box size="0.4 0.05 0.05"/></geometry></collision></link>
  <joint name="j3" type="revolute"><parent link="l2"/><child link="l3"/><origin xyz="0.4 0 0"/><axis xyz="0 0 1"/>
    <limit lower="-3" upper="3" effort="50" velocity="5"/></joint>
  <link name="l3"><collision><origin xyz="0.2 0 0"/><geometry><box size="0.4 0.05 0.05"/></geometry></collision></link>
</robot>
"""


def test_a_mimic_joint_is_locked_at_its_relation_and_said(tmp_path):
    path = tmp_path / "mimic.urdf"
    path.write_text(MIMIC)
    robot = Robot.load(path, end_effector="l3", locked_joints=["j1"], locked_q={"j1": 0.2})
    assert robot.joint_names == ["j3"]
    assert robot.notes == ["joint 'j2' mimics 'j1'; it is locked at 0.5 (the mimic relation at 'j1' = 0.2; "
                           "Pinocchio's URDF model would move it freely)"]
    data = robot.model.createData()
    pin.framesForwardKinematics(robot.model, data, robot.neutral())
    l3 = data.oMf[robot.model.getFrameId("l3")]
    np.testing.assert_allclose(l3.translation[:2], 0.4 * np.array([np.cos(0.2), np.sin(0.2)])
                               + 0.4 * np.array([np.cos(0.7), np.sin(0.7)]), atol=1e-12)


# ---- 11. many obstacles: the pairs that cannot matter cost next to nothing --------------------

def test_the_filters_broad_phase_keeps_every_row_of_the_full_pass():
    """Far spheres added to a scene change no row and no torque of the filter (the broad phase
    is exact), and the rows match the unselected pass's entering pairs."""
    from collidability.measures.base import SceneSample

    experiment = build_experiment(load_config(Path(default_config_path()).parent / "panda_crossing.yaml"),
                                  safety=True)
    safety, state = experiment.safety, experiment.simulator.state
    rng = np.random.default_rng(3)
    for _ in range(5):
        q = experiment.q0 + rng.normal(size=experiment.robot.nv) * 0.2
        state.update(q, rng.normal(size=experiment.robot.nv) * 0.5)
        near = state.ee_position + rng.normal(size=(4, 3)) * 0.3
        direction = rng.normal(size=(200, 3))
        far = 3.0 * direction / np.linalg.norm(direction, axis=1)[:, None]
        positions = np.vstack([near, far])
        velocities = rng.normal(size=(len(positions), 3)) * 0.5
        radii = np.full(len(positions), 0.05)
        scene = SceneSample.of_spheres(0.0, positions, velocities, radii, np.zeros(3), np.zeros_like(positions))
        safety.links.update(state)
        rows = safety.obstacle_rows(state, scene, update_links=False)
        everything = safety.obstacle_rows(state, scene, select=False, update_links=False)
        h, hdot = everything.h, everything.hdot
        enter = (h <= safety.settings.activation_distance) | ((hdot < 0) & (h <= -hdot * safety.settings.horizon))
        assert rows.pairs.tolist() == everything.pairs[enter].tolist()
        np.testing.assert_array_equal(rows.jacobian, everything.jacobian[enter])
        np.testing.assert_array_equal(rows.lower, everything.lower[enter])
        near_only = SceneSample.of_spheres(0.0, near, velocities[:4], radii[:4], np.zeros(3), np.zeros((4, 3)))
        tau = experiment.controller.torque_limits * rng.uniform(-0.5, 0.5, experiment.robot.nv)
        np.testing.assert_array_equal(safety.filter(state, scene, tau).tau, safety.filter(state, near_only, tau).tau)


def test_the_influence_distance_drops_only_far_pairs_within_the_stated_bound():
    from collidability.measures import CollidabilityMeasure
    from collidability.measures.base import SceneSample
    from collidability.state import RobotState

    robot = Robot.load("panda")
    from collidability.geometry import fit_link_ellipsoids

    ellipsoids = fit_link_ellipsoids(robot)
    exact = CollidabilityMeasure(robot, ellipsoids)
    cut = CollidabilityMeasure(robot, ellipsoids, influence_distance=0.4)
    reference = CollidabilityMeasure(robot, ellipsoids, influence_distance=0.4, backend="numpy")
    rng = np.random.default_rng(5)
    state = RobotState(robot)
    for _ in range(5):
        state.update(pin.randomConfiguration(robot.model) * 0.5, rng.normal(size=robot.nv))
        positions = state.ee_position + rng.normal(size=(60, 3)) * 0.8
        scene = SceneSample(0.0, positions, rng.normal(size=(60, 3)) * 0.4, np.full(60, 0.04),
                            np.array([0.1, 0.0, -0.05]))
        full, kept, twin = exact.evaluate_detailed(state, scene), cut.evaluate_detailed(state, scene), \
            reference.evaluate_detailed(state, scene)
        dropped = (kept.pair_values == 0) & (full.pair_values != 0)
        assert dropped.any() and (kept.pair_values != 0).any()
        np.testing.assert_array_equal(kept.pair_values[~dropped], full.pair_values[~dropped])  # the others untouched
        assert full.value - kept.value <= dropped.sum() / 0.4  # each left-out c_ij <= 1 / influence
        assert np.all(full.pair_values[dropped] <= 1 / 0.4)
        np.testing.assert_allclose(twin.pair_values, kept.pair_values, rtol=1e-9, atol=1e-12)  # numpy twin agrees
        np.testing.assert_allclose(twin.gradient, kept.gradient, rtol=1e-7, atol=1e-9)
