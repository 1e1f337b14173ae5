"""The compiled simulation loop against the per-step Python loop, its reference (Simulator(loop="python"))."""

import numpy as np
import pytest

from collidability.compiled_loop import CHUNK_STEPS, unsupported_reason
from collidability.control.redundancy import RedundancyController
from collidability.control.trajectories import BangBangLine, MinimumJerkLine, WaypointPath
from collidability.errors import CollidabilityError, SimulationDiverged
from collidability.experiment.config import bundled_configs, load_config
from collidability.experiment.run import build_experiment
from collidability.obstacles import Scene, SphereObstacle, StaticMotion, UniformMotion, WaypointMotion
from collidability.simulation import SimulationLog
from collidability.state import DampingPolicy

FLAGS = ("saturated", "infeasible", "damped", "penetration", "speed_limited")


def _config(stem: str):
    return load_config([p for p in bundled_configs() if p.stem == stem][0])


def _both(experiment, duration: float) -> tuple[SimulationLog, SimulationLog]:
    sim = experiment.simulator
    logs = []
    for loop in ("python", "compiled"):
        sim.loop = loop
        logs.append(sim.run(experiment.q0, experiment.v0, duration))
    assert (logs[0].loop, logs[1].loop) == ("python", "compiled")
    return logs[0], logs[1]


def _assert_same_log(a: SimulationLog, b: SimulationLog, tol: float = 1e-10) -> None:
    """``b`` (compiled) logs what ``a`` (Python) logs: every field, step by step."""
    assert a.steps == b.steps
    for name in a.per_step_fields():
        if name == "safety_solve_time_us":  # a wall time
            continue
        x, y = getattr(a, name), getattr(b, name)
        if x.dtype == bool:
            assert np.array_equal(x, y), name
            continue
        finite = np.isfinite(x)
        assert np.array_equal(finite, np.isfinite(y)), name
        if name in ("alpha_tau", "gdot"):  # a quotient of small numbers, and a difference over dt
            assert np.allclose(x[finite], y[finite], rtol=1e-7, atol=1e-7), name
        elif name == "safety_min_self_distance":  # coal's GJK (a reference solver's filter) is good to ~1e-8 m
            assert np.abs(x[finite] - y[finite]).max(initial=0.0) <= 1e-7, name
        else:
            assert np.abs(x[finite] - y[finite]).max(initial=0.0) <= tol * (1.0 + np.abs(x[finite]).max(initial=0.0)), name
    assert a.measure_values.keys() == b.measure_values.keys()
    for name in a.measure_values:
        scale = 1.0 + np.abs(a.measure_values[name]).max()
        assert np.abs(a.measure_values[name] - b.measure_values[name]).max() <= tol * scale, name
    _assert_same_events(a.joint_limit_events, b.joint_limit_events)


def _assert_same_events(a: list[dict], b: list[dict]) -> None:
    """The same crossings (step, joint, limits), the joint values within 1e-10."""
    assert [{**e, "value": None} for e in a] == [{**e, "value": None} for e in b]
    assert all(abs(x["value"] - y["value"]) <= 1e-10 for x, y in zip(a, b))


@pytest.mark.parametrize("stem", ["choi_kim_4link", "panda_crossing", "xarm7_crossing", "kinova_crossing"])
def test_the_compiled_loop_logs_what_the_python_loop_logs_step_by_step(stem):
    """The bundled scenes, whole: q, v and tau of every step within 1e-10 (the speed issue's bar),
    and every other logged field with them. The Kinova's continuous joints take (cos, sin) in q."""
    experiment = build_experiment(_config(stem))
    assert experiment.simulator.compiled_loop_reason() is None
    a, b = _both(experiment, experiment.duration)
    assert a.steps > 3000
    _assert_same_log(a, b)


