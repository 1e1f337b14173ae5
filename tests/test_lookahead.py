"""The look-ahead supervisor (control/lookahead.py): its prediction, its switch, and in the loops."""

import json
import multiprocessing
import os
from pathlib import Path

import numpy as np
import pytest
import yaml
from conftest import random_q

from collidability.control.lookahead import BACKUP, NOMINAL, LookaheadSettings, LookaheadSupervisor, reach_radius
from collidability.errors import CollidabilityError, ConfigError
from collidability.experiment.config import bundled_configs, config_from_dict, load_config
from collidability.experiment.metrics import lookahead_metrics
from collidability.experiment.run import build_experiment
from collidability.measures import MinDistanceMeasure, SceneSample
from collidability.obstacles import Scene, SphereObstacle, UniformMotion
from collidability.state import RobotState

TRAP_SCENE = Path(__file__).resolve().parent / "data" / "study2_panda_crossing_49.yaml"


def _config(stem: str):
    return load_config([p for p in bundled_configs() if p.stem == stem][0])


def _trap_scene(lookahead: dict | None):
    """Study 2's Panda ``crossing`` scene 49 (``tests/data``), with ``controller.safety.lookahead``."""
    config = yaml.safe_load(TRAP_SCENE.read_text())
    if lookahead is not None:
        config["controller"]["safety"]["lookahead"] = lookahead
    return config_from_dict(config, str(TRAP_SCENE))


@pytest.mark.parametrize("field,value,words", [
    ("horizon", 0.0, "horizon must be finite and > 0"),
    ("check_period", -1.0, "check_period must be finite and > 0"),
    ("prediction_dt", 0.0, "prediction_dt must be > 0 s or None"),
    ("resume_clearance", 0.001, "resume_clearance (0.001 m) must be >= switch_clearance (0.01 m)"),
])
def test_bad_settings_name_the_field(field, value, words):
    with pytest.raises(CollidabilityError, match=words.replace("(", r"\(").replace(")", r"\)")):
        LookaheadSettings(**{field: value})


def test_a_config_with_bad_lookahead_names_the_key():
    raw = {"robot": {"name": "choi_kim_4link"}, "controller": {"safety": {"lookahead": {"resume_clearance": 0.0}}}}
    with pytest.raises(ConfigError, match="lookahead"):
        config_from_dict(raw, "test")
    raw["controller"]["safety"]["lookahead"] = {"horizont": 1.0}
    with pytest.raises(ConfigError, match="horizont"):
        config_from_dict(raw, "test")


def test_the_supervisor_needs_the_filter():
    from collidability.control.reactive import ReactiveController

    experiment = build_experiment(_config("panda_crossing"), safety=True)
    supervisor = _supervisor(experiment)
    with pytest.raises(CollidabilityError, match="needs the safety filter"):
        ReactiveController(experiment.robot, experiment.controller, experiment.trajectory, experiment.obstacles,
                           None, lookahead=supervisor)


@pytest.mark.parametrize("name", ["panda", "choi_kim_4link", "xarm7"])
def test_reach_radius_bounds_every_link_ellipsoid_from_the_base(name):
    from collidability.geometry import fit_link_ellipsoids
    from collidability.robot import Robot

    robot = Robot.load(name)
    ellipsoids = fit_link_ellipsoids(robot)
    experiment_links = MinDistanceMeasure(robot, ellipsoids, links=list(ellipsoids), geometry="ellipsoid").links
    moving = experiment_links.joint_ids != 0
    reach = reach_radius(robot, experiment_links.joint_ids[moving], experiment_links.center_joint[moving],
                         experiment_links.radii[moving])
    rng = np.random.default_rng(70)
    state, far = RobotState(robot), 0.0
    for _ in range(300):
        state.place(random_q(robot, rng))
        experiment_links.update(state)
        far = max(far, float(np.max(np.linalg.norm(experiment_links.centers[moving], axis=1)
                                    + experiment_links.radii[moving].max(axis=1))))
    assert far <= reach  # an upper bound ...
    assert reach <= 2.0 * far  # ... and not a useless one


def _supervisor(experiment, **settings) -> LookaheadSupervisor:
    return LookaheadSupervisor(**_supervisor_args(experiment), settings=LookaheadSettings(enabled=True, **settings))


