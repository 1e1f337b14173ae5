"""MuJoCo as a second physics engine: the same model, the same trajectories, real contacts.

Tolerances. Both engines integrate the same ODE, ``M thetaddot + N = tau`` with ``tau`` held
over each step, by the same classical RK4 tableau at the same dt. They differ only in round-off:
MuJoCo factorises the CRB mass matrix where Pinocchio runs ABA, so each evaluation of
``thetaddot`` differs by about 1e-15 relative. Over the paper scene's 6000 closed-loop steps the
joints were observed to differ by 7e-15 rad and 2e-13 rad/s. A modelling difference is far
larger: a 1e-6 relative error in link 4's mass and inertia moves them by 1e-7 rad and 8e-7 rad/s
(``test_the_tolerance_catches_a_one_ppm_inertia_error``). So the trajectories are held to 1e-8,
which round-off clears by five orders and such an error fails.
"""

import numpy as np
import pinocchio as pin
import pytest

mujoco = pytest.importorskip("mujoco")

from collidability.engines import PinocchioEngine, make_engine  # noqa: E402
from collidability.engines.mujoco_engine import MujocoEngine  # noqa: E402
from collidability.errors import CollidabilityError  # noqa: E402
from collidability.experiment.config import default_config_path, load_config  # noqa: E402
from collidability.experiment.run import build_experiment, run_experiment  # noqa: E402
from collidability.obstacles import Scene, SphereObstacle, UniformMotion  # noqa: E402
from collidability.robot import Robot  # noqa: E402
from collidability.robot_registry import registry  # noqa: E402

TRAJECTORY_TOL = 1e-8


def _with_engine(config, engine):
    config = config.model_copy(deep=True)
    config.simulation.engine = engine
    return config


@pytest.mark.parametrize("name", sorted(registry()))
def test_the_mujoco_model_has_pinocchios_mass_matrix_and_bias_forces(name):
    """Placements, axes, masses, centres of mass, inertias and gravity all carry over."""
    robot = Robot.load(name)
    engine = MujocoEngine(robot, Scene([]), 1e-3)
    m, d = engine.mj_model, engine.mj_data
    data = robot.model.createData()
    rng = np.random.default_rng(3)
    for _ in range(5):
        q = pin.randomConfiguration(robot.model, np.clip(robot.model.lowerPositionLimit, -3, 3),
                                    np.clip(robot.model.upperPositionLimit, -3, 3))
        v = rng.normal(size=robot.nv)
        d.qpos[:], d.qvel[:] = engine.to_mujoco(q), v
        mujoco.mj_forward(m, d)
        mass = np.zeros((m.nv, m.nv))
        mujoco.mj_fullM(m, d, mass)
        reference = pin.crba(robot.model, data, q)
        reference = np.triu(reference) + np.triu(reference, 1).T
        np.testing.assert_allclose(mass, reference, atol=1e-12 * max(1.0, np.abs(reference).max()))
        np.testing.assert_allclose(d.qfrc_bias, pin.nonLinearEffects(robot.model, data, q, v),
                                   atol=1e-10 * max(1.0, np.abs(d.qfrc_bias).max()))
        np.testing.assert_allclose(engine.to_pinocchio(engine.to_mujoco(q)), q, atol=1e-12)


def test_one_free_step_matches_pinocchio_rk4():
    robot = Robot.load("panda")
    q = np.array([0.0, -0.3, 0.0, -2.2, 0.0, 2.0, 0.8])
    v, tau = np.linspace(-0.5, 0.5, 7), np.linspace(-3, 3, 7)
    for integrator in ("rk4", "euler"):
        a = MujocoEngine(robot, Scene([]), 1e-3, integrator).step(q, v, tau, 0.0)
        b = PinocchioEngine(robot.model, 1e-3, integrator).step(q, v, tau, 0.0)
        np.testing.assert_allclose(a[0], b[0], atol=1e-13)
        np.testing.assert_allclose(a[1], b[1], atol=1e-11)


@pytest.fixture(scope="module")
def paper_runs():
    config = load_config(default_config_path())
    return {(engine, measure): run_experiment(_with_engine(config, engine), None, measure=measure, plots=False,
                                              playback=False)
            for engine in ("pinocchio", "mujoco") for measure in ("collidability", "min_distance", "none")}


