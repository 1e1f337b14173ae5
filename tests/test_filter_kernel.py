"""The safety filter's compiled step (collidability.control._filter_kernel.filter_step) against its
Python reference (coal's link-link distances, SlotQP with quadprog), state by state."""

import numpy as np
import pytest
from conftest import random_q
from test_safety import _moving_scene

from collidability.control import _filter_kernel
from collidability.control.safety import SafetyFilter, SafetySettings
from collidability.measures import SceneSample
from collidability.state import RobotState


def _nominal(state, robot, rng, spread=20.0):
    return np.clip(state.N + rng.normal(size=robot.nv) * spread, -robot.torque_limits, robot.torque_limits)


def _both_filters(compiled, reference, robot, rng, K, keep_tasks):
    """``(compiled record, reference record, keep_task)`` for each of ``keep_tasks`` on one random
    moving scene of ``K`` spheres and one nominal torque, their torques held to each other at
    1e-9 of the largest."""
    at, _ = _moving_scene(robot, rng, K=K)
    state, scene = at(0.0)
    nominal = _nominal(state, robot, rng)
    out = []
    for keep in keep_tasks:
        a, b = compiled.filter(state, scene, nominal, keep), reference.filter(state, scene, nominal, keep)
        assert np.abs(a.tau - b.tau).max() <= 1e-9 * (1.0 + np.abs(b.tau).max())
        out.append((a, b, keep))
    return out


@pytest.mark.parametrize("name", ["panda", "xarm7"])
def test_the_compiled_step_is_the_reference_without_link_link_rows(name, request):
    """Link-obstacle, joint and torque rows: the same rows, the same QP, quadprog's solution to
    rounding, the same record."""
    robot, ellipsoids = request.getfixturevalue(name), request.getfixturevalue(f"{name}_ellipsoids")
    compiled = SafetyFilter(robot, ellipsoids, SafetySettings(self_collision=False))
    reference = SafetyFilter(robot, ellipsoids, SafetySettings(self_collision=False, solver="quadprog"))
    assert compiled.compiled and not reference.compiled
    rng = np.random.default_rng(50)
    solved = strict = 0
    for _ in range(40):
        for a, b, keep_task in _both_filters(compiled, reference, robot, rng, 8, (True, False)):
            assert (a.intervened, a.infeasible, a.solver_failed, a.pair_rows, a.dropped_rows) == \
                   (b.intervened, b.infeasible, b.solver_failed, b.pair_rows, b.dropped_rows)
            assert np.array_equal(a.active_rows, b.active_rows)
            assert a.min_obstacle_distance == pytest.approx(b.min_obstacle_distance, abs=1e-12)
            assert abs(a.max_slack - b.max_slack) <= 1e-9 * (1 + b.max_slack)
            assert abs(a.task_slack - b.task_slack) <= 1e-9 * (1 + b.task_slack)
            solved += a.intervened
            strict += a.intervened and a.max_slack > 1e-6 and keep_task
    assert solved >= 30 and strict >= 3  # the lexicographic solve is exercised


def test_the_compiled_step_builds_only_the_pair_rows_it_could_keep_and_stays_the_reference(panda, panda_ellipsoids):
    """Many spheres, few rows (``max_pair_rows: 3``, as a point cloud's spheres against 24): the
    compiled step builds only the 3 most urgent sphere rows, and its rows, record (the dropped
    count of every entering pair) and torque are still the Python reference's, which builds
    every row and then selects."""
    settings = dict(self_collision=False, max_pair_rows=3)
    compiled = SafetyFilter(panda, panda_ellipsoids, SafetySettings(**settings))
    reference = SafetyFilter(panda, panda_ellipsoids, SafetySettings(**settings, solver="quadprog"))
    rng = np.random.default_rng(52)
    pruned = 0
    for _ in range(30):
        ((a, b, _),) = _both_filters(compiled, reference, panda, rng, 16, (True,))
        assert (a.intervened, a.pair_rows, a.dropped_rows) == (b.intervened, b.pair_rows, b.dropped_rows)
        assert np.array_equal(a.active_rows, b.active_rows)
        pruned += a.dropped_rows > 0
    assert pruned >= 10  # the scenes do enter more pairs than rows


