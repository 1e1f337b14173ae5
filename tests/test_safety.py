"""The safety filter: barrier derivatives, the QP's optimality, transparency, and safety in closed loop."""

import copy

import numpy as np
import pinocchio as pin
import pytest
import yaml
from conftest import random_q

from collidability.control.safety import ROW_KINDS, SafetyFilter, SafetySettings
from collidability.control.self_collision import SelfCollisionPairs
from collidability.errors import CollidabilityError
from collidability.experiment.config import bundled_configs, config_from_dict, default_config_path
from collidability.experiment.run import run_experiment
from collidability.geometry.distance import point_distance_hessian, polish_ellipsoid_sphere
from collidability.measures.base import SceneSample
from collidability.reference import safety as reference_safety
from collidability.state import RobotState

# ---- geometry ------------------------------------------------------------------------------

def test_point_distance_hessian_is_the_sphere_answer_and_matches_finite_differences():
    # a sphere of radius R: (I - n n^T) / |p|
    p = np.array([[0.3, -0.2, 0.5]])
    R = 0.2
    radii = np.full((1, 3), R)
    _, d, witness, _ = polish_ellipsoid_sphere(radii, np.eye(3)[None], np.zeros((1, 3)), p, np.zeros(1))
    n = p[0] / np.linalg.norm(p[0])
    expected = (np.eye(3) - np.outer(n, n)) / np.linalg.norm(p[0])
    assert np.allclose(point_distance_hessian(radii, p, witness[:, 0]), expected, atol=1e-12)
    # random ellipsoids, points inside and outside, against a second difference of the distance
    rng = np.random.default_rng(40)
    for _ in range(30):
        radii = rng.uniform(0.05, 0.4, (1, 3))
        point = rng.normal(size=3) * rng.choice([0.05, 0.3, 0.6])

        def dist(x, radii=radii):
            return polish_ellipsoid_sphere(radii, np.eye(3)[None], np.zeros((1, 3)), x[None], np.zeros(1))

        solved, _, witness, _ = dist(point)
        if not solved[0, 0] or abs(np.linalg.norm(point - witness[0, 0])) < 1e-3:
            continue
        hessian = point_distance_hessian(radii, point[None], witness[:, 0])[0]
        h = 1e-4
        fd = np.zeros((3, 3))
        for i in range(3):
            for j in range(3):
                ei, ej = np.eye(3)[i] * h, np.eye(3)[j] * h
                fd[i, j] = (dist(point + ei + ej)[1] - dist(point + ei - ej)[1] - dist(point - ei + ej)[1]
                            + dist(point - ei - ej)[1])[0, 0] / (4 * h * h)
        assert np.allclose(hessian, hessian.T, atol=1e-9)
        assert np.abs(hessian - fd).max() <= 1e-4 * max(1.0, np.abs(hessian).max())


def test_self_collision_pairs_exclude_adjacent_and_overlapping_and_bound_from_below(panda, panda_ellipsoids):
    pairs = SelfCollisionPairs(panda, panda_ellipsoids, margin=0.01)
    excluded = {(e.link_a, e.link_b): e.reason for e in pairs.excluded}
    assert excluded[("panda_link3", "panda_link4")] == "adjacent"
    assert excluded[("panda_link7", "panda_hand")] == "same joint"
    assert any(reason.startswith("overlaps at neutral") for reason in excluded.values())
    checked = set(pairs.names)
    assert ("panda_link2", "panda_link5") in checked and not checked & set(excluded)
    # every checked pair is apart at the neutral pose, and the broad phase never over-estimates
    data = panda.model.createData()
    rng = np.random.default_rng(41)
    for q in [panda.neutral()] + [random_q(panda, rng) for _ in range(40)]:
        pin.forwardKinematics(panda.model, data, q)
        pairs.links.update_from_placements(data.oMi)
        bounds = pairs.lower_bounds()
        exact = np.array([pairs.pair_distance(int(a), int(b))[0] for a, b in zip(pairs.first, pairs.second)])
        assert np.all(bounds <= exact + 1e-9)
        if q is panda.neutral():
            assert exact.min() >= 0.01


# ---- barrier derivatives against finite differences -----------------------------------------