@pytest.mark.parametrize("stem", ["choi_kim_4link", "panda_crossing"])
def test_the_min_distance_baseline_runs_compiled_and_matches(stem):
    experiment = build_experiment(_config(stem), measure="min_distance")
    assert experiment.simulator.compiled_loop_reason() is None
    a, b = _both(experiment, experiment.duration)
    assert "min_distance" in a.measure_values
    _assert_same_log(a, b)


@pytest.mark.parametrize("measure", ["collidability", "min_distance"])
def test_steps_handed_to_the_python_path_continue_the_same_run(measure):
    """Where the compiled loop hands a step to the Python path (a min-distance pair only coal
    solves, the filter's QP; here forced at steps 300, 301 and 555), the Python step starts from
    the same state and gdot history and the compiled loop goes on from its result: the whole log
    matches a Python run's."""
    config = _config("choi_kim_4link")
    config.controller.gdot_filter_time = 0.02  # the filtered history is what must carry over
    experiment = build_experiment(config, measure=measure, duration=0.8)
    model = experiment.robot.model
    model.upperPositionLimit[:] = experiment.q0 + 0.05  # joint-limit crossings around the handed steps
    model.lowerPositionLimit[:] = experiment.q0 - 0.05
    sim = experiment.simulator
    sim.loop = "python"
    a = sim.run(experiment.q0, experiment.v0, 0.8)
    sim.loop, sim._python_steps_at = "compiled", {300, 301, 555, 800}
    b = sim.run(experiment.q0, experiment.v0, 0.8)
    assert b.loop == "compiled" and b.python_steps == 4
    assert len(a.joint_limit_events) >= 2
    _assert_same_log(a, b)


def test_the_escape_check_runs_compiled_and_matches():
    """The escape check (HoldController, no task, the filter on) on the paper arm's head-on scene,
    where the filter acts on 628 steps."""
    experiment = build_experiment(_config("choi_kim_4link_head_on"), escape=True)
    assert experiment.simulator.compiled_loop_reason() is None
    a, b = _both(experiment, experiment.duration)
    assert a.safety_intervened.any() and b.python_steps == 0
    _assert_same_log(a, b)


@pytest.mark.parametrize("stem", ["choi_kim_4link", "panda_crossing", "xarm7_crossing", "kinova_crossing"])
def test_the_safety_filter_in_the_compiled_loop_matches(stem):
    """With the filter on, the compiled loop runs the filter's compiled step, as the Python loop's
    ``SafetyFilter.filter`` does: every logged field, the filter's included, equals the Python
    loop's to 1e-10 over the whole run, the steps where link-link rows bind included, and no step
    goes to Python (no link pair overlaps in these scenes)."""
    experiment = build_experiment(_config(stem), safety=True)
    assert experiment.simulator.compiled_loop_reason() is None and experiment.safety.compiled
    a, b = _both(experiment, experiment.duration)
    assert a.safety_intervened.any() and b.python_steps == 0
    assert (a.safety_pair_rows[~a.safety_intervened] > 0).any()
    _assert_same_log(a, b)


@pytest.mark.parametrize("solver", ["quadprog", "proxsuite"])
def test_a_python_solver_runs_its_qp_in_python(solver):
    """With a reference solver the kernel only tests transparency: the steps where the QP runs
    or a link-link row enters go to the Python filter (coal's distances, the solver asked for; the
    Panda's start pose keeps link pairs near, so here that is every step), and the two loops log the same to 1e-10 up to the first step where a link-link row binds."""
    config = _config("panda_crossing")
    safety = config.controller.safety.model_copy(update={"solver": solver})
    config = config.model_copy(update={"controller": config.controller.model_copy(update={"safety": safety})})
    experiment = build_experiment(config, duration=0.6, safety=True)
    assert not experiment.safety.compiled and experiment.simulator.compiled_loop_reason() is None
    a, b = _both(experiment, 0.6)
    assert a.safety_intervened.any() and a.safety_intervened.sum() <= b.python_steps <= b.steps
    self_binding = np.flatnonzero(a.safety_active_rows[:, 1] > 0)
    first = self_binding[0] if len(self_binding) else a.steps
    _assert_same_log(a.truncated_to(first), b.truncated_to(first))