def _pair_rows(filt, state, scene, cap):
    """``obstacle_barrier_rows`` on the filter's moving links with ``cap``: ``(rows built, pairs
    entered, [jacobian, lower, h, hdot, drift, link, obstacle] of the rows built, distances (L, K))``."""
    from collidability.control._safety_kernel import SharedPairs, obstacle_barrier_rows
    from collidability.geometry.distance import NEWTON_ITERATIONS

    links, constants, s = filt.links, filt.constants, filt.settings
    moving = constants.moving
    Lm, K, nv = len(moving), len(scene.spheres.radii), filt.robot.nv
    P = Lm * K
    buffers = (np.zeros((Lm, K), dtype=np.bool_), np.zeros((Lm, K)), np.zeros((Lm, K, 3)), np.zeros((Lm, K, 3)),
               np.zeros((P, nv)), np.zeros(P), np.zeros(P), np.zeros(P), np.zeros(P), np.zeros(P, dtype=np.int64),
               np.zeros(P, dtype=np.int64), SharedPairs.none(Lm))
    params = np.array([s.clearance_margin, s.barrier_gain, s.activation_distance, s.horizon, 1.0, float(cap)])
    sp = scene.spheres
    count, entered = obstacle_barrier_rows(
        state.joint_jacobians, state.joint_jacobians_dot, state.v, constants.moving_support,
        np.ascontiguousarray(links.centers[moving]), np.ascontiguousarray(links.rotations[moving]),
        constants.moving_radii, sp.positions, sp.velocities, sp.accelerations, sp.radii, params, NEWTON_ITERATIONS,
        *buffers)
    return count, entered, [b[:count].copy() for b in buffers[4:11]], buffers[1].copy()


def test_a_capped_pair_pass_builds_the_most_urgent_rows_bit_for_bit(panda, panda_ellipsoids):
    """``obstacle_barrier_rows`` with a cap: the rows it builds are, bit for bit and in pair
    order, the uncapped pass's rows of its ``cap`` most urgent pairs (a stable sort); it counts
    every entering pair, and its least distance is the uncapped pass's; the pairs it left unsolved
    (behind cap more urgent ones, by their bounds) hold lower bounds of their distances."""
    filt = SafetyFilter(panda, panda_ellipsoids, SafetySettings(self_collision=False))
    rng = np.random.default_rng(53)
    checked = unsolved = 0
    for trial in range(20):
        at, _ = _moving_scene(panda, rng, K=12)
        state, scene = at(0.0)
        if trial % 2:  # at rest among still spheres (a point cloud's): bounds leave pairs unsolved
            state = RobotState(panda).update(state.q, np.zeros(panda.nv))
            scene = SceneSample(0.0, scene.spheres.positions, np.zeros_like(scene.spheres.positions),
                                scene.spheres.radii, np.zeros(panda.task_dim), np.zeros_like(scene.spheres.positions))
        filt.links.update(state)
        full_count, full_entered, full, full_distance = _pair_rows(filt, state, scene, 10**6)
        assert full_count == full_entered
        if full_entered < 5:
            continue
        cap = full_entered // 4
        count, entered, capped, distance = _pair_rows(filt, state, scene, cap)
        assert (count, entered) == (cap, full_entered) and distance.min() == full_distance.min()
        bounds = distance != full_distance
        assert np.all(distance[bounds] < full_distance[bounds])
        unsolved += int(bounds.sum())
        urgency = full[2] + np.minimum(full[3], 0.0) * filt.settings.horizon
        kept = np.sort(np.argsort(urgency, kind="stable")[:cap])
        for got, want in zip(capped, full):
            assert np.array_equal(got, want[kept])
        checked += 1
    assert checked >= 10 and unsolved >= 10


