"""The safety filter's barrier interface: the registration, a user's row barrier (PointBounds) in
every path, and the errors a bad barrier gets."""

import numpy as np
import pinocchio as pin
import pytest
from conftest import bundled_config_data, random_q

from collidability.control import _filter_kernel
from collidability.control.barriers import (
    BUILT_IN,
    OBSTACLE_KIND,
    POSITION_KIND,
    ROW_KINDS,
    SELF_KIND,
    SPEED_KIND,
    TASK_KIND,
    TORQUE_KIND,
    BarrierRows,
    JointBoundBarrier,
    PointBounds,
    RowBarrier,
)
from collidability.control.safety import SafetyFilter, SafetySettings
from collidability.errors import CollidabilityError, InvalidFrame
from collidability.experiment.run import build_experiment
from collidability.measures.base import SceneSample
from collidability.state import RobotState


def test_the_kinds_come_from_the_registration(panda, panda_ellipsoids):
    """ROW_KINDS, the compiled step's kind indices, a filter's kinds and its record's counts all
    follow the registered barriers."""
    assert ROW_KINDS == tuple(b.kind for b in BUILT_IN)
    assert ROW_KINDS == ("obstacle", "self", "position", "velocity", "torque", "task")
    indices = (OBSTACLE_KIND, SELF_KIND, POSITION_KIND, SPEED_KIND, TORQUE_KIND, TASK_KIND)
    assert indices == tuple(range(6))
    assert (_filter_kernel.OBSTACLE_KIND, _filter_kernel.TORQUE_KIND) == (OBSTACLE_KIND, TORQUE_KIND)
    filt = SafetyFilter(panda, panda_ellipsoids, barriers=[PointBounds(upper=[np.inf, np.inf, 1.0])])
    assert filt.row_kinds == (*ROW_KINDS, "workspace")
    state = RobotState(panda).update(panda.neutral(), np.zeros(panda.nv))
    far = SceneSample(0.0, np.array([[3.0, 3.0, 3.0]]), np.zeros((1, 3)), np.array([0.1]), np.zeros(3))
    assert len(filt.filter(state, far, state.N.copy()).active_rows) == 7
    assert filt.kernel_bundles(1).active_rows.shape == (7,)


class _Constant(RowBarrier):
    kind = "constant"

    def __init__(self, rows):
        self._rows = rows

    def rows(self, state, scene):
        return self._rows


def test_a_bad_barrier_is_refused_by_name(panda, panda_ellipsoids):
    class Bounds(JointBoundBarrier):
        kind = "more_bounds"

    with pytest.raises(CollidabilityError, match="must be a RowBarrier"):
        SafetyFilter(panda, panda_ellipsoids, barriers=[Bounds()])
    with pytest.raises(CollidabilityError, match=r"kind 'obstacle' is taken; taken kinds: \['obstacle'"):
        SafetyFilter(panda, panda_ellipsoids, barriers=[PointBounds(upper=[1, 1, 1], kind="obstacle")])
    with pytest.raises(CollidabilityError, match="is taken"):
        SafetyFilter(panda, panda_ellipsoids, barriers=[PointBounds(upper=[1, 1, 1]), PointBounds(lower=[0, 0, 0])])
    nameless = _Constant(None)
    nameless.kind = ""
    with pytest.raises(CollidabilityError, match="set its kind"):
        SafetyFilter(panda, panda_ellipsoids, barriers=[nameless])
    wrong_level = _Constant(None)
    wrong_level.level = "urgent"
    with pytest.raises(CollidabilityError, match=r"level 'urgent' is unknown; valid levels: \['clearance', 'limit'\]"):
        SafetyFilter(panda, panda_ellipsoids, barriers=[wrong_level])
    with pytest.raises(CollidabilityError, match="valid levels"):
        PointBounds(upper=[1, 1, 1], level="hard")
    with pytest.raises(CollidabilityError, match="lower .* must be below upper"):
        PointBounds(lower=[0, 0, 1], upper=[1, 1, 1])
    with pytest.raises(CollidabilityError, match="upper must be 3 numbers"):
        PointBounds(upper=[1, 1])
    with pytest.raises(InvalidFrame, match="no_such_link"):
        SafetyFilter(panda, panda_ellipsoids, barriers=[PointBounds(frame="no_such_link", upper=[1, 1, 1])])

    state = RobotState(panda).update(panda.neutral(), np.zeros(panda.nv))
    far = SceneSample(0.0, np.array([[3.0, 3.0, 3.0]]), np.zeros((1, 3)), np.array([0.1]), np.zeros(3))
    nv = panda.nv
    rows = BarrierRows(np.zeros((1, nv - 1)), np.zeros(1), np.zeros(1), np.zeros(1), np.zeros(1), np.zeros(1, int),
                       np.zeros((1, 2), int))
    for backend in ("numba", "numpy"):
        filt = SafetyFilter(panda, panda_ellipsoids, backend=backend, barriers=[_Constant(rows)])
        with pytest.raises(CollidabilityError, match=r"_Constant \(constant\): jacobian has shape \(1, 6\), expected \(1, 7\)"):
            filt.filter(state, far, state.N.copy())
    bad = BarrierRows(np.zeros((1, nv)), np.array([np.nan]), np.zeros(1), np.zeros(1), np.zeros(1), np.zeros(1, int),
                      np.zeros((1, 2), int))
    filt = SafetyFilter(panda, panda_ellipsoids, barriers=[_Constant(bad)])
    with pytest.raises(CollidabilityError, match="lower is not finite"):
        filt.filter(state, far, state.N.copy())
    filt = SafetyFilter(panda, panda_ellipsoids, barriers=[_Constant("rows")])
    with pytest.raises(CollidabilityError, match="must return BarrierRows, got str"):
        filt.filter(state, far, state.N.copy())