def test_the_prediction_is_the_escape_check_run_from_that_state():
    """With ``prediction_dt=None`` the prediction is the escape check's own run (HoldController
    under the filter, at the control period) from the same state: the same least ellipsoid
    clearance, but for its 10 ms sampling. With the default 8 ms step it is an approximation:
    within 1 mm here (the Panda study scene 49 from its state at 0.7 s, where the backup dodges;
    over longer horizons with fast dodges it can be off by centimetres, which the hysteresis and
    the frequent checks absorb)."""
    config = _trap_scene(None)
    run = build_experiment(config, "min_distance", safety=True)
    log = run.simulator.run(run.q0, run.v0, 0.7)
    q, v, t0 = log.q[-1].copy(), log.dq[-1].copy(), float(log.t[-1])
    positions, velocities = run.obstacles.sample(t0).spheres[:2]
    radii = run.obstacles.radii
    exact = _supervisor(run, prediction_dt=None, horizon=1.0)
    predicted = exact.predicted_clearance(q, v, positions, velocities, radii)
    escape = build_experiment(config, escape=True)
    moved = Scene([SphereObstacle(r, UniformMotion(p, u)) for p, u, r in zip(positions, velocities, radii)])
    escape.simulator.obstacles = escape.simulator.reactive.obstacles = moved
    held = escape.simulator.run(q, v, 1.0)
    measure = MinDistanceMeasure(run.robot, run.ellipsoids, links=exact._links, geometry="ellipsoid")
    state, least = RobotState(run.robot), np.inf
    for k in range(held.steps):
        state.place(held.q[k])
        scene = SceneSample.of_spheres(0.0, held.obstacle_centers[k], np.zeros((len(radii), 3)), radii, np.zeros(3))
        least = min(least, float(measure.compute_distances(state, scene).min()))
    assert 0.0 <= predicted - least <= 1e-4  # sampled every 10 ms against every step
    coarse = _supervisor(run, horizon=1.0).predicted_clearance(q, v, positions, velocities, radii)
    assert abs(coarse - least) <= 1e-3


class _Scripted(LookaheadSupervisor):
    """A supervisor whose predictions are read from a list."""

    def __init__(self, experiment, values, **settings):
        super().__init__(**_supervisor_args(experiment), settings=LookaheadSettings(enabled=True, **settings))
        self.values = list(values)
        self.asked_below: list[float] = []

    def predicted_clearance(self, q, v, positions, velocities, radii, stop_below=-np.inf, half_spaces=None, primitives=None):
        self.checks += 1
        self.asked_below.append(stop_below)
        self.last_clearance = self.values.pop(0)
        return self.last_clearance


def _supervisor_args(experiment) -> dict:
    sim = experiment.simulator
    return {"robot": experiment.robot, "ellipsoids": experiment.ellipsoids, "safety_settings": experiment.safety.settings,
            "dt": sim.dt, "integrator": sim.integrator, "trajectory": experiment.trajectory,
            "reference_qs": (experiment.q0,), "torque_limits": experiment.controller.torque_limits}


def test_the_switch_rules():
    experiment = build_experiment(_config("panda_crossing"), safety=True)
    scene = SceneSample.of_spheres(0.0, np.zeros((1, 3)), np.zeros((1, 3)), np.ones(1), np.zeros(3))
    q, v = experiment.q0, np.zeros(experiment.robot.nv)
    sup = _Scripted(experiment, [0.05, 0.005, 0.015, 0.03, -0.01, 0.004], check_period=0.1, resume_check_period=0.2)
    assert sup.before_step(0.0, q, v, scene) is None and sup.checks == 0  # not armed: the filter never acted
    sup.note_filter(True)
    assert sup.before_step(0.0, q, v, scene) is None and sup.mode == NOMINAL  # 0.05 m ahead: keep the law
    assert sup.before_step(0.0, q, v, scene) is None and sup.checks == 1  # the same step: one check
    sup.note_filter(True)
    assert sup.before_step(0.05, q, v, scene) is None and sup.checks == 1  # within check_period
    assert sup.before_step(0.1, q, v, scene) == "switched" and sup.mode == BACKUP  # 0.005 in [0, 0.01)
    assert sup.asked_below == [0.0, 0.0]  # in nominal mode only a negative prediction settles it early
    assert sup.before_step(0.2, q, v, scene) is None and sup.checks == 2  # backup: every 0.2 s, armed or not
    assert sup.before_step(0.3, q, v, scene) is None and sup.mode == BACKUP  # 0.015 < resume_clearance 0.02
    assert sup.before_step(0.5, q, v, scene) == "resumed" and sup.mode == NOMINAL  # 0.03 >= 0.02
    assert sup.asked_below[2:] == [0.02, 0.02]
    sup.note_filter(True)
    assert sup.before_step(0.6, q, v, scene) is None and sup.mode == NOMINAL  # -0.01: the backup collides too
    sup.note_filter(False)
    assert sup.before_step(0.7, q, v, scene) is None and sup.checks == 5  # not armed since the last check
    sup.note_filter(True)
    assert sup.before_step(0.7, q, v, scene) == "switched"
    assert (sup.switches, sup.resumes) == (2, 1)
    sup.reset()
    assert sup.mode == NOMINAL and sup.checks == 0 and sup.pending_check_time() is None