@pytest.mark.parametrize("change", ["gdot_filter", "speed_limits", "no_measure", "manipulability_only", "euler",
                                    "no_obstacles", "damped", "no_manipulability", "saturation"])
def test_each_branch_of_the_law_matches(change):
    """Every option the compiled loop takes, on the paper arm, against the Python loop."""
    config = _config("choi_kim_4link")
    measure = "collidability"
    cc = config.controller
    if change == "gdot_filter":
        cc.gdot_filter_time = 0.0
    elif change == "speed_limits":
        cc.subtask_speed_limit = 0.2
    elif change == "no_measure":
        measure, cc.alpha_manipulability = "none", 0.0
    elif change == "manipulability_only":
        measure = "none"
        cc.alpha_manipulability = 0.5
    elif change == "euler":
        config.simulation.integrator = "euler"
    elif change == "no_obstacles":
        config.obstacles = []
    elif change == "no_manipulability":
        cc.alpha_manipulability = 0.0
    elif change == "saturation":  # bounds the null-space torque meets, and tau_R at times too
        config.robot.torque_limits = [20.0, 9.0, 4.0, 2.0]
    experiment = build_experiment(config, measure=measure, duration=0.6)
    if change == "damped":  # damping at every step: the threshold above the arm's manipulability
        experiment.simulator.state.damping = DampingPolicy(threshold=10.0, max_damping=0.05)
    a, b = _both(experiment, 0.6)
    if change == "speed_limits":
        assert a.speed_limited.any()
    if change == "damped":
        assert a.damped.all()
    if change == "saturation":
        assert a.saturated.any() and a.infeasible.any()
    if change == "manipulability_only":
        assert list(a.measure_values) == ["manipulability"]
    _assert_same_log(a, b)


def _failures(experiment, duration: float) -> list[SimulationDiverged]:
    """The error each loop (Python, then compiled) raises on ``experiment``."""
    errors = []
    for loop in ("python", "compiled"):
        experiment.simulator.loop = loop
        with pytest.raises(SimulationDiverged) as info:
            experiment.simulator.run(experiment.q0, experiment.v0, duration)
        errors.append(info.value)
    return errors


def test_a_run_that_diverges_keeps_the_same_steps_and_says_the_same():
    experiment = build_experiment(_config("choi_kim_4link"), duration=0.2)
    experiment.v0 = np.full(experiment.robot.nv, 2.0e3)  # above the divergence speed after one step
    errors = _failures(experiment, 0.2)
    assert str(errors[0]) == str(errors[1])
    assert "diverged" in str(errors[1]) and errors[0].step == errors[1].step
    assert errors[1].log is not None and errors[1].log.steps == errors[0].log.steps == 1
    _assert_same_log(errors[0].log, errors[1].log)


def test_a_non_finite_torque_fails_as_in_the_python_loop():
    experiment = build_experiment(_config("choi_kim_4link"), duration=0.2)
    experiment.controller.kp[0] = np.nan
    errors = _failures(experiment, 0.2)
    assert str(errors[0]) == str(errors[1])
    assert "controller torque has non-finite entries" in str(errors[1])
    assert errors[1].log.steps == errors[0].log.steps == 0