@pytest.mark.parametrize("frame, point", [(None, (0.0, 0.0, 0.0)), ("panda_link4", (0.05, -0.02, 0.1))])
def test_point_bounds_rows_match_finite_differences(panda, panda_ellipsoids, frame, point):
    """h, hdot and hddot = J qddot + drift of every PointBounds row against central differences of
    the point's position, taken on a separate Pinocchio Data along q(t) = q + v t + a t^2 / 2."""
    barrier = PointBounds(frame=frame, lower=[-0.4, -0.5, 0.1], upper=[0.6, 0.5, 0.9], point=point, margin=0.01)
    filt = SafetyFilter(panda, panda_ellipsoids, barriers=[barrier])
    model = panda.model
    data = model.createData()
    frame_id = panda.frame_id(frame if frame is not None else panda.end_effector)
    rng = np.random.default_rng(61)
    state = RobotState(panda)
    eps = 1e-4

    def h_at(q):
        pin.framesForwardKinematics(model, data, q)
        p = data.oMf[frame_id].act(np.asarray(point))
        return np.concatenate([p - barrier.lower - 0.01, barrier.upper - p - 0.01])

    for _ in range(10):
        q, v, a = random_q(panda, rng), rng.normal(size=panda.nv), rng.normal(size=panda.nv)
        state.update(q, v)
        rows = barrier.rows(state, None, select=False)
        assert rows.jacobian.shape == (6, panda.nv)
        at = [h_at(pin.integrate(model, q, v * t + 0.5 * a * t * t)) for t in (-eps, 0.0, eps)]
        hdot_fd = (at[2] - at[0]) / (2 * eps)
        hddot_fd = (at[2] - 2 * at[1] + at[0]) / eps**2
        assert np.allclose(rows.h, at[1], atol=1e-12)
        assert np.allclose(rows.hdot, hdot_fd, rtol=1e-6, atol=1e-7)
        assert np.allclose(rows.jacobian @ a + rows.drift, hddot_fd, rtol=1e-4, atol=1e-4)
        gain = filt.settings.barrier_gain
        assert np.allclose(rows.lower, -rows.drift - 2 * gain * rows.hdot - gain**2 * rows.h)