def _moving_scene(robot, rng, K=5):
    q0, v, a = random_q(robot, rng, 1.2), rng.normal(size=robot.nv), rng.normal(size=robot.nv) * 3.0
    state = RobotState(robot).update(q0, v)
    c0 = state.ee_position + rng.normal(size=(K, 3)) * 0.3
    vo, ao = rng.normal(size=(K, 3)), rng.normal(size=(K, 3))
    radii = np.full(K, 0.05)

    def at(t):  # q(t) = q0 (+) (v t + a t^2 / 2), obstacles in uniform acceleration; a fresh Data each time
        q = pin.integrate(robot.model, q0, v * t + 0.5 * a * t * t)
        st = RobotState(robot).update(q, v + a * t)
        return st, SceneSample(t, c0 + vo * t + 0.5 * ao * t * t, vo + ao * t, radii, np.zeros(robot.task_dim),
                               ao.copy())

    return at, a


def central_differences(h_of_t, eps):
    """``(h(0), dh/dt, d2h/dt2)`` by central differences of ``h_of_t`` with step ``eps`` [s]."""
    h = [h_of_t(t) for t in (-eps, 0.0, eps)]
    return h[1], (h[2] - h[0]) / (2 * eps), (h[2] - 2 * h[1] + h[0]) / eps**2


@pytest.mark.parametrize("name", ["panda", "xarm7"])
def test_obstacle_barrier_derivatives_match_finite_differences(name, panda, panda_ellipsoids, xarm7,
                                                               xarm7_ellipsoids):
    """hdot and hddot = drift + jacobian qddot (every term kept) against central differences of h."""
    robot, ell = (panda, panda_ellipsoids) if name == "panda" else (xarm7, xarm7_ellipsoids)
    filt = SafetyFilter(robot, ell)
    rng = np.random.default_rng(42)
    eps = 1e-4
    checked = 0
    for _ in range(8):
        at, a = _moving_scene(robot, rng)
        rows = filt.obstacle_rows(*at(0.0), select=False)
        h0, hdot_fd, hddot_fd = central_differences(lambda t, at=at: filt.obstacle_rows(*at(t), select=False).h, eps)
        apart = h0 > -0.01  # pairs well inside an ellipsoid have a kinked distance
        scale = 1.0 + np.abs(hddot_fd[apart])
        assert np.allclose(rows.hdot[apart], hdot_fd[apart], rtol=1e-5, atol=1e-5)  # the FD's own error: 3e-6
        assert np.all(np.abs(rows.drift + rows.jacobian @ a - hddot_fd)[apart] <= 2e-4 * scale)
        checked += int(apart.sum())
    assert checked > 100


def test_self_barrier_derivatives_match_finite_differences(panda, panda_ellipsoids):
    """hdot is exact; hddot's drift is a central difference of hdot (O(1 ms^2)), bounded here."""
    filt = SafetyFilter(panda, panda_ellipsoids)
    rng = np.random.default_rng(43)
    eps = 1e-3
    worst_dot = worst_ddot = 0.0
    for _ in range(6):
        at, a = _moving_scene(panda, rng)
        rows = filt.self_rows(at(0.0)[0], select=False)
        h = [filt.self_rows(at(t)[0], select=False).h for t in (-eps, 0.0, eps)]
        hdot_fd = (h[2] - h[0]) / (2 * eps)
        hddot_fd = (h[2] - 2 * h[1] + h[0]) / eps**2
        apart = h[1] > 0.0
        worst_dot = max(worst_dot, np.abs(rows.hdot - hdot_fd)[apart].max() / (1 + np.abs(hdot_fd).max()))
        worst_ddot = max(worst_ddot, np.abs(rows.drift + rows.jacobian @ a - hddot_fd)[apart].max()
                         / (1 + np.abs(hddot_fd).max()))
    assert worst_dot < 1e-4
    assert worst_ddot < 2e-2


# ---- the QP ----------------------------------------------------------------------------------