def test_lookahead_metrics_count_the_backup_stretches():
    from collidability.simulation import SimulationLog

    log = SimulationLog.allocate(8, 1, 1, 3, 0, [], 0.01)
    log.steps = 7
    log.lookahead_backup[:7] = [True, True, False, True, False, False, True]
    log.lookahead_checks, log.lookahead_time_s = 5, 0.25
    assert lookahead_metrics(log) == {"lookahead_switches": 3, "lookahead_checks": 5, "lookahead_time_s": 0.25}
    assert log.run_metrics()["lookahead_backup_steps"] == 4  # declared on the log's array


@pytest.mark.parametrize("variant", ["min_distance", "collidability"])
def test_the_study_trap_scene_is_avoided_with_the_lookahead(variant):
    """Study 2's Panda ``crossing`` scene 49: under the filter alone both measures walk into the
    trap (docs/study2.md) and collide; with the look-ahead, the backup takes over before it
    closes and the arm keeps its clearance."""
    from collidability.experiment.run import run_experiment

    without = run_experiment(_trap_scene(None), measure=variant, safety=True,
                             plots=False, playback=False, notices=False).metrics
    with_lookahead = run_experiment(_trap_scene({"enabled": True}), measure=variant,
                                    safety=True, plots=False, playback=False, notices=False).metrics
    assert without["collided"] and without["lookahead_checks"] == 0
    assert not with_lookahead["collided"] and with_lookahead["min_clearance_m"] > 0.005
    assert with_lookahead["lookahead_switches"] >= 1 and with_lookahead["lookahead_backup_steps"] > 0


def _both_loops(experiment):
    """The experiment's run in the Python loop and in the compiled loop; both hand over to the
    backup at the same steps, after the same number of checks."""
    sim = experiment.simulator
    logs = {}
    for loop in ("python", "compiled"):
        sim.loop = loop
        logs[loop] = sim.run(experiment.q0, experiment.v0, experiment.duration)
    a, b = logs["python"], logs["compiled"]
    assert (a.loop, b.loop) == ("python", "compiled")
    assert a.lookahead_backup.any() and np.array_equal(a.lookahead_backup, b.lookahead_backup)
    assert a.lookahead_checks == b.lookahead_checks > 0
    return a, b


@pytest.mark.parametrize("solver", ["active_set", "quadprog"])
def test_the_compiled_loop_switches_where_the_python_loop_does(solver):
    """The same scene in both loops: the same checks, the same steps run by the backup. With the
    compiled filter the same trajectory to 1e-9 (both run the filter's compiled step; the
    compiled loop returns to Python at the filter's first intervention, which arms the next
    check, as the Python loop's step does). With quadprog, the scene's stored solver (its QP and
    link-link rows in Python, coal's distances), the trajectories are as close as the Python loop
    is to itself when q0 moves by 1e-14 (coal's link-link rows make such runs round-off
    sensitive: docs/engines.md)."""
    config = _trap_scene({"enabled": True})
    config.controller.safety.solver = solver
    experiment = build_experiment(config, "min_distance", safety=True)
    sim = experiment.simulator
    assert sim.compiled_loop_reason() is None and experiment.safety.compiled == (solver == "active_set")
    a, b = _both_loops(experiment)
    if solver == "active_set":
        assert b.python_steps == 0
        assert np.abs(a.q - b.q).max() <= 1e-9 and np.abs(a.tau - b.tau).max() <= 1e-7
        return
    sim.loop = "python"
    q0 = experiment.q0.copy()
    q0[0] += 1e-14
    nudged = sim.run(q0, experiment.v0, experiment.duration)
    assert np.abs(a.q - b.q).max() <= 10.0 * np.abs(a.q - nudged.q).max() + 1e-9