def test_a_user_barrier_gives_the_same_torque_compiled_and_in_numpy(panda, panda_ellipsoids):
    """The compiled step, which computes PointBounds' rows itself
    (``_safety_kernel.point_bound_rows``), = the Python step (numpy backend, the quadprog solver,
    ``PointBounds.rows``) on random states where the rows bind (no link-link rows: the Python step
    takes their distances from coal); and a subclass of PointBounds, whose rows the compiled
    step cannot know, is handed over from Python, with the same torques."""
    rng = np.random.default_rng(62)
    settings = SafetySettings(activation_distance=0.3, self_collision=False)  # coal's link-link rows differ
    fast = SafetyFilter(panda, panda_ellipsoids, settings, barriers=[PointBounds(upper=[np.inf, np.inf, 0.5])])
    slow = SafetyFilter(panda, panda_ellipsoids, SafetySettings(activation_distance=0.3, self_collision=False,
                                                                solver="quadprog"),
                        backend="numpy", barriers=[PointBounds(upper=[np.inf, np.inf, 0.5])])
    assert fast.compiled and not slow.compiled
    assert not fast.user_rows_in_python and slow.user_rows_in_python is False

    class Lowered(PointBounds):  # a user's kind of its own: its rows run in Python
        pass

    handed = SafetyFilter(panda, panda_ellipsoids, settings, barriers=[Lowered(upper=[np.inf, np.inf, 0.5])])
    assert handed.user_rows_in_python
    state = RobotState(panda)
    far = SceneSample(0.0, np.array([[3.0, 3.0, 3.0]]), np.zeros((1, 3)), np.array([0.1]), np.zeros(3))
    bound = 0
    for _ in range(40):
        q = random_q(panda, rng, spread=0.6)
        state.update(q, rng.normal(scale=0.5, size=panda.nv))
        up = state.M @ (5.0 * np.linalg.pinv(state.J) @ np.array([0.0, 0.0, 1.0])) + state.N  # pushes the hand up
        a, b, c = fast.filter(state, far, up), slow.filter(state, far, up), handed.filter(state, far, up)
        assert a.intervened == b.intervened == c.intervened
        assert np.allclose(a.tau, b.tau, rtol=1e-6, atol=1e-6 * (1 + np.abs(b.tau).max()))
        assert np.allclose(a.tau, c.tau, rtol=1e-9, atol=1e-9 * (1 + np.abs(c.tau).max()))
        assert np.array_equal(a.active_rows, b.active_rows) and np.array_equal(a.active_rows, c.active_rows)
        bound += int(a.active_rows[6] > 0)
    assert bound >= 5  # the workspace rows bound at some of the states


def _crossing():
    data, parse = bundled_config_data("panda_crossing")
    data["controller"]["safety"]["enabled"] = True
    return build_experiment(parse(data, "panda_crossing.yaml"))


def test_point_bounds_keep_the_hand_below_a_ceiling_in_the_compiled_and_the_python_loop():
    """The crossing path rises 10 cm; a ceiling 4 cm above the start holds the hand under it (to
    the barrier's margin), in both loops alike; without it the hand goes 10 cm up."""
    experiment = _crossing()
    sim = experiment.simulator
    free = sim.run(experiment.q0, experiment.v0, 2.5)
    start_z = free.x_e[0, 2]
    assert free.x_e[: free.steps, 2].max() > start_z + 0.09
    ceiling = start_z + 0.04
    old = experiment.safety
    filt = SafetyFilter(experiment.robot, experiment.ellipsoids, old.settings, old.dt, reference_qs=(experiment.q0,),
                        torque_limits=old.torque_limits, barriers=[PointBounds(upper=[np.inf, np.inf, ceiling],
                                                                               margin=0.005)])
    sim.reactive.safety = filt
    logs = {}
    for loop in ("compiled", "python"):
        sim.loop = loop
        logs[loop] = sim.run(experiment.q0, experiment.v0, 2.5)
    compiled, python = logs["compiled"], logs["python"]
    assert compiled.loop == "compiled" and compiled.python_steps == 0  # its rows are computed in the kernel
    for log in (compiled, python):
        assert log.row_kinds[-1] == "workspace"
        assert log.x_e[: log.steps, 2].max() <= ceiling - 0.005 + 5e-4  # the 1 ms steps overshoot the margin a little
        assert log.safety_active_rows[: log.steps, 6].sum() > 0
        assert not log.safety_infeasible[: log.steps].any()
    assert np.allclose(compiled.q[: compiled.steps], python.q[: python.steps], atol=1e-7)


def _ceiling_config(duration: float):
    """The Panda crossing scene with the filter and a ceiling 3.7 cm above the hand's start, for
    ``duration`` [s]: its YAML mapping and parser (``bundled_config_data``)."""
    data, parse = bundled_config_data("panda_crossing")
    data["controller"]["safety"]["enabled"] = True
    data["controller"]["safety"]["workspace"] = {"upper": [None, None, 0.45], "margin": 0.005}
    data["simulation"]["duration"] = duration
    return data, parse