@pytest.mark.parametrize("solver", ["active_set", "quadprog", "proxsuite"])
def test_qp_kkt_conditions_on_random_states(solver, panda, panda_ellipsoids):
    """Stationarity, primal feasibility, dual signs and complementarity of every solved QP."""
    filt = SafetyFilter(panda, panda_ellipsoids, SafetySettings(solver=solver))
    rng = np.random.default_rng(44)
    solved = failures = 0
    for _ in range(40):
        at, _ = _moving_scene(panda, rng, K=6)
        state, scene = at(0.0)
        nominal = state.N + rng.normal(size=panda.nv) * 20.0
        nominal = np.clip(nominal, -panda.torque_limits, panda.torque_limits)
        record = filt.filter(state, scene, nominal)
        assert np.all(np.abs(record.tau) <= panda.torque_limits * (1 + 1e-12))
        if not record.intervened:
            continue
        if record.solver_failed:  # proxsuite runs out of iterations on a few of these LP-like problems
            failures += 1
            continue
        solved += 1
        H, g, C, lo, up, x, z = filt.qp_problem()
        tol = 1e-6 if solver != "proxsuite" else 1e-4
        scale = 1.0 + np.abs(g).max()
        assert np.abs(H @ x + g + C.T @ z).max() <= tol * scale
        values = C @ x
        assert np.all(values >= lo - tol * (1 + np.abs(lo))) and np.all(values <= up + tol * (1 + np.abs(up)))
        at_upper = np.abs(up - values) <= 1e-5 * (1 + np.abs(up))
        at_lower = np.abs(values - lo) <= 1e-5 * (1 + np.abs(lo))
        assert np.all(z[~at_upper] <= tol * scale) and np.all(z[~at_lower] >= -tol * scale)
    assert solved >= 15
    assert failures == 0 if solver != "proxsuite" else failures <= 3


def test_the_solvers_agree(panda, panda_ellipsoids):
    """The compiled active-set solver gives quadprog's torque to rounding (without link-link rows,
    whose distances differ between the compiled step and the Python one:
    ``tests/test_filter_kernel.py``); proxsuite gives quadprog's to its tolerance."""
    rng = np.random.default_rng(45)
    plain = {solver: SafetyFilter(panda, panda_ellipsoids, SafetySettings(solver=solver, self_collision=False))
             for solver in ("active_set", "quadprog")}
    quad = SafetyFilter(panda, panda_ellipsoids, SafetySettings(solver="quadprog"))
    prox = SafetyFilter(panda, panda_ellipsoids, SafetySettings(solver="proxsuite"))
    compared = 0
    for _ in range(30):
        at, _ = _moving_scene(panda, rng, K=6)
        state, scene = at(0.0)
        nominal = np.clip(state.N + rng.normal(size=panda.nv) * 20.0, -panda.torque_limits, panda.torque_limits)
        a, b = plain["quadprog"].filter(state, scene, nominal), plain["active_set"].filter(state, scene, nominal)
        if a.intervened:
            assert np.allclose(a.tau, b.tau, rtol=0.0, atol=1e-9 * (1 + np.abs(a.tau).max()))
            assert np.array_equal(a.active_rows, b.active_rows) and a.infeasible == b.infeasible
        c, d = quad.filter(state, scene, nominal), prox.filter(state, scene, nominal)
        if c.intervened and not d.solver_failed:
            assert np.allclose(c.tau, d.tau, atol=1e-5 * (1 + np.abs(c.tau).max()))
            compared += 1
    assert compared >= 10


def test_transparent_when_nothing_is_at_risk(panda, panda_ellipsoids):
    """Far obstacles, or near ones the nominal already keeps clear of: tau = tau_nom exactly."""
    filt = SafetyFilter(panda, panda_ellipsoids, SafetySettings(self_collision=False))
    q = np.array([0.0, -0.3, 0.0, -2.2, 0.0, 2.0, 0.8])
    state = RobotState(panda).update(q, np.full(7, 0.1))
    nominal = state.N + 0.5
    far = SceneSample(0.0, np.array([[3.0, 3.0, 3.0]]), np.zeros((1, 3)), np.array([0.1]), np.zeros(3))
    rec = filt.filter(state, far, nominal)
    assert not rec.intervened and np.array_equal(rec.tau, nominal) and rec.pair_rows == 0
    # a sphere 10 cm from the hand, moving away: its row enters but binds nothing
    hand = state.link_placement("panda_hand").translation
    near = SceneSample(0.0, (hand + [0.0, 0.0, 0.25])[None], np.array([[0.0, 0.0, 0.5]]), np.array([0.05]),
                       np.zeros(3))
    rec = filt.filter(state, near, nominal)
    assert rec.pair_rows >= 1 and not rec.intervened and np.array_equal(rec.tau, nominal)
    assert rec.active_rows.sum() == 0 and rec.max_slack == 0.0
    # with self-collision on, this pose has link pairs 3 cm apart: rows enter, none binds
    rec = SafetyFilter(panda, panda_ellipsoids).filter(state, near, nominal)
    assert rec.min_self_distance < 0.05 and rec.pair_rows > 1
    assert not rec.intervened and np.array_equal(rec.tau, nominal)