def test_the_compiled_link_link_rows_match_coal_and_finite_differences(panda, panda_ellipsoids):
    """:func:`self_barrier_rows` (the compiled distance) against the Python rows (coal's GJK):
    distances to 1e-7 m, rows' Jacobians to 1e-5 and hdot to 5e-5 (coal's witness points are about
    4e-6 m off, times joint speeds of a few rad/s); its hdot against a finite difference of its h,
    its hddot against a second difference."""
    filt = SafetyFilter(panda, panda_ellipsoids)
    rng = np.random.default_rng(51)
    eps = 1e-3
    compared = worst_dot = worst_ddot = 0.0

    def kernel_rows(state):
        b = filt.kernel_bundles(0)
        links, pairs, chain, params = b.links, b.pairs, b.chain, b.params
        filt.links.update(state)
        P = len(pairs[0])
        jac, lower, h, hdot, drift = np.zeros((P, panda.nv)), np.zeros(P), np.zeros(P), np.zeros(P), np.zeros(P)
        index, out = np.zeros(P, np.int64), np.zeros(1)
        count = _filter_kernel.self_barrier_rows(
            state.q, state.v, state.joint_jacobians, chain, links[:5], pairs[0], pairs[1], params[8], params[1],
            params[9], params[5], False, np.ascontiguousarray(filt.links.centers),
            np.ascontiguousarray(filt.links.rotations), jac, lower, h, hdot, drift, index, 0, out)
        return count, jac, lower, h, hdot, drift

    for _ in range(12):
        at, a = _moving_scene(panda, rng)
        state = at(0.0)[0]
        count, jac, lower, h, hdot, drift = kernel_rows(state)
        if count < 0:  # some pair overlaps: the filter hands this step to coal
            continue
        rows = filt.self_rows(state, select=False)
        assert np.allclose(h, rows.h, atol=1e-7)
        assert np.allclose(jac, rows.jacobian, atol=1e-5)
        assert np.allclose(hdot, rows.hdot, rtol=0.0, atol=5e-5)  # coal's witness points are ~4e-6 m off
        hs = [kernel_rows(at(t)[0])[3] for t in (-eps, eps)]
        hdot_fd = (hs[1] - hs[0]) / (2 * eps)
        hddot_fd = (hs[1] - 2 * h + hs[0]) / eps**2
        worst_dot = max(worst_dot, np.abs(hdot - hdot_fd).max() / (1 + np.abs(hdot_fd).max()))
        worst_ddot = max(worst_ddot, np.abs(drift + jac @ a - hddot_fd).max() / (1 + np.abs(hddot_fd).max()))
        compared += 1
    assert compared >= 4
    assert worst_dot < 1e-4 and worst_ddot < 2e-2


def test_with_link_link_rows_the_compiled_step_keeps_what_the_reference_keeps(panda, panda_ellipsoids):
    """With link-link rows the two steps differ by coal's accuracy only: the torques within
    2e-2 N m relative to the largest (the rows' drift is a central difference of the distances
    over 1 ms, which magnifies coal's 4e-6 m on the witness points), the same decision."""
    compiled = SafetyFilter(panda, panda_ellipsoids)
    reference = SafetyFilter(panda, panda_ellipsoids, SafetySettings(solver="quadprog"))
    rng = np.random.default_rng(52)
    compared = 0
    for _ in range(40):
        at, _ = _moving_scene(panda, rng, K=4)
        state, scene = at(0.0)
        nominal = _nominal(state, panda, rng)
        a, b = compiled.filter(state, scene, nominal), reference.filter(state, scene, nominal)
        assert a.intervened == b.intervened and a.pair_rows == b.pair_rows
        assert np.abs(a.tau - b.tau).max() <= 2e-2 * (1 + np.abs(b.tau).max())
        compared += int(a.min_self_distance < np.inf)
    assert compared >= 10


def test_an_overlapping_link_pair_takes_the_python_step(panda, panda_ellipsoids):
    """Where two link ellipsoids overlap the compiled solver has no distance: the filter takes
    coal's step for it, and its record says so by its negative distance."""
    filt = SafetyFilter(panda, panda_ellipsoids)
    rng = np.random.default_rng(53)
    for _ in range(200):
        q = random_q(panda, rng, 1.5)
        state = RobotState(panda).update(q, rng.normal(size=panda.nv))
        filt.links.update(state)
        d = np.array([filt.self_pairs.pair_distance(int(a), int(b))[0]
                      for a, b in zip(filt.self_pairs.first, filt.self_pairs.second)])
        if d.min() < -1e-3:
            break
    else:
        pytest.fail("no overlapping pose found")
    from collidability.control.safety import kernel_scene
    from collidability.measures.base import SceneSample

    far = SceneSample(0.0, np.array([[3.0, 3.0, 3.0]]), np.zeros((1, 3)), np.array([0.1]), np.zeros(3))
    record = filt.filter(state, far, state.N.copy())
    assert record.min_self_distance == pytest.approx(d.min(), abs=1e-6)  # coal's, negative
    b = filt.kernel_bundles(1)
    status = _filter_kernel.filter_step(
        (state.M, state.N, state.q, state.v, state.joint_jacobians, state.joint_jacobians_dot, state.joint_poses,
         state.J), kernel_scene(far.obstacles), b.links, b.joints, b.pairs, b.user, b.chain, b.params, state.N.copy(),
        True, True, b.rows, b.qp, b.filtered, b.record, b.active_rows, b.shared)
    assert status == _filter_kernel.NEEDS_PYTHON