def test_a_yaml_workspace_box_runs_is_written_and_is_checked(tmp_path):
    """``controller.safety.workspace`` builds PointBounds; a run writes its kind beside the others
    and replays with it; a box with no bound, or a lower corner above its upper one, is refused
    by key."""
    from collidability.errors import ConfigError
    from collidability.experiment.config import config_from_dict
    from collidability.experiment.replay import load_result
    from collidability.experiment.run import run_experiment

    data, parse = _ceiling_config(0.3)
    config = parse(data, "ceiling.yaml")
    experiment = build_experiment(config)
    (barrier,) = experiment.safety.user_barriers
    assert isinstance(barrier, PointBounds) and barrier.upper[2] == 0.45 and barrier.margin == 0.005
    run_experiment(config, tmp_path, plots=False, playback=False)
    arrays = np.load(tmp_path / "trajectory.npz")
    assert list(arrays["safety_row_kinds"]) == [*ROW_KINDS, "workspace"]
    assert arrays["safety_active_rows"].shape[1] == 7
    _, log = load_result(tmp_path, config_from_dict)
    assert log.row_kinds[-1] == "workspace"
    for box, message in (({"margin": 0.01}, "give at least one bound"),
                         ({"lower": [0, 0, 0.5], "upper": [None, None, 0.4]}, r"lower\[2\] = 0.5 m must be below"),
                         ({"upper": [1, 1]}, "at least 3 items"), ({"upper": [None, None, 1], "size": 2}, "size")):
        data["controller"]["safety"]["workspace"] = box
        with pytest.raises(ConfigError, match="controller.safety.workspace") as caught:
            parse(data, "bad.yaml")
        assert caught.match(message)
    data["controller"]["safety"]["workspace"] = {"frame": "no_such_link", "upper": [None, None, 1.0]}
    with pytest.raises(InvalidFrame, match="no_such_link"):
        build_experiment(parse(data, "bad.yaml"))


def test_the_look_ahead_predicts_under_the_workspace_box_too():
    """With ``controller.safety.workspace`` and the look-ahead, the prediction's filter has the box
    too (its own PointBounds, computed in the compiled step), and a run keeps the ceiling with
    the look-ahead checking, with no step handed to Python."""
    data, parse = _ceiling_config(1.0)
    data["controller"]["safety"]["lookahead"] = {"enabled": True}
    experiment = build_experiment(parse(data, "ceiling.yaml"))
    prediction = experiment.simulator.lookahead.prediction_filter
    (own,), (main,) = prediction.user_barriers, experiment.safety.user_barriers
    assert isinstance(own, PointBounds) and own is not main and own.upper[2] == main.upper[2] == 0.45
    assert prediction.row_kinds == experiment.safety.row_kinds and not prediction.user_rows_in_python
    log = experiment.simulator.run(experiment.q0, experiment.v0, 1.0)
    assert log.loop == "compiled" and log.python_steps == 0 and log.lookahead_checks > 0
    assert log.x_e[: log.steps, 2].max() <= 0.45 - 0.005 + 5e-4
    data["controller"]["safety"]["workspace"] = None  # without a box, the prediction has the built-in rows only
    plain = build_experiment(parse(data, "plain.yaml")).simulator.lookahead.prediction_filter
    assert plain.user_barriers == () and plain.row_kinds == ROW_KINDS


def test_the_workspace_box_faces_span_its_bounds_and_the_path():
    """A ceiling draws one face at its height, spanning the path plus the margin on x and y; a
    closed box draws its six faces at its bounds; an open side stays 0.1 m clear of the bound
    opposite it."""
    from collidability.viz.regions import OPEN_SIDE_MARGIN, region_faces

    path = np.array([[0.2, -0.1, 0.3], [0.5, 0.3, 0.4]])
    ((axis, value, low, high),) = region_faces(np.full(3, -np.inf), np.array([np.inf, np.inf, 0.45]), path)
    assert (axis, value) == (2, 0.45)
    np.testing.assert_allclose(low, [0.2 - OPEN_SIDE_MARGIN, -0.1 - OPEN_SIDE_MARGIN, 0.45])
    np.testing.assert_allclose(high, [0.5 + OPEN_SIDE_MARGIN, 0.3 + OPEN_SIDE_MARGIN, 0.45])
    lower, upper = np.array([0.0, -0.5, 0.1]), np.array([1.0, 0.5, 0.9])
    faces = region_faces(lower, upper, path)
    assert sorted((a, v) for a, v, _, _ in faces) == [(0, 0.0), (0, 1.0), (1, -0.5), (1, 0.5), (2, 0.1), (2, 0.9)]
    for axis, value, low, high in faces:
        expected_low, expected_high = lower.copy(), upper.copy()
        expected_low[axis] = expected_high[axis] = value
        np.testing.assert_array_equal(low, expected_low)
        np.testing.assert_array_equal(high, expected_high)
    ((_, _, low, high),) = region_faces(np.array([-np.inf, -np.inf, 2.0]), np.full(3, np.inf), path)  # a floor above
    assert low[2] == high[2] == 2.0 and high[0] == 0.5 + OPEN_SIDE_MARGIN