def test_infeasible_bounds_give_slack_and_flags_not_an_exception(panda, panda_ellipsoids):
    """Torque bounds far too small to brake a fast approach: the filter flags, never raises."""
    filt = SafetyFilter(panda, panda_ellipsoids, torque_limits=np.full(7, 0.5))
    q = np.array([0.0, -0.3, 0.0, -2.2, 0.0, 2.0, 0.8])
    state = RobotState(panda).update(q, np.full(7, 1.5))  # near the speed limits, 0.5 N m to brake with
    link = state.link_placement("panda_link5").translation
    scene = SceneSample(0.0, (link + [0.0, 0.12, 0.0])[None], np.array([[0.0, -2.0, 0.0]]), np.array([0.05]),
                        np.zeros(3))
    rec = filt.filter(state, scene, np.clip(state.N, -0.5, 0.5))
    assert rec.intervened and rec.infeasible and rec.max_slack > 1e-3
    assert np.all(np.abs(rec.tau) <= 0.5 + 1e-12) and np.all(np.isfinite(rec.tau))


@pytest.mark.parametrize("name", ["paper_arm", "panda"])
def test_priority_safety_keeps_every_row_some_torque_can_keep_however_hard_the_task_pushes(name, request):
    """A nominal at its torque bounds driving a link at a near obstacle: wherever holding no task
    keeps every clearance row (no slack), the filter with the task keeps them too. Without the
    lexicographic solve, rows gave way once the task moved some 50 m/s^2 off its nominal (sooner
    for rows with small Jacobians), in several of these states on both arms."""
    robot = request.getfixturevalue(name)
    ellipsoids = request.getfixturevalue("paper_ellipsoids" if name == "paper_arm" else "panda_ellipsoids")
    filt = SafetyFilter(robot, ellipsoids, SafetySettings(self_collision=False, joint_limits=False))
    rng = np.random.default_rng(46)
    links = robot.moving_links
    kept = tested = 0
    for _ in range(150):
        state = RobotState(robot).update(random_q(robot, rng, 1.2), rng.normal(size=robot.nv))
        link = links[rng.integers(len(links))]
        ellipsoid = ellipsoids[link.name]
        placement = state.link_placement(link.name)
        side = placement.rotation @ ellipsoid.rotation[:, int(rng.integers(3))] * rng.choice([-1.0, 1.0])
        radius = 0.05
        centre = placement.act(ellipsoid.center) + side * (ellipsoid.radii.max() + radius + rng.uniform(0.01, 0.05))
        scene = SceneSample(0.0, centre[None], -side[None] * rng.uniform(0.0, 0.5), np.array([radius]),
                            np.zeros(robot.task_dim))
        nominal = robot.torque_limits * rng.choice([-1.0, 1.0], size=robot.nv)
        alone = filt.filter(state, scene, nominal, keep_task=False)
        if not alone.intervened or alone.max_slack > 0.0:
            continue  # nothing binds, or no torque keeps the rows: not this test's case
        with_task = filt.filter(state, scene, nominal)
        tested += 1
        assert with_task.max_slack <= 1e-6, (link.name, with_task.max_slack, with_task.task_slack)
        kept += with_task.task_slack > 1e-3  # the task gave way instead
    assert kept >= 10


def test_settings_reject_bad_values():
    with pytest.raises(CollidabilityError, match="priority"):
        SafetySettings(priority="fast")
    with pytest.raises(CollidabilityError, match="barrier_gain"):
        SafetySettings(barrier_gain=-1.0)
    with pytest.raises(CollidabilityError, match="speed_limit_scale"):
        SafetySettings(speed_limit_scale=1.5)


# ---- closed loop -----------------------------------------------------------------------------