def test_what_the_compiled_loop_does_not_cover_runs_the_python_loop_and_says_why():
    config = _config("choi_kim_4link")
    class OwnLaw(RedundancyController):  # a user's own law: the compiled loop cannot know it
        pass

    own = build_experiment(config, duration=0.1).simulator
    law = own.reactive.controller
    own.reactive.controller = own.controller = OwnLaw(own.robot, law.subtasks)
    assert "OwnLaw" in own.compiled_loop_reason()
    assert own.run(np.asarray(build_experiment(config).q0), None, 0.01).loop == "python"
    own.loop = "compiled"
    with pytest.raises(CollidabilityError, match="loop='compiled': the controller is a OwnLaw"):
        own.run(build_experiment(config).q0, None, 0.01)
    config.controller.min_distance_geometry = "collision"
    assert "collision geometry needs coal" in build_experiment(config, measure="min_distance").simulator.compiled_loop_reason()
    config.controller.min_distance_geometry = "ellipsoid"
    assert build_experiment(config, backend="python").simulator.compiled_loop_reason() is not None
    assert build_experiment(config, loop="python").simulator.compiled_loop_reason() == "loop='python' was asked for"
    live = build_experiment(config).simulator
    live.reactive.set_obstacles(np.zeros((1, 3)) + 5.0, radii=0.1)
    assert "live obstacles" in unsupported_reason(live)
    with pytest.raises(CollidabilityError, match="valid choices"):
        build_experiment(config, loop="fortran")


