"""Each compiled (numba) kernel against the plain numpy reference kept beside it."""

import numpy as np
import pinocchio as pin
import pytest
from conftest import random_q

from collidability.control._control_kernel import nullspace_torque
from collidability.control.saturation import saturate_nullspace_torque
from collidability.geometry.ellipsoid import Ellipsoid
from collidability.measures import CollidabilityMeasure, SceneSample
from collidability.measures._collidability_kernel import pair_with_gradient
from collidability.measures.collidability import BRANCH_NAMES, PENETRATION
from collidability.reference import control as reference_control
from collidability.reference import kinematics as reference_kinematics
from collidability.reference.collidability import pair_values_and_gradients
from collidability.robot import Robot
from collidability.state import DampingPolicy, RobotState


def _random_pairs(rng, n):
    """Unit-sphere pairs covering every branch, the rim band, the still band and v_c along X."""
    X = rng.normal(size=(n, 3)) * rng.choice([0.3, 2.0, 6.0], size=(n, 1))
    V = rng.normal(size=(n, 3))
    D = rng.uniform(0.05, 0.6, (n, 3))
    V[: n // 10] *= 1e-3  # below still_speed
    k = slice(n // 10, n // 5)
    V[k] = -X[k] * rng.uniform(-1, 1, (n // 10, 1))  # along or against X: the parallel fallback
    return X, V, D


@pytest.mark.parametrize("rim_smoothing", [0.0, 0.19, 0.6, 1.0])
def test_pair_kernel_equals_numpy_pairs_and_complex_step_gradients(rim_smoothing):
    rng = np.random.default_rng(30)
    X, V, D = _random_pairs(rng, 4000)
    phi_max, floor, still = np.pi / 2, 0.01, 0.01
    values, labels, phi, dX, dV = pair_values_and_gradients(X, V, D, phi_max, floor, still, rim_smoothing)
    grad = np.empty(6)
    seen = set()
    for i in range(len(X)):
        value, label, angle = pair_with_gradient(X[i], V[i], D[i], phi_max, floor, still, rim_smoothing, grad)
        seen.add(BRANCH_NAMES[label])
        assert label == labels[i]
        assert value == pytest.approx(values[i], rel=1e-10, abs=1e-12)
        scale = max(1.0, np.abs(np.r_[dX[i], dV[i]]).max())
        assert np.allclose(grad, np.r_[dX[i], dV[i]], rtol=1e-7, atol=1e-9 * scale), i
        if label != PENETRATION:
            assert angle == pytest.approx(phi[i], abs=1e-10)
    assert seen == set(BRANCH_NAMES)


@pytest.mark.parametrize("name", ["choi_kim_4link", "panda", "ur5"])
def test_compiled_collidability_equals_numpy_backend(name):
    robot = Robot.load(name)
    from collidability.geometry import fit_link_ellipsoids

    ell = fit_link_ellipsoids(robot)
    fast, slow = (CollidabilityMeasure(robot, ell, backend=b) for b in ("numba", "numpy"))
    rng = np.random.default_rng(31)
    for _ in range(20):
        state = RobotState(robot).update(random_q(robot, rng), rng.normal(size=robot.nv))
        K = int(rng.integers(1, 12))
        scene = SceneSample(0.0, state.ee_position + rng.normal(size=(K, 3)) * 0.5, rng.normal(size=(K, 3)),
                            rng.uniform(0.03, 0.2, K), rng.normal(size=robot.task_dim))
        a, b = fast.evaluate_detailed(state, scene), slow.evaluate_detailed(state, scene)
        assert a.value == pytest.approx(b.value, rel=1e-10)
        assert np.allclose(a.gradient, b.gradient, rtol=1e-8, atol=1e-9 * max(1.0, np.abs(b.gradient).max()))
        assert np.array_equal(a.branches, b.branches)
        assert fast.penetration == slow.penetration


@pytest.mark.parametrize("name,task", [("choi_kim_4link", "position"), ("panda", "pose"), ("panda", "position_xy")])
def test_task_jacobian_derivative_kernel_equals_reference(name, task):
    robot = Robot.load(name, task=task)
    rng = np.random.default_rng(32)
    for _ in range(10):
        state = RobotState(robot).update(random_q(robot, rng), np.zeros(robot.nv))
        assert np.allclose(state.task_jacobian_derivative(), reference_kinematics.task_jacobian_derivative(state), atol=1e-12)


def test_damped_pseudo_inverse_kernel_equals_reference(panda):
    rng = np.random.default_rng(33)
    policy = DampingPolicy(threshold=0.05, max_damping=0.05)  # damped on many random poses
    damped = 0
    for i in range(200):
        q = random_q(panda, rng) if i % 4 else pin.neutral(panda.model)  # neutral: near singular
        state = RobotState(panda, policy).update(q, np.zeros(7))
        fast = (state.J_pinv.copy(), state.JJt_inv.copy(), state.manipulability, state.damping_lambda2, state.damped)
        reference_kinematics.update_pseudo_inverse(state)
        slow = (state.J_pinv, state.JJt_inv, state.manipulability, state.damping_lambda2, state.damped)
        assert np.allclose(fast[0], slow[0], rtol=1e-9, atol=1e-12) and np.allclose(fast[1], slow[1], rtol=1e-9)
        assert fast[2] == pytest.approx(slow[2], rel=1e-9, abs=1e-15)
        assert fast[3] == pytest.approx(slow[3], rel=1e-9, abs=1e-15) and fast[4] == slow[4]
        damped += fast[4]
    assert 10 < damped < 190


def test_nullspace_torque_kernel_equals_reference(panda):
    rng = np.random.default_rng(34)
    edot_N, tau_N = np.empty(7), np.empty(7)
    for _ in range(100):
        state = RobotState(panda).update(random_q(panda, rng), rng.normal(size=7))
        g, gdot, kn = rng.normal(size=7), rng.normal(size=7) * 10, rng.uniform(1, 20, 7)
        nullspace_torque(state.M, state.J, state.J_pinv, state.v, g, gdot, kn, edot_N, tau_N)
        ref_edot, ref_tau = reference_control.nullspace_torque(state.M, state.J, state.J_pinv, state.v, g, gdot, kn)
        assert np.allclose(edot_N, ref_edot, atol=1e-10) and np.allclose(tau_N, ref_tau, rtol=1e-9, atol=1e-9)


def test_saturation_kernel_equals_reference():
    rng = np.random.default_rng(35)
    for _ in range(1000):
        n = int(rng.integers(1, 8))
        tau_max = rng.uniform(10, 300, n)
        tau_R = rng.uniform(-1.2, 1.2, n) * tau_max
        tau_N = rng.normal(size=n) * tau_max * rng.choice([0.0, 0.01, 3.0])
        a, b = saturate_nullspace_torque(tau_R, tau_N, tau_max), reference_control.saturate_nullspace_torque(tau_R, tau_N, tau_max)
        assert np.allclose(a.tau, b.tau, rtol=1e-12, atol=1e-12)
        assert a.scale == pytest.approx(b.scale) and (a.alpha == b.alpha or a.alpha == pytest.approx(b.alpha))
        assert (a.saturated, a.infeasible) == (b.saturated, b.infeasible)


def test_ellipsoid_sphere_polish_kernel_equals_reference():
    from collidability.geometry.distance import polish_ellipsoid_sphere
    from collidability.reference.geometry import polish_ellipsoid_sphere as polish_ellipsoid_sphere_reference

    rng = np.random.default_rng(36)
    L, K = 9, 40
    radii = rng.uniform(0.02, 0.4, (L, 3))
    radii[0] = [0.5, 0.06, 0.06]  # a thin spheroid, as the paper's links
    rotations = np.array([pin.exp3(rng.normal(size=3)) for _ in range(L)])
    centers, spheres = rng.normal(size=(L, 3)) * 0.2, rng.normal(size=(K, 3)) * 0.3
    spheres[-1] = centers[0] + rotations[0] @ [0.2, 0.0, 0.0]  # on the spheroid's long axis (medial)
    sphere_radii = rng.uniform(0.01, 0.1, K)
    fast = polish_ellipsoid_sphere(radii, rotations, centers, spheres, sphere_radii)
    slow = polish_ellipsoid_sphere_reference(radii, rotations, centers, spheres, sphere_radii)
    inside = np.array([Ellipsoid(c, R, r).contains(spheres) for r, R, c in zip(radii, rotations, centers)])
    assert 5 < inside.sum() < L * K - 5  # both cases are exercised
    assert np.array_equal(fast[0], slow[0]) and not fast[0][0, -1] and fast[0].sum() >= L * K - 2
    solved = fast[0]
    for a, b in zip(fast[1:], slow[1:]):
        assert np.allclose(a[solved], b[solved], rtol=1e-10, atol=1e-12)


def test_the_lockstep_sphere_solve_is_the_one_pair_solve_bit_for_bit():
    """``polish_ellipsoid_sphere`` solves a link's spheres four at a time in lockstep; each record
    is ``polish_pair``'s (the filter's one-pair solve) to the bit, for sphere counts that fill
    and do not fill the last block, points inside, outside, far, on the medial axis and NaN."""
    from numba import njit

    from collidability.geometry._distance_kernel import SOLVE_LANES, polish_pair
    from collidability.geometry.distance import polish_ellipsoid_sphere

    @njit(cache=False)
    def one_by_one(radii, rotations, centers, spheres, sphere_radii, solved, distance, witness, normal):
        scratch = np.empty((4, 3))
        for l in range(centers.shape[0]):
            for k in range(spheres.shape[0]):
                polish_pair(radii, rotations, centers, spheres, sphere_radii, 40, l, k, scratch, solved, distance,
                            witness, normal)

    rng = np.random.default_rng(39)
    for K in (1, SOLVE_LANES - 1, SOLVE_LANES, 4 * SOLVE_LANES + 1, 29):
        L = 6
        radii = rng.uniform(0.02, 0.3, (L, 3))
        rotations = np.array([pin.exp3(rng.normal(size=3)) for _ in range(L)])
        centers = rng.normal(size=(L, 3)) * 0.2
        spheres = centers[rng.integers(L, size=K)] + rng.normal(size=(K, 3)) * rng.choice([0.01, 0.1, 2.0], (K, 1))
        spheres[0] = centers[0] + rotations[0] @ [0.01 * radii[0, 0], 0.0, 0.0]  # near the centre, on an axis
        if K > 2:
            spheres[2] = np.nan
        sphere_radii = rng.uniform(0.0, 0.05, K)
        fast = polish_ellipsoid_sphere(radii, rotations, centers, spheres, sphere_radii)
        slow = (np.zeros((L, K), np.bool_), np.full((L, K), -7.0), np.full((L, K, 3), -7.0), np.full((L, K, 3), -7.0))
        one_by_one(radii, rotations, centers, spheres, sphere_radii, *slow)
        solved = slow[0]
        assert np.array_equal(fast[0], solved) and solved.sum() >= L * K - 2 * L
        for a, b in zip(fast[1:], slow[1:]):
            assert np.array_equal(a[solved], b[solved])


def test_the_sphere_solves_start_is_a_lower_bound_of_its_root():
    """Newton's start (``root_lower_bound``) lies left of the root, where ``f >= 0``, for points
    outside and inside; from it and from 0 Newton reaches the same root for points outside, in
    fewer steps far away; and the distance it gives is the brute-force nearest surface point's."""
    from collidability.geometry._distance_kernel import newton_root, point_in_axes, root_lower_bound

    rng = np.random.default_rng(38)
    far_steps = zero_steps = 0
    for _ in range(2000):
        radii = rng.uniform(0.02, 0.3, 3)
        a2 = radii * radii
        p = rng.normal(size=3) * rng.choice([0.05, 0.3, 1.5])
        outside = float(np.sum(p**2 / a2)) > 1.0
        start = root_lower_bound(radii, a2, p, outside)
        if outside or start > -a2.min():
            assert float(np.sum(a2 * p**2 / (a2 + start) ** 2)) - 1.0 >= -1e-12
        if not outside:
            continue
        root, steps = newton_root(a2, p, start, 40)
        root_zero, steps_zero = newton_root(a2, p, 0.0, 40)
        assert root == pytest.approx(root_zero, rel=1e-12, abs=1e-15) and start <= root + 1e-15
        if np.linalg.norm(p) > 4 * radii.max():
            far_steps, zero_steps = far_steps + steps, zero_steps + steps_zero
    assert far_steps < 0.7 * zero_steps
    # one case by brute force: the nearest of 200 000 surface points
    radii, p = np.array([0.06, 0.05, 0.12]), np.array([0.2, -0.1, 0.15])
    y, n = np.empty(3), np.empty(3)
    ok, signed = point_in_axes(radii, radii**2, p, 40, y, n)
    u = rng.normal(size=(200_000, 3))
    surface = radii * u / np.linalg.norm(u, axis=1, keepdims=True)
    assert ok and signed == pytest.approx(np.linalg.norm(surface - p, axis=1).min(), abs=2e-4)
    assert np.linalg.norm(p - y) == pytest.approx(signed, rel=1e-12)


def test_pair_kernel_is_bitwise_the_same_for_strided_inputs():
    """Another specialisation (strided arrays) must round exactly alike: sweeps compare tables bit for bit."""
    from collidability.measures._collidability_kernel import collidability_pairs

    rng = np.random.default_rng(37)
    L, K = 5, 8
    args = [rng.normal(size=(L, 3)), np.array([pin.exp3(rng.normal(size=3)) for _ in range(L)]),
            rng.uniform(0.05, 0.3, (L, 3)), rng.normal(size=(L, 3)), rng.normal(size=(K, 3)) * 0.6,
            rng.normal(size=(K, 3)), rng.uniform(0.03, 0.1, K)]
    strided = [np.repeat(a, 2, axis=0)[::2] for a in args]
    assert not strided[0].flags.c_contiguous
    outs = []
    for inputs in (args, strided):
        out = [np.zeros((L, K)), np.zeros((L, K), np.int8), np.zeros((L, K)), np.zeros((L, 3)), np.zeros((L, 3)),
               np.zeros((L, 3))]
        collidability_pairs(*inputs, np.pi / 2, 0.01, 0.01, 1.0, np.inf, *out)
        outs.append(out)
    for a, b in zip(*outs):
        assert np.array_equal(a, b)


def test_manipulability_gradient_kernel_equals_reference(panda):
    from collidability.measures import ManipulabilityMeasure

    rng = np.random.default_rng(38)
    measure = ManipulabilityMeasure()
    for _ in range(50):
        state = RobotState(panda).update(random_q(panda, rng), np.zeros(7))
        fast = measure.evaluate(state).gradient
        assert np.allclose(fast, reference_kinematics.manipulability_gradient(state, state.JJt_inv), rtol=1e-10, atol=1e-14)


def test_min_distance_value_and_gradient_equal_their_reference(panda):
    """The compiled contraction of the baseline's gradient against the numpy one, with distances
    above and below the floor and through penetration."""
    from collidability.measures._min_distance_kernel import value_and_gradient
    from collidability.reference.min_distance import value_and_gradient as reference_value_and_gradient

    rng = np.random.default_rng(21)
    state = RobotState(panda)
    joint_ids = np.array([link.joint_id for link in panda.moving_links])
    support = np.ascontiguousarray(panda.joint_support[joint_ids])
    for _ in range(20):
        state.update(random_q(panda, rng), rng.normal(size=panda.nv))
        L, K = len(joint_ids), 6
        d = rng.uniform(-0.05, 0.4, size=(L, K))
        normals = rng.normal(size=(L, K, 3))
        normals /= np.linalg.norm(normals, axis=2, keepdims=True)
        witness = rng.normal(size=(L, K, 3)) * 0.5
        gradient = np.empty(panda.nv)
        value = value_and_gradient(d, witness, normals, state.joint_jacobians, support, 0.01, gradient)
        ref_value, ref_gradient = reference_value_and_gradient(d, witness, normals, state.link_jacobians(joint_ids), 0.01)
        assert value == pytest.approx(ref_value, rel=1e-13)
        np.testing.assert_allclose(gradient, ref_gradient, rtol=1e-12, atol=1e-12 * np.abs(ref_gradient).max())


def test_an_edited_kernel_module_clears_every_cached_kernel(tmp_path):
    """numba's cache checks a kernel against its own file only; refresh_stale_caches clears the
    package's caches when any kernel module changes, so a caller never runs a stale callee."""
    from collidability._kernel_cache import refresh_stale_caches

    (tmp_path / "sub" / "__pycache__").mkdir(parents=True)
    (tmp_path / "__pycache__").mkdir()
    callee = tmp_path / "sub" / "_callee.py"
    callee.write_text("from numba import njit\n")
    (tmp_path / "plain.py").write_text("x = 1\n")
    caller_cache = tmp_path / "__pycache__" / "_caller.f-1.py311.nbi"
    callee_cache = tmp_path / "sub" / "__pycache__" / "_callee.g-1.py311.1.nbc"
    for path in (caller_cache, callee_cache):
        path.write_text("cached")
    assert refresh_stale_caches(tmp_path)  # no stamp yet: cleared
    assert not caller_cache.exists() and not callee_cache.exists()
    caller_cache.write_text("cached")
    assert not refresh_stale_caches(tmp_path) and caller_cache.exists()  # nothing changed
    (tmp_path / "plain.py").write_text("x = 2\n")
    assert not refresh_stale_caches(tmp_path) and caller_cache.exists()  # not a kernel module
    callee.write_text("from numba import njit\n# edited\n")
    assert refresh_stale_caches(tmp_path) and not caller_cache.exists()  # the callee changed: all go


def test_the_ellipsoid_pair_distance_has_the_known_answers_and_coals():
    """Newton on the KKT system of two separated ellipsoids: spheres and axis-aligned ellipsoids
    have closed forms; random pairs agree with coal's GJK to its accuracy (1e-8 m, witness points
    4e-6 m) and are KKT points with positive multipliers (so global minima, the problem being convex)."""
    import coal
    from scipy.spatial.transform import Rotation

    from collidability.geometry._distance_kernel import ellipsoid_pair_distance

    eye = np.eye(3)
    z = np.zeros(8)
    d = ellipsoid_pair_distance(np.zeros(3), eye, np.full(3, 0.1), np.array([0.3, 0.4, 0.0]), eye, np.full(3, 0.2), z, False)
    assert d == pytest.approx(0.5 - 0.3, abs=1e-14)
    assert np.allclose(z[:3], [0.06, 0.08, 0.0], atol=1e-14) and np.allclose(z[3:6], [0.18, 0.24, 0.0], atol=1e-14)
    R = Rotation.from_euler("z", 0.7).as_matrix()  # turned about z, the line of centres: the gap along z stays
    d = ellipsoid_pair_distance(np.zeros(3), R, np.array([0.3, 0.1, 0.05]), np.array([0.0, 0.0, 0.5]), eye,
                                np.array([0.1, 0.2, 0.15]), z, False)
    assert d == pytest.approx(0.5 - 0.05 - 0.15, abs=1e-13)
    rng = np.random.default_rng(11)
    request = coal.DistanceRequest()
    request.enable_signed_distance = True
    request.gjk_tolerance = 1e-10
    result = coal.DistanceResult()
    checked = 0
    for _ in range(300):
        ra, rb = rng.uniform(0.02, 0.2, 3), rng.uniform(0.02, 0.2, 3)
        Ra, Rb = (Rotation.from_rotvec(rng.normal(size=3)).as_matrix() for _ in range(2))
        direction = rng.normal(size=3)
        cb = direction / np.linalg.norm(direction) * (ra.max() + rb.max() + rng.uniform(0.0, 0.1))
        result.clear()
        d_coal = coal.distance(coal.Ellipsoid(*ra), coal.Transform3s(Ra, np.zeros(3)), coal.Ellipsoid(*rb),
                               coal.Transform3s(Rb, cb), request, result)
        d = ellipsoid_pair_distance(np.zeros(3), Ra, ra, cb, Rb, rb, z, False)
        assert d > 0
        checked += 1
        assert d == pytest.approx(d_coal, abs=1e-7)
        assert np.allclose(z[:3], result.getNearestPoint1(), atol=2e-5)
        assert np.allclose(z[3:6], result.getNearestPoint2(), atol=2e-5)
        Aa, Ab = Ra @ np.diag(ra**-2) @ Ra.T, Rb @ np.diag(rb**-2) @ Rb.T
        x, y = z[:3], z[3:6]
        assert abs(x @ Aa @ x - 1) < 1e-10 and abs((y - cb) @ Ab @ (y - cb) - 1) < 1e-10
        assert z[6] > 0 and z[7] > 0 and np.allclose(x - y + 2 * z[6] * Aa @ x, 0, atol=1e-12)
        warm = z.copy()
        assert ellipsoid_pair_distance(np.zeros(3), Ra, ra, cb, Rb, rb, warm, True) == pytest.approx(d, abs=1e-14)
    assert checked == 300