def _paper_arm_scene(obstacle: dict) -> dict:
    """The paper arm's config, 3 s, with one sphere of radius 0.15 m."""
    data = yaml.safe_load(default_config_path().read_text())
    data["simulation"]["duration"] = 3.0
    data["obstacles"] = [{"name": "ball", "radius": 0.15, "motion": obstacle}]
    return data


# Placed at link 3's ellipsoid centre as the no-avoidance motion passes it at t = 1.5 s (static)
# and t = 1.0 s (moving at 0.3 m/s along -y, so it meets the link there).
STATIC_ON_PATH = {"type": "static", "position": [0.671, 0.538, 1.81]}
MOVING_ON_COURSE = {"type": "uniform", "start": [0.857, 0.592, 1.795], "velocity": [0.0, -0.3, 0.0]}


@pytest.mark.slow
@pytest.mark.parametrize("obstacle", [STATIC_ON_PATH, MOVING_ON_COURSE], ids=["static", "moving"])
def test_the_filter_keeps_clear_where_the_papers_law_collides(obstacle):
    source = str(default_config_path())
    cfg = config_from_dict(_paper_arm_scene(obstacle), source)
    paper = run_experiment(cfg, None, "collidability", safety=False)
    assert paper.metrics["collided"] and paper.metrics["min_clearance_m"] < -0.005
    filtered = run_experiment(cfg, None, "collidability", safety=True)
    margin = cfg.controller.safety.clearance_margin
    assert filtered.clearance["ellipsoid"].size == filtered.log.steps  # every step is a sample
    assert np.min(filtered.clearance["ellipsoid"]) >= margin - 1e-3  # h >= -1 mm on the ellipsoids
    assert not filtered.metrics["collided"] and filtered.metrics["safety_infeasible_steps"] == 0
    assert filtered.metrics["torque_bound_violations"] == 0


@pytest.mark.slow
def test_the_filter_keeps_links_apart_where_the_papers_law_self_collides():
    """On the head-on scene the paper's law folds link 4 into link 2 (ellipsoids overlap)."""
    source = [p for p in bundled_configs() if p.stem == "choi_kim_4link_head_on"][0]
    cfg = config_from_dict(yaml.safe_load(source.read_text()), str(source))
    paper = run_experiment(cfg, None, None, safety=False)
    assert paper.metrics["min_self_clearance_m"] < -0.01
    filtered = run_experiment(cfg, None, None, safety=True)
    assert filtered.metrics["min_self_clearance_m"] >= cfg.controller.safety.self_clearance_margin - 1e-3
    assert not filtered.metrics["collided"]


@pytest.mark.slow
@pytest.mark.parametrize("path", bundled_configs(), ids=lambda p: p.stem)
def test_every_bundled_scene_with_safety_on_keeps_every_limit_and_avoids(path):
    cfg = config_from_dict(yaml.safe_load(path.read_text()), str(path))
    result = run_experiment(cfg, None, None, safety=True)
    m, log, robot = result.metrics, result.log, None
    assert m["error"] is None and m["steps"] == log.steps
    from collidability.experiment.run import build_robot

    robot = build_robot(cfg)
    v_max = np.asarray(robot.model.velocityLimit)
    assert np.all(np.abs(log.dq) <= v_max * (1 + 1e-12)), "a joint broke its URDF speed limit"
    lower, upper = robot.model.lowerPositionLimit, robot.model.upperPositionLimit
    limited = np.isfinite(lower) & np.isfinite(upper)
    assert np.all((log.q[:, limited] >= lower[limited]) & (log.q[:, limited] <= upper[limited]))
    assert m["joint_limit_events"] == 0 and m["torque_bound_violations"] == 0
    assert not m["collided"] and m["safety_infeasible_steps"] == 0
    assert m["min_self_clearance_m"] is None or m["min_self_clearance_m"] > 0.0