def test_a_prediction_that_fails_counts_as_unsafe(monkeypatch):
    """A backup run that fails (here: made to diverge) is no ground to hand over, nor to resume."""
    from collidability.errors import SimulationDiverged
    from collidability.simulation import Simulator

    experiment = build_experiment(_config("panda_crossing"), safety=True)
    sup = _supervisor(experiment)

    def diverge(self, *args, **kwargs):  # the prediction's run, failing at its first slice
        raise SimulationDiverged("diverged", step=3)
        yield

    monkeypatch.setattr(Simulator, "run_slices", diverge)
    scene = SceneSample.of_spheres(0.0, np.array([[0.4, 0.0, 0.5]]), np.array([[0.0, 0.0, -0.3]]), np.array([0.05]),
                                np.zeros(3))  # moving: a static sphere gives no prediction at all
    sup.note_filter(True)
    assert sup.before_step(0.0, experiment.q0, np.zeros(experiment.robot.nv), scene) is None
    assert sup.mode == NOMINAL and sup.last_clearance == -np.inf and sup.failed_predictions == 1


def test_variant_names_with_the_lookahead():
    from collidability.experiment.variants import parse_variant

    v = parse_variant("collidability+safety+lookahead")
    assert (v.measure, v.safety, v.priority, v.lookahead) == ("collidability", True, None, True)
    v = parse_variant("min_distance+safety_task+lookahead")
    assert (v.measure, v.safety, v.priority, v.lookahead) == ("min_distance", True, "task", True)
    assert parse_variant("collidability+safety").lookahead is None
    with pytest.raises(ConfigError, match=r"\+lookahead"):
        parse_variant("collidability+lookahead")  # the look-ahead needs the filter


def test_cli_run_with_the_lookahead(tmp_path):
    from typer.testing import CliRunner

    from collidability.cli import app

    runner = CliRunner()
    res = runner.invoke(app, ["run", "--lookahead", "--no-safety", "--duration", "0.05", "--quiet",
                              "--out", str(tmp_path / "a")])
    assert res.exit_code == 2 and "needs the safety filter" in res.output
    config = [p for p in bundled_configs() if p.stem == "panda_crossing"][0]
    res = runner.invoke(app, ["run", str(config), "--lookahead", "--safety", "--duration", "0.4", "--quiet",
                              "--no-playback", "--no-plots", "--out", str(tmp_path / "b")])
    assert res.exit_code == 0, res.output
    metrics = json.loads((tmp_path / "b" / "metrics.json").read_text())
    assert metrics["lookahead_checks"] > 0  # the filter acts from 0.23 s, so the supervisor predicts
    assert "lookahead_checks" in res.output


def test_static_obstacles_are_left_to_the_filter():
    """Only moving obstacles count: an obstacle at rest touching the held arm gives no prediction
    (it cannot close in), and beside a moving one it is in the prediction but not its figure."""
    experiment = build_experiment(_config("panda_crossing"), safety=True)
    sup = _supervisor(experiment, horizon=0.3)
    q, v = experiment.q0, np.zeros(experiment.robot.nv)
    state = RobotState(experiment.robot).update(q, v)
    hand = state.ee_position.copy()
    at_rest = sup.predicted_clearance(q, v, hand[None, :], np.zeros((1, 3)), np.array([0.05]))
    assert at_rest == np.inf and sup.prediction_time_s == 0.0
    far = hand + np.array([1.5, 0.0, 0.0])
    both = sup.predicted_clearance(q, v, np.array([hand, far]), np.array([[0.0, 0.0, 0.0], [0.1, 0.0, 0.0]]),
                                   np.array([0.05, 0.05]))
    assert both > 0.5  # the sphere on the hand is left out; the far one stays far