def test_progress_is_reported_per_chunk_up_to_the_last_step():
    experiment = build_experiment(_config("choi_kim_4link"), duration=0.6)
    calls = []
    log = experiment.simulator.run(experiment.q0, experiment.v0, 0.6, progress=lambda k, n: calls.append((k, n)))
    assert log.loop == "compiled"
    n = log.steps - 1
    assert calls[-1] == (n, n) and len(calls) == -(-(n + 1) // CHUNK_STEPS)
    assert all(a[0] < b[0] for a, b in zip(calls, calls[1:]))


def test_joint_limit_crossings_are_the_python_loops():
    """A paper-arm run that drives joints through their limits: both loops log the same events,
    and each is a step where a joint goes outside its limits from inside them."""
    config = _config("choi_kim_4link")
    experiment = build_experiment(config, duration=1.0)
    model = experiment.robot.model
    model.upperPositionLimit[:] = experiment.q0 + 0.05  # narrow limits, crossed in and out along the run
    model.lowerPositionLimit[:] = experiment.q0 - 0.05
    a, b = _both(experiment, 1.0)
    assert len(a.joint_limit_events) >= 2
    _assert_same_events(a.joint_limit_events, b.joint_limit_events)
    names = experiment.robot.joint_names
    for event in a.joint_limit_events:
        k, j = int(round(event["time"] / a.dt)), names.index(event["joint"])
        inside = (model.lowerPositionLimit[j] <= a.q[:, j]) & (a.q[:, j] <= model.upperPositionLimit[j])
        assert a.q[k, j] == event["value"] and not inside[k] and (k == 0 or inside[k - 1])


def test_joint_limit_events_have_the_known_answer():
    from collidability.robot import Robot
    from collidability.simulation import joint_limit_events

    robot = Robot.load("choi_kim_4link")
    lower, upper = robot.model.lowerPositionLimit, robot.model.upperPositionLimit
    q = np.tile((lower + upper) / 2, (6, 1))
    q[1:3, 0] = upper[0] + 0.1  # out at step 1, still out at 2, back in at 3
    q[4, 0] = lower[0] - 0.1  # out again at 4
    q[0, 2] = upper[2] + 0.2  # out from the first step
    events = joint_limit_events(robot, q, np.arange(6) * 0.5)
    assert [(e["time"], e["joint"]) for e in events] == [(0.0, robot.joint_names[2]), (0.5, robot.joint_names[0]),
                                                         (2.0, robot.joint_names[0])]
    assert events[0]["value"] == q[0, 2] and events[2]["lower"] == lower[0] and events[1]["upper"] == upper[0]


def test_grid_samples_equal_one_sample_at_a_time():
    times = np.arange(2501) * 1e-3
    for trajectory in (BangBangLine([0.1, 0.2, 0.3], [0.3, -0.1, 0.05], 2.0),
                       MinimumJerkLine([0.1, 0.2, 0.3], [0.3, -0.1, 0.05], 2.0),
                       WaypointPath([0.0, 1.0, 2.2], [[0, 0, 0], [0.1, 0.2, 0.3], [0, 0.1, 0]])):
        grid = trajectory.sample_grid(times)
        for i in range(0, len(times), 7):
            one = trajectory.sample(float(times[i]))
            for got, want in zip(grid, (one.position, one.velocity, one.acceleration)):
                assert np.abs(got[i] - want).max() <= 1e-14, type(trajectory).__name__
    obstacles = [SphereObstacle(0.1, UniformMotion([1, 2, 3], [0.1, -0.2, 0.3], 0.5)),
                 SphereObstacle(0.1, UniformMotion([0, 0, 1], [0.3, 0.0, -0.1]))]
    turning = SphereObstacle(0.1, UniformMotion([0, 1, 0], [0.1, 0, 0], angular_velocity_world=[0.0, 0.5, 2.0]))
    for scene in (Scene(obstacles), Scene(obstacles + [
            SphereObstacle(0.1, WaypointMotion([0, 1], [[0, 0, 0], [1, 1, 1]])), SphereObstacle(0.1, StaticMotion(np.ones(3)))]),
            Scene(obstacles + [turning])):
        grid = scene.sample_grid(times)
        for i in range(0, len(times), 7):
            one = scene.sample(float(times[i]))
            for got, want in zip((*grid.spheres[:3], grid.poses, grid.twists), (*one.spheres[:3], one.poses, one.twists)):
                assert np.array_equal(got[i], want)
            assert np.array_equal(grid.row(i).poses, one.poses)


def test_an_interrupt_between_chunks_keeps_every_step_computed():
    """Ctrl-C reaches the compiled loop between its calls: the run stops with the chunks done so
    far in the partial log, as the Python loop keeps its steps."""
    experiment = build_experiment(_config("choi_kim_4link"), duration=2.0)
    seen = []

    def progress(k, n):
        seen.append(k)
        if len(seen) == 2:
            raise KeyboardInterrupt

    with pytest.raises(SimulationDiverged, match="interrupted") as info:
        experiment.simulator.run(experiment.q0, experiment.v0, 2.0, progress=progress)
    log = info.value.log
    assert log.loop == "compiled" and log.steps == 2 * CHUNK_STEPS
    full = build_experiment(_config("choi_kim_4link"), duration=2.0, loop="python")
    reference = full.simulator.run(full.q0, full.v0, 2.0)
    _assert_same_log(reference.truncated_to(log.steps), log)


@pytest.mark.parametrize("stem", ["panda_crossing", "panda_shelf"])
def test_the_min_distance_pass_serves_the_filters_rows_and_the_run_matches(stem):
    """With the min-distance measure and the filter, the compiled step solves each link-obstacle
    pair once: the filter's moving links that the measure holds read the measure's pass (spheres'
    pairs, and the shelf's boxes' records), and the run matches the Python loop's, which solves
    them twice. With the collidability measure there is no pass to share."""
    from collidability.compiled_loop import StepKernel

    experiment = build_experiment(_config(stem), measure="min_distance", safety=True, duration=1.5)
    reactive = experiment.simulator.reactive
    sample = reactive.obstacles.sample(0.0)
    counts = (len(sample.spheres.radii), len(sample.half_spaces.offsets), len(sample.primitives.indices))
    kernel = StepKernel(reactive, reactive.state.chain, *counts)
    shared = kernel.safety[1].shared
    measure_links = next(s.measure for s in reactive.controller.subtasks if s.measure.name == "min_distance").links
    filter_links = reactive.safety.links
    for i, li in enumerate(reactive.safety.constants.moving):
        name = filter_links.names[li]
        assert shared.link[i] == (measure_links.names.index(name) if name in measure_links.names else -1)
    assert (shared.link >= 0).sum() >= 7
    assert shared.distance is kernel.buffers.distances and shared.records is kernel.primitive_records
    a, b = _both(experiment, experiment.duration)
    assert b.safety_intervened.any()
    _assert_same_log(a, b)
    other = build_experiment(_config(stem), measure="collidability", safety=True)
    reactive = other.simulator.reactive
    assert (StepKernel(reactive, reactive.state.chain, *counts).safety[1].shared.link == -1).all()