@pytest.mark.parametrize("measure", ["collidability", "min_distance"])
def test_on_a_contact_free_scene_the_engines_trajectories_agree(paper_runs, measure):
    ours, theirs = paper_runs["mujoco", measure], paper_runs["pinocchio", measure]
    assert ours.metrics["contact_steps"] == 0 and ours.metrics["engine"] == "mujoco"
    assert theirs.metrics["contact_steps"] is None and theirs.metrics["engine"] == "pinocchio"
    np.testing.assert_allclose(ours.log.q, theirs.log.q, atol=TRAJECTORY_TOL)
    np.testing.assert_allclose(ours.log.dq, theirs.log.dq, atol=TRAJECTORY_TOL)
    np.testing.assert_allclose(ours.log.tau, theirs.log.tau, atol=1e-5)  # gains of ~1e3 on q


def test_the_tolerance_catches_a_one_ppm_inertia_error(paper_runs):
    experiment = build_experiment(_with_engine(load_config(default_config_path()), "mujoco"), duration=3.0)
    model = experiment.simulator.engine.mj_model
    model.body_mass[4] *= 1 + 1e-6
    model.body_inertia[4] *= 1 + 1e-6
    log = experiment.simulator.run(experiment.q0, experiment.v0, 3.0)
    reference = paper_runs["pinocchio", "collidability"].log
    assert np.abs(log.dq - reference.dq[: log.steps]).max() > 10 * TRAJECTORY_TOL


def test_the_paper_scene_keeps_the_papers_claims_in_mujoco(paper_runs):
    """tests/test_reproduction.py's claims, with MuJoCo's own contacts as the collision test."""
    runs = {m: paper_runs["mujoco", m].metrics for m in ("collidability", "min_distance", "none")}
    assert runs["none"]["collided"] and runs["none"]["contact_steps"] > 0
    for measure in ("collidability", "min_distance"):
        m = runs[measure]
        assert not m["collided"] and m["contact_steps"] == 0 and m["max_penetration_m"] == 0.0
        assert m["torque_bound_violations"] == 0 and m["final_tracking_error_m"] < 1e-7
    for key in ("peak_torque_inf_norm_nm", "mean_torque_inf_norm_nm", "nullspace_torque_integral"):
        assert runs["collidability"][key] <= 0.9 * runs["min_distance"][key], key


def test_without_avoidance_the_obstacle_really_pushes_the_arm(paper_runs):
    """Pinocchio lets the sphere pass through link 4 (-0.25 m); in MuJoCo it collides and pushes."""
    ours, theirs = paper_runs["mujoco", "none"], paper_runs["pinocchio", "none"]
    contact = ours.log.engine_contacts > 0
    assert contact.sum() == ours.metrics["contact_steps"] > 100
    assert 0 < ours.metrics["max_penetration_m"] < 0.05  # soft contact: millimetres, not the overlap
    assert ours.metrics["min_clearance_m"] > theirs.metrics["min_clearance_m"] + 0.1
    first = np.flatnonzero(contact)[0]
    np.testing.assert_allclose(ours.log.q[:first], theirs.log.q[:first], atol=TRAJECTORY_TOL)
    assert np.abs(ours.log.q[-1] - theirs.log.q[-1]).max() > 1e-3  # the contact moved the arm


def test_mocap_obstacles_follow_their_paths():
    robot = Robot.load("choi_kim_4link")
    obstacles = Scene([SphereObstacle(0.1, UniformMotion(np.array([2.0, 1.0, 1.0]), np.array([0.1, -0.2, 0.0])))])
    engine = MujocoEngine(robot, obstacles, 1e-3)
    q, v = np.array([0.0, 0.6, 1.2, 0.9]), np.zeros(4)
    for k in range(5):
        q, v = engine.step(q, v, np.zeros(4), 0.1 * k)
        np.testing.assert_allclose(engine.mj_data.mocap_pos[0], [2.0 + 0.01 * k, 1.0 - 0.02 * k, 1.0], atol=1e-12)


def test_the_panda_scene_runs_in_both_engines_alike():
    """Meshes, gravity and seven joints: the bundled Panda scene, contact-free for 0.5 s."""
    config = load_config(default_config_path().parent / "panda_crossing.yaml")
    ours, theirs = (run_experiment(_with_engine(config, e), None, duration=0.5, plots=False, playback=False)
                    for e in ("mujoco", "pinocchio"))
    assert ours.metrics["contact_steps"] == 0
    np.testing.assert_allclose(ours.log.q, theirs.log.q, atol=TRAJECTORY_TOL)