@pytest.mark.parametrize("spread", [4, "auto"])
def test_a_spread_prediction_never_runs_more_than_its_slice_in_a_step_and_still_avoids_the_trap(monkeypatch, spread):
    """``spread_steps``: each control step advances the prediction's one run by at most that many
    steps (``auto``: 3 here, which ends a 250-step prediction within the 100 ms check period at
    2 ms: ``auto_spread_steps``), and the trap scene is still escaped, in both loops."""
    from collidability.control.hold import HoldController
    from collidability.control.lookahead import auto_spread_steps
    from collidability.experiment.run import run_experiment
    from collidability.simulation import Simulator

    slices: list[int] = []
    real_slices = Simulator.run_slices

    def counting(self, *args, **kwargs):
        run = real_slices(self, *args, **kwargs)
        if not isinstance(self.controller, HoldController):  # not the prediction's run
            return run

        def counted():
            before = 0
            try:
                while True:
                    log = next(run)
                    slices.append(log.steps - before)
                    before = log.steps
                    yield log
            except StopIteration as ended:
                slices.append(ended.value.steps - before)
                return ended.value
        return counted()

    monkeypatch.setattr(Simulator, "run_slices", counting)
    config = _trap_scene({"enabled": True, "spread_steps": spread})
    limit = spread if spread != "auto" else auto_spread_steps(250, 0.1, config.simulation.dt)
    assert spread != "auto" or limit == int(np.ceil(250 / round(0.1 / config.simulation.dt)))
    metrics = run_experiment(config, measure="min_distance", safety=True, plots=False, playback=False,
                             notices=False).metrics
    assert slices and max(slices) <= limit  # no control step carries more than its slice
    assert not metrics["collided"] and metrics["lookahead_switches"] >= 1
    slices.clear()
    experiment = build_experiment(config, "min_distance", safety=True)
    experiment.simulator.loop = "python"
    log = experiment.simulator.run(experiment.q0, experiment.v0, experiment.duration)
    assert slices and max(slices) <= limit and log.lookahead_backup.any()


def test_spread_steps_must_be_a_positive_integer():
    with pytest.raises(CollidabilityError, match="spread_steps must be an integer >= 1, 'auto' or None"):
        LookaheadSettings(spread_steps=0)
    with pytest.raises(CollidabilityError, match="spread_steps must be"):
        LookaheadSettings(spread_steps="soon")


def test_the_sampled_distances_are_the_measures():
    """The prediction's distances at many poses in one compiled call equal the min-distance
    measure's at each pose (what the prediction read before, and what it falls back to where the
    compiled solve leaves a pair to coal)."""
    experiment = build_experiment(_config("panda_crossing"), safety=True)
    sup = _supervisor(experiment)
    rng = np.random.default_rng(60)
    robot = experiment.robot
    qs = np.array([experiment.q0 + rng.normal(size=robot.nq) * 0.3 for _ in range(6)])
    centers = rng.normal(size=(6, 3, 3)) * 0.4 + np.array([0.3, 0.0, 0.5])
    radii = np.array([0.05, 0.08, 0.1])
    batch = sup._sampled_distances(qs, centers, radii)
    one_by_one = np.array([sup._pair_distances(q, c, radii).copy() for q, c in zip(qs, centers)])
    assert batch.shape == one_by_one.shape == (6, len(sup._links), 3)
    assert np.allclose(batch, one_by_one, rtol=0.0, atol=1e-12)


def test_warm_up_leaves_the_supervisor_as_new():
    experiment = build_experiment(_config("panda_crossing"), safety=True)
    sup = _supervisor(experiment)
    sup.warm_up(experiment.q0, experiment.v0)
    assert sup.checks == 0 and sup.mode == NOMINAL and sup.last_clearance == np.inf and not sup.check_due(0.0)