def test_safety_config_and_outputs(tmp_path):
    """The YAML block reaches the filter; trajectory.npz and metrics.json carry what it did."""
    data = _paper_arm_scene(MOVING_ON_COURSE)
    data["simulation"]["duration"] = 1.2
    data["controller"]["safety"] = {"enabled": True, "clearance_margin": 0.03, "priority": "task"}
    cfg = config_from_dict(data, str(default_config_path()))
    result = run_experiment(cfg, tmp_path / "out", plots=False, playback=False)
    assert result.metrics["safety"] is True and result.metrics["safety_active_steps"] > 0
    npz = np.load(tmp_path / "out" / "trajectory.npz")
    for key in ("tau_nominal", "safety_active_rows", "safety_max_slack", "safety_intervened"):
        assert key in npz.files
    assert npz["safety_active_rows"].shape == (result.log.steps, len(ROW_KINDS))
    changed = np.linalg.norm(npz["tau"] - npz["tau_nominal"], axis=1) > 0
    assert np.array_equal(changed, npz["safety_intervened"] & changed)  # changed only where it intervened
    assert result.metrics["mean_safety_intervention_nm"] == pytest.approx(
        np.mean(np.linalg.norm(npz["tau"] - npz["tau_nominal"], axis=1)))
    bad = copy.deepcopy(data)
    bad["controller"]["safety"]["priorty"] = "task"
    with pytest.raises(CollidabilityError, match=r"controller\.safety\.priorty: unknown key"):
        config_from_dict(bad, "bad.yaml")


def test_compiled_rows_equal_their_numpy_reference(panda, panda_ellipsoids):
    """The obstacle-row and point-kinematics kernels against the numpy references, every pair."""
    filt = SafetyFilter(panda, panda_ellipsoids)
    rng = np.random.default_rng(46)
    for _ in range(20):
        at, _ = _moving_scene(panda, rng, K=8)
        state, scene = at(0.0)
        for select in (True, False):
            fast = filt.obstacle_rows(state, scene, select)
            fast_distance = filt.min_obstacle_distance
            slow, slow_distance = reference_safety.obstacle_rows(filt, state, scene, select)
            assert np.isclose(fast_distance, slow_distance, rtol=1e-12, atol=1e-12)
            assert np.array_equal(fast.pairs, slow.pairs)
            for a, b in ((fast.jacobian, slow.jacobian), (fast.lower, slow.lower), (fast.h, slow.h),
                         (fast.hdot, slow.hdot), (fast.drift, slow.drift)):
                assert np.allclose(a, b, rtol=1e-12, atol=1e-12 * (1 + np.abs(b).max(initial=0.0)))
        links = rng.integers(1, len(filt.links), 6)
        points = rng.normal(size=(6, 3))
        for a, b in zip(filt.point_kinematics(state, links, points),
                        reference_safety.point_kinematics(filt, state, links, points)):
            assert np.allclose(a, b, rtol=1e-12, atol=1e-12)


def test_link_link_lower_bounds_equal_their_reference_and_bound_the_distance(panda, panda_ellipsoids):
    """The separating-axis kernel against its numpy reference, and below coal's exact distance."""
    filt = SafetyFilter(panda, panda_ellipsoids)
    pairs = filt.self_pairs
    rng = np.random.default_rng(47)
    for _ in range(20):
        state = RobotState(panda).update(random_q(panda, rng), np.zeros(panda.nv))
        pairs.links.update(state)
        fast, slow = pairs.lower_bounds(), reference_safety.self_collision_lower_bounds(pairs)
        assert np.allclose(fast, slow, rtol=1e-12, atol=1e-12)
        exact = np.array([pairs.pair_distance(int(a), int(b))[0] for a, b in zip(pairs.first, pairs.second)])
        assert np.all(fast <= exact + 1e-9)


def test_variant_names_and_the_escape_check():
    from collidability.experiment.run import run_variant
    from collidability.experiment.variants import Variant, parse_variant

    assert parse_variant("collidability") == Variant("collidability")
    assert parse_variant("min_distance+safety") == Variant("min_distance", True)
    assert parse_variant("collidability+safety_task") == Variant("collidability", True, "task")
    assert parse_variant("escape") == Variant("none", True, "safety", True)
    with pytest.raises(CollidabilityError, match="escape"):
        parse_variant("collidability+safe")
    # the escape check holds still: no task rows, the filter on with priority safety
    data = _paper_arm_scene(MOVING_ON_COURSE)
    data["simulation"]["duration"] = 1.5
    cfg = config_from_dict(data, str(default_config_path()))
    escape = run_variant(cfg, "escape")
    m = escape.metrics
    assert m["escape_check"] and m["safety"] and m["safety_priority"] == "safety" and m["variant"] == "escape"
    assert not m["collided"] and m["safety_active_steps"] > 0
    assert np.abs(escape.log.tau_N).max() == 0.0  # no null-space law ran
    task = run_variant(cfg, "collidability+safety_task")
    assert task.metrics["safety_priority"] == "task"
    none = run_variant(cfg, "none")
    assert none.metrics["collided"] and none.metrics["hit_link"] == "link3"