@pytest.mark.parametrize("stem, kwargs", [("choi_kim_4link", {}), ("panda_crossing", {"safety": True}),
                                          ("xarm7_crossing", {"safety": True, "lookahead": True}),
                                          ("kinova_crossing", {"safety": True})])  # continuous joints
def test_mujoco_runs_the_compiled_loop_and_matches_the_per_step_path(stem, kwargs):
    """With MuJoCo, the simulator's compiled loop logs each step's row and hands the step to the
    engine (ENGINE_STEP). The log is the per-step path's (``loop="python"``, each step through
    ``ReactiveController.step``), row for row, to 1e-9, with the filter and the look-ahead too."""
    from collidability.experiment.config import bundled_configs

    config = _with_engine(load_config([p for p in bundled_configs() if p.stem == stem][0]), "mujoco")
    logs = {}
    for loop in ("auto", "python"):
        experiment = build_experiment(config, duration=0.6, loop=loop, **kwargs)
        logs[loop] = experiment.simulator.run(experiment.q0, experiment.v0, 0.6)
    compiled, reference = logs["auto"], logs["python"]
    assert (compiled.loop, reference.loop) == ("compiled", "python") and compiled.engine == "mujoco"
    assert compiled.steps == reference.steps == 601
    scale = 1.0 + np.abs(reference.tau).max()
    np.testing.assert_allclose(compiled.tau, reference.tau, rtol=0, atol=1e-9 * scale)
    np.testing.assert_allclose(compiled.q, reference.q, rtol=0, atol=1e-9)
    np.testing.assert_array_equal(compiled.engine_contacts, reference.engine_contacts)
    np.testing.assert_allclose(compiled.obstacle_centers, reference.obstacle_centers, rtol=0, atol=1e-12)
    if kwargs.get("safety"):
        assert compiled.safety_intervened.any()  # the filter worked in these runs
        np.testing.assert_array_equal(compiled.safety_intervened, reference.safety_intervened)
    if kwargs.get("lookahead"):
        np.testing.assert_array_equal(compiled.lookahead_backup, reference.lookahead_backup)


def test_a_mujoco_run_that_diverges_keeps_the_same_steps_in_both_loops():
    """MuJoCo's step diverging inside the compiled loop: the same error, the same kept rows, as
    the per-step Python path."""
    from collidability.errors import SimulationDiverged

    config = _with_engine(load_config(), "mujoco")
    errors = []
    for loop in ("python", "auto"):
        experiment = build_experiment(config, duration=0.2, loop=loop)
        experiment.v0 = np.full(experiment.robot.nv, 2.0e3)  # above the divergence speed after one step
        with pytest.raises(SimulationDiverged) as info:
            experiment.simulator.run(experiment.q0, experiment.v0, 0.2)
        errors.append(info.value)
    assert str(errors[0]) == str(errors[1]) and "diverged" in str(errors[1])
    assert errors[0].log.steps == errors[1].log.steps == 1
    np.testing.assert_allclose(errors[1].log.tau, errors[0].log.tau, rtol=0, atol=1e-9)


def test_engine_choice_errors_and_the_cli_option(tmp_path, monkeypatch):
    import sys

    from typer.testing import CliRunner

    from collidability.cli import app

    robot = Robot.load("planar_3link")
    with pytest.raises(CollidabilityError, match="unknown engine 'bullet'; valid choices: \\['pinocchio', 'mujoco'\\]"):
        make_engine("bullet", robot, Scene([]), 1e-3)
    runner = CliRunner()
    assert "pinocchio|mujoco" in runner.invoke(app, ["run", "--help"]).output.replace(" ", "")
    res = runner.invoke(app, ["run", "--engine", "mujoco", "--duration", "0.05", "--out", str(tmp_path / "r"),
                              "--no-playback", "--no-plots", "-q"])
    assert res.exit_code == 0, res.output
    import json

    metrics = json.loads((tmp_path / "r" / "metrics.json").read_text())
    assert metrics["engine"] == "mujoco" and metrics["contact_steps"] == 0 and metrics["steps"] == 51
    res = runner.invoke(app, ["run", "--engine", "bullet"])
    assert res.exit_code != 0
    monkeypatch.setitem(sys.modules, "mujoco", None)  # as if the extra were not installed
    monkeypatch.delitem(sys.modules, "collidability.engines.mujoco_engine", raising=False)
    with pytest.raises(CollidabilityError, match='pip install "collidability\\[mujoco\\]"'):
        build_experiment(_with_engine(load_config(default_config_path()), "mujoco"))