def test_moving_boxes_and_capsules_count_in_the_prediction():
    """A crate heading for the held arm gives the prediction a clearance below the same crate's
    heading away; at rest it gives none; the figure is the proximity pass's along the backup's
    run, with the box where its uniform motion takes it."""
    from collidability.obstacles import Box, Capsule, Obstacle

    experiment = build_experiment(_config("panda_crossing"), safety=True)
    sup = _supervisor(experiment, horizon=0.5)
    q, v = experiment.q0, np.zeros(experiment.robot.nv)
    hand = RobotState(experiment.robot).update(q, v).ee_position.copy()
    start = hand + np.array([0.0, 0.5, 0.0])
    no_spheres = (np.zeros((0, 3)), np.zeros((0, 3)), np.zeros(0))

    def clearance(velocity, shape=Box((0.1, 0.1, 0.1))):
        primitives = Scene([Obstacle(shape, UniformMotion(start, velocity), "crate")]).sample(0.0).primitives
        return sup.predicted_clearance(q, v, *no_spheres, primitives=primitives)

    assert clearance([0.0, 0.0, 0.0]) == np.inf
    towards, away = clearance([0.0, -0.6, 0.0]), clearance([0.0, 0.6, 0.0])
    assert towards < 0.05 and away > 0.3 and np.isfinite(away)
    assert clearance([0.0, -0.6, 0.0], Capsule(0.05, 0.2)) < 0.05
    # the figure: the pass's distance at the last sample, had the arm stayed (it is held: it barely moves)
    measure = MinDistanceMeasure(experiment.robot, experiment.ellipsoids, links=sup._links, geometry="ellipsoid")
    state = RobotState(experiment.robot).update(q, v)
    at_start = Scene([Obstacle(Box((0.1, 0.1, 0.1)), UniformMotion(start, [0.0, 0.6, 0.0]), "crate")])
    first = measure.compute_distances(state, SceneSample.trusted(0.0, at_start.sample(0.0), np.zeros(3))).min()
    assert away == pytest.approx(first, abs=2e-3)  # moving away: the least is at the start


def _concurrent_run(monkeypatch, inline: bool):
    """The trap scene with ``concurrent: true`` (min-distance measure, filter on), its worker in a
    process or ``inline``: ``(result, supervisors, sent, decided)``, with the times of every
    prediction sent and of every decision (and the mode it was made in)."""
    import multiprocessing

    from collidability.experiment.run import run_experiment

    if inline:
        monkeypatch.setattr(multiprocessing, "get_all_start_methods", lambda: ["spawn"])
    supervisors, sent, decided = [], [], []
    real_step, real_decide = LookaheadSupervisor._concurrent_step, LookaheadSupervisor._decide

    def step(self, t, q, v, scene):
        change = real_step(self, t, q, v, scene)
        if self._worker is not None and self._worker.pending:  # a prediction left at t
            sent.append(t)
            if self not in supervisors:
                supervisors.append(self)
        return change

    def decide(self, t, clearance):
        decided.append((t, self.mode))
        return real_decide(self, t, clearance)

    monkeypatch.setattr(LookaheadSupervisor, "_concurrent_step", step)
    monkeypatch.setattr(LookaheadSupervisor, "_decide", decide)
    config = _trap_scene({"enabled": True, "concurrent": True})
    result = run_experiment(config, measure="min_distance", safety=True, plots=False, playback=False,
                            notices=False)
    return result, supervisors, sent, decided


def test_a_concurrent_prediction_decides_one_period_late_alike_in_a_process_and_inline(monkeypatch):
    """``concurrent: true``: every decision applies exactly one period after the check it came
    from; the worker process and the inline worker give the same run bit for bit; the trap scene
    is still escaped."""
    result, supervisors, sent, decided = _concurrent_run(monkeypatch, inline=False)
    (supervisor,) = supervisors
    assert supervisor._worker.kind == "process" and supervisor._worker.process.is_alive()
    settings = supervisor.settings
    assert len(decided) >= 3 and len(sent) >= len(decided)
    for (t, mode), check in zip(decided, sent):
        period = settings.resume_check_period if mode == BACKUP else settings.check_period
        assert t == pytest.approx(check + period, abs=1e-9)
    metrics, log = result.metrics, result.log
    assert not metrics["collided"] and metrics["lookahead_switches"] >= 1 and log.lookahead_backup.any()
    assert metrics["lookahead_checks"] == len(decided)
    process = supervisor._worker.process
    supervisor.close()
    assert not process.is_alive()
    monkeypatch.undo()
    again, others, _, _ = _concurrent_run(monkeypatch, inline=True)
    assert others[0]._worker.kind == "inline"
    assert np.array_equal(again.log.lookahead_backup, log.lookahead_backup)
    assert np.array_equal(again.log.q[: again.log.steps], log.q[: log.steps])