def test_record_slots_are_the_records_fields(panda, panda_ellipsoids):
    """The kernel's record slots are SafetyRecord's scalar fields, each once, and a record built
    from the slots has each field's value at its slot, of its type; the params have their size."""
    from collidability.control.safety import record_from_kernel
    from collidability.control.safety_settings import RECORD_SLOT_TYPES, SafetyRecord

    k = _filter_kernel
    named = [k.INTERVENED, k.INFEASIBLE, k.SOLVER_FAILED, k.MAX_SLACK, k.TASK_SLACK, k.PAIR_ROWS, k.DROPPED_ROWS,
             k.MIN_OBSTACLE_DISTANCE, k.MIN_SELF_DISTANCE, k.SOLVE_TIME_US]
    assert sorted(named) == list(range(k.RECORD_SIZE))
    out = np.arange(k.RECORD_SIZE, dtype=float) + 0.25
    record = record_from_kernel(np.zeros(7), np.ones(7), out, np.arange(7))
    for slot, (name, kind) in enumerate(RECORD_SLOT_TYPES.items()):
        assert getattr(record, name) == kind(out[slot]) and type(getattr(record, name)) is kind, name
    assert record.pair_rows == int(out[k.PAIR_ROWS]) and record.min_self_distance == out[k.MIN_SELF_DISTANCE]
    assert set(RECORD_SLOT_TYPES) | {"tau", "tau_nominal", "active_rows"} == set(SafetyRecord.__dataclass_fields__)
    assert len(SafetyFilter(panda, panda_ellipsoids).kernel_params) == k.PARAMS_SIZE


def test_the_broad_phase_bounds_hold_the_exact_distance_and_are_exact_on_the_axes():
    """:func:`sphere_centre_bounds` against the exact point solve (``polish_ellipsoid_sphere``
    with a zero radius), on random ellipsoids and points inside and outside: ``low <= d <=
    high`` always, never looser than the centre distance less the largest and the smallest
    semi-axis, equal to ``d`` (1e-10 m) for a point outside on an axis, and much tighter than
    those on most points outside."""
    from scipy.spatial.transform import Rotation

    from collidability.control._safety_kernel import sphere_centre_bounds
    from collidability.geometry.distance import polish_ellipsoid_sphere

    rng = np.random.default_rng(54)
    tighter = outside = 0
    for trial in range(400):
        radii = rng.uniform(0.02, 0.2, 3)
        R = Rotation.random(random_state=trial).as_matrix()
        center = rng.normal(size=3)
        if trial % 4 == 0:  # on an axis, outside
            axis = rng.integers(3)
            point = center + R[:, axis] * radii[axis] * rng.uniform(1.01, 8.0) * rng.choice([-1.0, 1.0])
        else:
            point = center + R @ (radii * rng.normal(size=3) * rng.choice([0.3, 1.0, 4.0]))
        solved, distance, _, _ = polish_ellipsoid_sphere(radii[None], R[None], center[None], point[None], np.zeros(1))
        if not solved[0, 0]:
            continue
        d = distance[0, 0]
        low, high = sphere_centre_bounds(R, radii, center, *point)
        far = np.linalg.norm(point - center)
        assert far - radii.max() - 1e-12 <= low <= d <= high <= far - radii.min() + 1e-12
        if trial % 4 == 0:
            assert low == pytest.approx(d, abs=1e-10) and high == pytest.approx(d, abs=1e-10)
        if d > 0:
            outside += 1
            gap_old, gap_new = radii.max() - radii.min(), high - low
            tighter += gap_new < 0.5 * gap_old
    assert outside >= 200 and tighter >= 0.6 * outside