def test_reactive_controller_in_a_users_own_loop_matches_the_simulator():
    """load_controller, then compute(t, q, v) in a hand-written loop, gives the per-step simulator's
    trajectory step for step, bit for bit (one code path), with and without the filter; and the
    compiled loop's to 1e-10 (it runs without the filter)."""
    import collidability

    source = default_config_path()
    for safety in (False, True):
        ctrl = collidability.load_controller(source, safety=safety)
        cfg = collidability.load_config(source)
        from collidability.experiment.run import build_experiment

        # compute runs the simulator's compiled step, so the compiled loop is what it matches bit for
        # bit; the Python loop (the reference) within 1e-10
        experiment = build_experiment(cfg, duration=0.3, safety=safety)
        log = experiment.simulator.run(experiment.q0, experiment.v0, 0.3)
        assert log.loop == "compiled"
        python = build_experiment(cfg, duration=0.3, safety=safety, loop="python").simulator.run(
            experiment.q0, experiment.v0, 0.3)
        assert python.loop == "python"
        assert np.abs(python.tau - log.tau).max() <= 1e-10 * np.abs(log.tau).max()
        q, v = experiment.q0.copy(), experiment.v0.copy()
        engine = experiment.simulator.engine  # the same integrator as the simulator's
        dt = cfg.simulation.dt
        for k in range(log.steps):
            tau = ctrl.compute(k * dt, q, v)
            assert np.array_equal(tau, log.tau[k]), f"step {k}"
            assert (ctrl.last_safety is not None) == safety and ctrl.last_step is not None
            tau[:] = 0.0  # the caller owns it: the controller keeps no reference
            q, v = engine.step(q, v, log.tau[k], k * dt)
        ctrl.reset()
        assert np.array_equal(ctrl.compute(0.0, experiment.q0, experiment.v0), log.tau[0])


def test_reactive_controller_takes_live_obstacles_and_checks_them():
    import collidability

    ctrl = collidability.load_controller(default_config_path(), safety=True)
    q = np.asarray(collidability.load_config(default_config_path()).robot.initial_q)
    v = np.zeros(4)
    free = ctrl.compute(0.0, q, v)
    state = ctrl.last_state
    link = state.link_placement("link3").translation.copy()
    ctrl.reset()
    ctrl.set_obstacles([link + [0.0, 0.4, 0.0]], [[0.0, -1.0, 0.0]], 0.15)  # on a collision course
    dodging = ctrl.compute(0.0, q, v)
    assert ctrl.last_safety.intervened and not np.allclose(dodging, free)
    ctrl.set_obstacles(None)  # back to the config's motion models
    ctrl.reset()
    assert np.allclose(ctrl.compute(0.0, q, v), free)
    for bad, match in (([[0.0, 0.0]], r"shape \(K, 3\)"), ([[np.nan, 0.0, 0.0]], "non-finite")):
        with pytest.raises(CollidabilityError, match=match):
            ctrl.set_obstacles(bad, radii=0.1)
    with pytest.raises(CollidabilityError, match=r"velocities must have shape \(2, 3\)"):
        ctrl.set_obstacles(np.zeros((2, 3)), np.zeros((1, 3)), 0.1)
    with pytest.raises(CollidabilityError, match="radii must be > 0"):
        ctrl.set_obstacles(np.zeros((1, 3)), radii=-0.1)


@pytest.mark.slow
@pytest.mark.parametrize("path", bundled_configs(), ids=lambda p: p.stem)
def test_every_bundled_config_avoids_its_obstacles_under_its_own_defaults(path):
    """A first-time user runs a bundled config as it is: none collides (the UR5's ships with the
    filter on, because the paper's law alone collides there)."""
    cfg = config_from_dict(yaml.safe_load(path.read_text()), str(path))
    m = run_experiment(cfg, None).metrics
    assert not m["collided"] and m["error"] is None, (m["min_clearance_m"], m["hit_link"])