def test_a_concurrent_lookahead_hands_its_worker_one_prediction_when_it_warms_up(monkeypatch):
    """``load_controller``: the forked worker answers one prediction of the scene at its start
    before the loop (so the first check's step does not pay for the route's first use), and the
    supervisor's own state is as if none had run."""
    import warnings

    from collidability import load_controller
    from collidability.control.prediction_worker import PredictionWorker

    sent = []
    real_submit = PredictionWorker.submit

    def submit(self, arguments):
        sent.append(arguments)
        real_submit(self, arguments)

    monkeypatch.setattr(PredictionWorker, "submit", submit)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        controller = load_controller(_trap_scene({"enabled": True, "concurrent": True}), measure="min_distance",
                                     safety=True)
    supervisor = controller.lookahead
    worker = supervisor._worker
    try:
        assert worker.kind == "process" and worker.process.is_alive() and not worker.pending and len(sent) == 1
        assert supervisor.checks == 0 and supervisor.mode == NOMINAL and supervisor.prediction_time_s == 0.0
        start = controller.obstacles.sample(0.0).spheres
        assert np.array_equal(sent[0][2], start.positions) and np.array_equal(sent[0][4], start.radii)
    finally:
        supervisor.close()


def test_a_concurrent_prediction_runs_alike_in_both_loops(monkeypatch):
    """The compiled loop returns to Python where a decision is due, and gives the Python loop's run."""
    import multiprocessing

    monkeypatch.setattr(multiprocessing, "get_all_start_methods", lambda: ["spawn"])  # inline: one process
    config = _trap_scene({"enabled": True, "concurrent": True})
    config.controller.safety.solver = "active_set"  # the compiled filter in both (the scene stores quadprog)
    experiment = build_experiment(config, "min_distance", safety=True)
    a, b = _both_loops(experiment)
    assert np.abs(a.q - b.q).max() <= 1e-9


def test_concurrent_and_spread_steps_do_not_go_together():
    with pytest.raises(CollidabilityError, match="leave spread_steps unset"):
        LookaheadSettings(concurrent=True, spread_steps=4)
    with pytest.raises(ConfigError, match="leave spread_steps null"):
        _trap_scene({"enabled": True, "concurrent": True, "spread_steps": "auto"})


def test_the_workers_requests_and_answers_travel_as_raw_bytes_and_come_back_the_same():
    """``encode_arguments`` / ``decode_arguments``: a request without half-spaces and primitives
    goes as raw float64 (no pickle; the buffer reused, grown for more spheres), one with them
    pickled, each framed with its kind and length; both come back equal to the bit (a continuous
    joint's q longer than v included)."""
    import struct

    from collidability.control.prediction_worker import decode_arguments, encode_arguments
    from collidability.obstacles.scene import HalfSpaceBlock

    rng = np.random.default_rng(70)
    buffer = bytearray(8)
    for K in (0, 3, 11, 2):
        args = (rng.normal(size=9), rng.normal(size=8), rng.normal(size=(K, 3)), rng.normal(size=(K, 3)),
                rng.uniform(0.01, 0.1, K), 0.02, None, None)
        message, buffer = encode_arguments(args, buffer)
        assert bytes(message[:1]) == b"R" and len(message) == 8 + 8 * (4 + 17 + 7 * K)
        assert struct.unpack_from("<I", message, 4)[0] == len(message)  # the frame's length: the reader's
        back = decode_arguments(bytes(message))
        for got, want in zip(back, args):
            if want is None or isinstance(want, float):
                assert got == want
            else:
                assert got.shape == want.shape and np.array_equal(got, want)
    assert len(buffer) == 8 + 8 * (4 + 17 + 77)  # grown once, to the largest
    planes = HalfSpaceBlock(np.array([[0.0, 0.0, 1.0]]), np.zeros(1), np.zeros((1, 3)), np.zeros((1, 3)),
                            np.zeros(1, dtype=int))
    args = (np.zeros(7), np.zeros(7), np.zeros((1, 3)), np.zeros((1, 3)), np.ones(1), 0.0, planes, None)
    message, _ = encode_arguments(args, buffer)
    assert bytes(message[:1]) == b"P" and struct.unpack_from("<I", message, 4)[0] == len(message)
    back = decode_arguments(bytes(message))
    assert np.array_equal(back[6].normals, planes.normals) and back[7] is None
    assert decode_arguments(b"S") is None
    with pytest.raises(CollidabilityError, match="cannot read"):
        decode_arguments(b"X" + bytes(7))