def test_a_run_with_a_workspace_box_draws_it_in_the_playback_and_the_paths_plot(tmp_path):
    """``controller.safety.workspace`` shows up where the run is looked at: the playback's
    ``workspace`` group holds its face, at the ceiling's height, and the paths plot is written
    with it; ``SafetyFilter.regions`` is the box, and a filter without one has none."""
    import meshcat
    import umsgpack

    from collidability.experiment.run import run_experiment
    from collidability.viz.playback import RecordingWindow, build_scene

    data, parse = _ceiling_config(0.2)
    config = parse(data, "ceiling.yaml")
    experiment = build_experiment(config)
    ((lower, upper),) = experiment.safety.regions()
    assert np.all(np.isneginf(lower)) and upper[2] == 0.45 and np.all(np.isposinf(upper[:2]))
    result = run_experiment(config, tmp_path, plots=True, playback=True)
    assert (tmp_path / "paths.png").stat().st_size > 0 and (tmp_path / "playback.html").stat().st_size > 0
    window = RecordingWindow()
    build_scene(meshcat.Visualizer(window=window), experiment.robot, experiment.ellipsoids, result.log,
                experiment.obstacles, regions=experiment.safety.regions())
    (face,) = window.tree["meshcat"]["workspace"]["region1"].values()
    assert b"BoxGeometry" in face.object
    transform = np.array(umsgpack.unpackb(face.transform)["matrix"], dtype=float).reshape(4, 4).T  # column-major
    assert transform[2, 3] == pytest.approx(0.45)  # the ceiling's height
    x_e = result.log.x_e[: result.log.steps]
    assert transform[0, 3] == pytest.approx(0.5 * (x_e[:, 0].min() + x_e[:, 0].max()))
    data["controller"]["safety"]["workspace"] = None
    assert build_experiment(parse(data, "plain.yaml")).safety.regions() == []


def test_compute_with_a_user_barrier_is_the_python_step():
    """``ReactiveController.compute`` with a workspace box (the compiled step hands its filter to
    Python each step) gives the reference path's torques (``compiled = False``), step by step, in
    a user's own loop."""
    from collidability.simulation import integrate_step

    data, parse = bundled_config_data("panda_crossing")
    data["controller"]["safety"]["enabled"] = True
    data["controller"]["safety"]["workspace"] = {"upper": [None, None, 0.45], "margin": 0.005}
    controllers = []
    for compiled in (True, False):
        experiment = build_experiment(parse(data, "ceiling.yaml"))
        reactive = experiment.simulator.reactive
        reactive.compiled = compiled
        controllers.append(reactive)
    model = experiment.robot.model
    state = model.createData()
    q, v = experiment.q0.copy(), experiment.v0.copy()
    bound = 0
    for k in range(1200):
        t = k * experiment.config.simulation.dt
        tau_c, tau_r = controllers[0].compute(t, q, v), controllers[1].compute(t, q, v)
        assert np.abs(tau_c - tau_r).max() <= 1e-9 * (1 + np.abs(tau_r).max())
        bound += int(controllers[0].last_safety.active_rows[6] > 0)
        q, v = integrate_step(model, state, q, v, tau_r, experiment.config.simulation.dt)
    assert controllers[0].compiled_reason is None and controllers[1]._compiled is None  # the reference never built it
    assert bound > 100  # the ceiling's rows bound at many of the steps


def test_barriers_need_the_filter_on():
    data, parse = bundled_config_data("panda_crossing")
    with pytest.raises(CollidabilityError, match="barriers are rows of the safety filter: switch it on"):
        build_experiment(parse(data, "x.yaml"), safety=False, barriers=[PointBounds(upper=[None, None, 1.0])])
    experiment = build_experiment(parse(data, "x.yaml"), safety=True, barriers=[PointBounds(upper=[None, None, 1.0])])
    assert experiment.safety.row_kinds[-1] == "workspace"