class _SummingPredictor:
    """A stand-in supervisor: the clearance is the sum of everything it is sent; ``exit_at`` a
    number of spheres at which the worker process dies instead."""

    failed_predictions = 0

    def __init__(self, exit_at: int = -1) -> None:
        self.exit_at = exit_at

    def predicted_clearance(self, q, v, positions, velocities, radii, settled, planes, boxes):
        if len(radii) == self.exit_at:
            os._exit(3)
        extra = 0.0 if planes is None else float(planes.offsets.sum())
        return float(q.sum() + v.sum() + positions.sum() + velocities.sum() + radii.sum() + settled) + extra


@pytest.mark.skipif("fork" not in multiprocessing.get_all_start_methods(), reason="needs fork")
def test_the_worker_process_answers_through_its_pipes_and_says_when_it_died():
    """The forked worker reads each framed request whole (a 22 kB one, more than a pipe takes at
    once, included), raw or pickled, and answers it; a worker that dies is an error naming its
    exit code, not a hang."""
    from collidability.control.prediction_worker import PredictionWorker
    from collidability.obstacles.scene import HalfSpaceBlock

    rng = np.random.default_rng(71)
    worker = PredictionWorker(_SummingPredictor(exit_at=5))
    assert worker.kind == "process"
    try:
        planes = HalfSpaceBlock(np.array([[0.0, 0.0, 1.0]]), np.array([0.25]), np.zeros((1, 3)), np.zeros((1, 3)),
                                np.zeros(1, dtype=int))
        for K, plane in ((3, None), (400, None), (2, planes)):
            args = (rng.normal(size=7), rng.normal(size=7), rng.normal(size=(K, 3)), rng.normal(size=(K, 3)),
                    rng.uniform(0.01, 0.1, K), 0.5, plane, None)
            worker.submit(args)
            clearance, elapsed, failed = worker.result()
            assert clearance == _SummingPredictor().predicted_clearance(*args) and elapsed >= 0.0 and not failed
        worker.submit((np.zeros(7), np.zeros(7), np.zeros((5, 3)), np.zeros((5, 3)), np.ones(5), 0.0, None, None))
        with pytest.raises(CollidabilityError, match=r"worker process ended \(exit code 3\)"):
            worker.result()
    finally:
        worker.close()


@pytest.mark.skipif("fork" not in multiprocessing.get_all_start_methods(), reason="needs fork")
def test_a_worker_that_cannot_start_leaves_no_pipe_open(monkeypatch):
    """``Process.start`` failing (no memory to fork, say): the error reaches the caller and the
    four pipe ends are closed, none leaked."""
    from collidability.control import prediction_worker

    opened: list[int] = []
    real_pipe = os.pipe

    def pipe():
        ends = real_pipe()
        opened.extend(ends)
        return ends

    def refuse(self):
        raise OSError("no fork today")

    monkeypatch.setattr(prediction_worker.os, "pipe", pipe)
    monkeypatch.setattr(multiprocessing.get_context("fork").Process, "start", refuse)
    with pytest.raises(OSError, match="no fork today"):
        prediction_worker.PredictionWorker(_SummingPredictor())
    assert len(opened) == 4
    for fd in opened:
        with pytest.raises(OSError):
            os.fstat(fd)


@pytest.mark.skipif(not hasattr(os, "sched_getaffinity") or len(os.sched_getaffinity(0)) < 2
                    or os.sched_getaffinity(0) != set(range(os.cpu_count() or 1)),
                    reason="needs every CPU of the machine, two or more, for this process")
def test_the_worker_keeps_off_a_pinned_loops_cpus():
    """A control loop pinned to one CPU: the forked worker runs on the others; unpinned, the
    worker keeps every CPU."""
    import multiprocessing

    from collidability.control.prediction_worker import _keep_off_the_loop_cpus

    def child(conn):
        _keep_off_the_loop_cpus()
        conn.send(os.sched_getaffinity(0))

    allowed = os.sched_getaffinity(0)
    context = multiprocessing.get_context("fork")
    try:
        for parent in ({min(allowed)}, allowed):
            os.sched_setaffinity(0, parent)
            ours, theirs = context.Pipe()
            process = context.Process(target=child, args=(theirs,))
            process.start()
            got = ours.recv()
            process.join()
            assert got == (allowed - parent if parent != allowed else allowed)
    finally:
        os.sched_setaffinity(0, allowed)
