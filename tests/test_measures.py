"""The collidability measure, the coal baseline and manipulability: known answers and gradients."""

import coal
import numpy as np
import pinocchio as pin
import pytest
from conftest import random_q

from collidability.measures import (
    CollidabilityMeasure,
    ManipulabilityMeasure,
    MinDistanceMeasure,
    SceneSample,
    pair_collidability,
)
from collidability.measures.collidability import COLLISION, PENETRATION, SPLINE, ZERO
from collidability.obstacles import UniformMotion, WaypointMotion
from collidability.reference.paper import (
    boundary_points,
    reference_pair_collidability,
)
from collidability.state import RobotState

I3 = np.eye(3)
FLOOR = 0.01


def test_collision_branch_by_hand():
    # Unit-radius expanded sphere (link radii 0.8 + obstacle 0.2), obstacle 3 m away moving
    # straight at the link: predicted distance 3 - 1 = 2 m, c = 1/2.
    c = pair_collidability([0, 0, 0], I3, [0.8, 0.8, 0.8], [3, 0, 0], 0.2, [-1, 0, 0])
    assert c == pytest.approx(0.5)


def test_collision_branch_equals_independent_ray_cast():
    rng = np.random.default_rng(3)
    tested = 0
    for _ in range(300):
        R = pin.exp3(rng.normal(size=3))
        radii, r_j = rng.uniform(0.1, 0.5, 3), rng.uniform(0.05, 0.2)
        x_jc = rng.normal(size=3) * 2
        v = -x_jc / np.linalg.norm(x_jc) + rng.normal(size=3) * 0.2
        _, label = reference_pair_collidability(np.zeros(3), R, radii, x_jc, r_j, v)
        if label != "collision":
            continue
        # Bisection along the ray x_jc + s v/|v| on the expanded ellipsoid's level function.
        A = R @ np.diag(1 / (radii + r_j) ** 2) @ R.T
        u = v / np.linalg.norm(v)
        lo, hi = 0.0, -(x_jc @ A @ u) / (u @ A @ u)  # closest approach: inside when the ray hits
        assert (x_jc + hi * u) @ A @ (x_jc + hi * u) <= 1
        for _ in range(200):
            mid = (lo + hi) / 2
            lo, hi = (mid, hi) if (x_jc + mid * u) @ A @ (x_jc + mid * u) > 1 else (lo, mid)
        c = pair_collidability(np.zeros(3), R, radii, x_jc, r_j, v, rim_smoothing=0.0)  # Eq. 18 as printed
        if lo >= FLOOR:
            assert c == pytest.approx(1 / lo, rel=1e-9)
            tested += 1
            Qx, Qv = (R.T @ x_jc) / (radii + r_j), (R.T @ v) / (radii + r_j)
            if 1 - np.linalg.norm(np.cross(Qx, Qv / np.linalg.norm(Qv))) ** 2 >= 0.19:  # outside a 0.19 rim band
                assert pair_collidability(np.zeros(3), R, radii, x_jc, r_j, v, rim_smoothing=0.19) \
                    == pytest.approx(1 / lo, rel=1e-9)
    assert tested > 30


def test_spline_branch_by_hand():
    # Sphere case: unit expanded sphere, obstacle at distance 2 on +x, moving along +y.
    # Cone half-angle beta = 30 deg; V is 90 deg from -X, so the grazing direction is 30 deg
    # from -X and phi = 60 deg. Boundary distance t_b |v_b| = sqrt(3). With phi_max = 90 deg,
    # s = 2/3 and c = (1/sqrt 3)(1 - 3 s^2 + 2 s^3).
    c = pair_collidability([0, 0, 0], I3, [0.9, 0.9, 0.9], [2, 0, 0], 0.1, [0, 1, 0], phi_max=np.pi / 2)
    s = 2 / 3
    assert c == pytest.approx((1 / np.sqrt(3)) * (1 - 3 * s**2 + 2 * s**3))


def test_zero_branch_when_moving_away():
    c = pair_collidability([0, 0, 0], I3, [0.5, 0.5, 0.5], [2, 0, 0], 0.1, [1, 0.1, 0])
    assert c == 0.0


def test_parallel_moving_away_is_finite_and_zero_with_default_phi_max():
    c = pair_collidability([0, 0, 0], I3, [0.5, 0.3, 0.2], [2, 0, 0], 0.1, [3, 0, 0])
    assert c == 0.0
    # With phi_max = pi, phi = pi - beta < pi: a finite, positive value.
    c = pair_collidability([0, 0, 0], I3, [0.5, 0.5, 0.5], [2, 0, 0], 0.5, [3, 0, 0], phi_max=np.pi)
    assert np.isfinite(c) and c > 0


def test_invariance_to_the_magnitude_of_v_c():
    rng = np.random.default_rng(4)
    for _ in range(200):
        R = pin.exp3(rng.normal(size=3))
        args = (rng.normal(size=3), R, rng.uniform(0.1, 0.5, 3), rng.normal(size=3) * 2, 0.1)
        v = rng.normal(size=3)
        base = pair_collidability(*args, v)
        for scale in (0.1, 3.0, 50.0):
            assert pair_collidability(*args, scale * v) == pytest.approx(base, rel=1e-9, abs=1e-12)


def test_distance_is_t_p_times_speed_and_x_jp_is_x_ip_minus_t_p_v():
    # Checked through the literal Eqs. 20-21 in the reference against the vectorised t_p |v_c|.
    rng = np.random.default_rng(5)
    for _ in range(200):
        R = pin.exp3(rng.normal(size=3))
        args = (rng.normal(size=3), R, rng.uniform(0.1, 0.5, 3), rng.normal(size=3) * 2, 0.15, rng.normal(size=3))
        ref, _ = reference_pair_collidability(*args)
        assert pair_collidability(*args) == pytest.approx(ref, rel=1e-9, abs=1e-12)


def test_continuity_at_grazing():
    # Rotate v_c through the cone boundary: the value is continuous there.
    radii, r_j, x = np.array([0.5, 0.3, 0.2]), 0.1, np.array([2.0, 0.3, 0.1])
    D = radii + r_j
    X = x / D
    beta = np.arcsin(1 / np.linalg.norm(X))
    u = -X / np.linalg.norm(X)
    w = np.cross(u, [0, 0, 1])
    w /= np.linalg.norm(w)
    def value(angle):
        V = np.cos(angle) * u + np.sin(angle) * w  # in unit-sphere coordinates
        return pair_collidability(np.zeros(3), I3, radii, x, r_j, D * V, rim_smoothing=0.0)

    # The collision branch approaches the rim like sqrt(eps) (Eq. 18's square root), so the
    # jump across the rim must shrink to 0 at that rate.
    gaps = [abs(value(beta - eps) - value(beta + eps)) for eps in (1e-4, 1e-6, 1e-8, 1e-10)]
    assert all(b < a for a, b in zip(gaps, gaps[1:]))
    assert gaps[-1] < 1e-4 * value(beta + 1e-10)
    assert gaps[-1] < 30 * np.sqrt(1e-10) * value(beta)


def _grazing_sweep(rim_smoothing):
    """c as a function of v_c's angle from -X in unit-sphere coordinates, and the rim angle."""
    radii, r_j, x = np.array([0.5, 0.3, 0.2]), 0.1, np.array([2.0, 0.3, 0.1])
    D = radii + r_j
    X = x / D
    u = -X / np.linalg.norm(X)
    w = np.cross(u, [0, 0, 1])
    w /= np.linalg.norm(w)

    def value(angle):
        return pair_collidability(np.zeros(3), I3, radii, x, r_j, D * (np.cos(angle) * u + np.sin(angle) * w),
                                  rim_smoothing=rim_smoothing)

    return value, np.arcsin(1 / np.linalg.norm(X))


@pytest.mark.parametrize("eps", [0.19, 1.0])
def test_rim_blend_is_c1_across_the_rim_and_eq18_is_not(eps):
    value, beta = _grazing_sweep(eps)
    h = 1e-7

    def slope(a):
        return (value(a + h) - value(a - h)) / (2 * h)

    inside = [slope(beta - d) for d in (1e-3, 1e-4, 1e-5)]
    outside = [slope(beta + d) for d in (1e-3, 1e-4, 1e-5)]
    assert max(abs(s) for s in inside + outside) < 10 * abs(slope(beta + 0.2)) + 1.0  # bounded
    assert abs(inside[-1] - outside[-1]) < 1e-2 * (1 + abs(outside[-1]))  # one slope at the rim
    raw, _ = _grazing_sweep(0.0)
    raw_slopes = [abs(raw(beta - d + h) - raw(beta - d - h)) / (2 * h) for d in (1e-3, 1e-5)]
    assert raw_slopes[1] > 5 * raw_slopes[0]  # Eq. 18: the slope grows like 1/sqrt(distance to the rim)
    # Outside the band (miss distance p < sqrt(1 - eps)) the blend leaves Eq. 18 unchanged;
    # on the cone's axis it always does.
    p_deep = np.sin(beta * 0.8) / np.sin(beta)
    if 1 - p_deep**2 >= eps:
        assert value(beta * 0.8) == pytest.approx(raw(beta * 0.8), rel=1e-12)
    assert value(0.0) == pytest.approx(raw(0.0), rel=1e-12)


def test_eq31_derivative_term_vanishes():
    # |x_ib - x_jb| does not change when v_c turns in the plane of v_c and v_b (Eq. 31).
    rng = np.random.default_rng(6)
    for _ in range(50):
        R = pin.exp3(rng.normal(size=3))
        radii, r_j = rng.uniform(0.1, 0.5, 3), 0.1
        x_ic, x_jc = np.zeros(3), rng.normal(size=3) * 3
        Q = np.diag(1 / (radii + r_j)) @ R.T
        Qi_inv = np.diag(radii)
        v = rng.normal(size=3)
        if np.dot(Q @ x_jc, Q @ x_jc) <= 1 or reference_pair_collidability(x_ic, R, radii, x_jc, r_j, v)[1] == "collision":
            continue
        _, v_b, x_ib, x_jb = boundary_points(x_jc - x_ic, v, Q, Qi_inv, R, x_ic, x_jc)
        gap = np.linalg.norm(x_ib - x_jb)
        axis = np.cross(v, v_b)
        axis /= np.linalg.norm(axis)
        h = 1e-5
        turned = [pin.exp3(s * h * axis) @ v for s in (1, -1)]
        gaps = []
        for vt in turned:
            _, _, a, b = boundary_points(x_jc - x_ic, vt, Q, Qi_inv, R, x_ic, x_jc)
            gaps.append(np.linalg.norm(a - b))
        assert abs(gaps[0] - gaps[1]) / (2 * h) < 1e-6 * max(gap, 1)


def test_penetration_is_finite_flagged_and_grows_with_depth(paper_arm, paper_ellipsoids):
    a = pair_collidability([0, 0, 0], I3, [0.5, 0.5, 0.5], [0.4, 0, 0], 0.05, [1, 0, 0])
    b = pair_collidability([0, 0, 0], I3, [0.5, 0.5, 0.5], [0.2, 0, 0], 0.05, [1, 0, 0])
    assert np.isfinite(a) and np.isfinite(b) and b > a > 2 / FLOOR - 1e-9


def test_zero_velocity_is_zero_and_fades_smoothly():
    args = ([0, 0, 0], I3, [0.5, 0.5, 0.5], [2, 0, 0], 0.1)
    assert pair_collidability(*args, [0, 0, 0]) == 0.0
    speeds = np.linspace(0, 0.02, 201)
    values = np.array([pair_collidability(*args, [-s, 0, 0]) for s in speeds])
    assert np.all(np.isfinite(values))
    assert np.all(np.diff(values) >= -1e-12)  # grows monotonically to the moving value
    assert np.max(np.abs(np.diff(values))) < 0.05 * values[-1]  # no jump
    assert values[-1] == pytest.approx(1 / 1.4)


def test_vectorised_equals_reference_loop():
    rng = np.random.default_rng(7)
    n = 3000
    R = np.array([pin.exp3(rng.normal(size=3)) for _ in range(n)])
    x_i, x_j = rng.normal(size=(n, 3)), rng.normal(size=(n, 3)) * 1.5
    radii, r_j, v = rng.uniform(0.05, 0.5, (n, 3)), rng.uniform(0.05, 0.3, n), rng.normal(size=(n, 3))
    fast = pair_collidability(x_i, R, radii, x_j, r_j, v)
    labels = set()
    for k in range(n):
        ref, label = reference_pair_collidability(x_i[k], R[k], radii[k], x_j[k], r_j[k], v[k])
        labels.add(label)
        assert fast[k] == pytest.approx(ref, rel=1e-9, abs=1e-12)
    assert labels == {"zero", "spline", "collision", "penetration"}
    literal = pair_collidability(x_i, R, radii, x_j, r_j, v, rim_smoothing=0.0)
    for k in range(0, n, 3):
        ref, _ = reference_pair_collidability(x_i[k], R[k], radii[k], x_j[k], r_j[k], v[k], rim_smoothing=0.0)
        assert literal[k] == pytest.approx(ref, rel=1e-9, abs=1e-12)


def test_min_distance_equals_coal_called_directly(panda, panda_ellipsoids):
    rng = np.random.default_rng(8)
    state = RobotState(panda).update(random_q(panda, rng), np.zeros(7))
    scene = SceneSample(0.0, state.ee_position + rng.normal(size=(3, 3)) * 0.4, np.zeros((3, 3)),
                        np.array([0.05, 0.1, 0.08]), np.zeros(3))
    measure = MinDistanceMeasure(panda, panda_ellipsoids)
    d = measure.compute_distances(state, scene)
    req = coal.DistanceRequest()
    for li, name in enumerate(measure.links.names):
        info = panda.link(name)
        e = panda_ellipsoids[name]
        oMl = state.joint_placement(info.joint_id) * info.joint_from_link
        tf = coal.Transform3s(oMl.rotation @ e.rotation, oMl.act(e.center))
        for k in range(3):
            res = coal.DistanceResult()
            direct = coal.distance(coal.Ellipsoid(*e.radii), tf, coal.Sphere(scene.spheres.radii[k]),
                                   coal.Transform3s(I3, scene.spheres.positions[k]), req, res)
            assert d[li, k] == pytest.approx(direct, abs=1e-6)



def test_signed_distance_recovers_when_tight_epa_fails():
    # A penetrating pair from the paper scene's no-avoidance run (link 4's spheroid, sphere of
    # 0.2 m): with EPA tolerance 1e-10 coal 3 runs out of iterations and returns -DBL_MAX.
    from collidability.proximity import FALLBACK_EPA_TOLERANCE, distance_request, signed_distance

    radii = [0.8660254041470475, 0.06131109545640669, 0.06131109545640669]
    rotation = pin.exp3(np.array([-1.710947523331543, -0.7261594784915696, -1.776471519532111]))
    tf = coal.Transform3s(rotation, np.array([0.9528216120713867, 0.9864905512527786, 1.1937084875483888]))
    sphere_tf = coal.Transform3s(I3, np.array([0.998639, 1.009707, 1.410566]))
    shape, sphere = coal.Ellipsoid(*radii), coal.Sphere(0.2)
    loose = distance_request(FALLBACK_EPA_TOLERANCE)
    expected = coal.distance(shape, tf, sphere, sphere_tf, loose, coal.DistanceResult())
    assert -0.21 < expected < -0.19  # about the sphere's radius deep: its centre is just inside
    d = signed_distance(shape, tf, sphere, sphere_tf, distance_request(), coal.DistanceResult(), loose)
    assert np.isfinite(d) and d == pytest.approx(expected, abs=1e-5)


def _spheroid_polish(local_points, radii=(0.5, 0.1, 0.1), sphere_radius=0.05):
    from collidability.geometry.distance import polish_ellipsoid_sphere

    rotation = pin.exp3(np.array([0.4, -0.2, 0.9]))
    centre = np.array([0.3, -0.1, 0.7])
    points = centre + np.asarray(local_points, float) @ rotation.T
    solved, d, witness, normal = polish_ellipsoid_sphere(np.array([radii], float), rotation[None], centre[None],
                                                         points, np.full(len(points), sphere_radius))
    return solved[0], d[0] + sphere_radius, (witness[0] - centre) @ rotation, normal[0] @ rotation


def test_ellipsoid_distance_inside_known_answers():
    A, B = 0.5, 0.1
    # On the long axis beyond A - B^2/A the vertex is closest; inside that, the evolute's answer
    # B sqrt(1 - x^2 / (A^2 - B^2)) at y = A^2 x / (A^2 - B^2) (the near-axis point, x = 0.3, is
    # 1e-7 m off the axis so that it is not on the medial axis itself).
    solved, depth, witness, normal = _spheroid_polish([[0.49, 0, 0], [0.3, 1e-7, 0], [0, 0.04, 0], [0, 0, 0.1]])
    assert solved.all()
    assert depth[0] == pytest.approx(-(A - 0.49), abs=1e-12) and np.allclose(normal[0], [1, 0, 0])
    assert depth[1] == pytest.approx(-B * np.sqrt(1 - 0.3**2 / (A**2 - B**2)), abs=1e-6)
    assert witness[1][0] == pytest.approx(A**2 * 0.3 / (A**2 - B**2), abs=1e-5)
    assert depth[2] == pytest.approx(-(B - 0.04), abs=1e-12) and np.allclose(normal[2], [0, 1, 0])
    assert depth[3] == pytest.approx(0.0, abs=1e-12) and np.allclose(normal[3], [0, 0, 1])  # on the surface
    unsolved, *_ = _spheroid_polish([[0.3, 0, 0]])  # exactly on the medial axis: left to coal
    assert not unsolved[0]


def test_ellipsoid_distance_inside_equals_brute_force():
    rng = np.random.default_rng(41)
    radii = (0.45, 0.2, 0.08)
    u, v = np.meshgrid(np.linspace(0, np.pi, 800), np.linspace(0, 2 * np.pi, 800), indexing="ij")
    surface = np.stack([radii[0] * np.cos(u), radii[1] * np.sin(u) * np.cos(v), radii[2] * np.sin(u) * np.sin(v)],
                       -1).reshape(-1, 3)
    points = rng.uniform(-1, 1, (40, 3)) * radii
    points = points[np.sum(points**2 / np.square(radii), axis=1) < 1.0]
    solved, depth, witness, normal = _spheroid_polish(points, radii)
    assert solved.all() and len(points) > 10
    for p, d, y, n in zip(points, depth, witness, normal):
        brute = np.min(np.linalg.norm(surface - p, axis=1))
        assert d == pytest.approx(-brute, abs=2e-4)  # the grid's resolution
        assert np.sum(y**2 / np.square(radii)) == pytest.approx(1.0, abs=1e-12)  # on the surface
        assert np.linalg.norm(y - p) == pytest.approx(-d, abs=1e-12)
        assert n @ (y - p) > 0 and np.allclose(n, (y / np.square(radii)) / np.linalg.norm(y / np.square(radii)))


def _labels(measure, state, scene):
    if isinstance(measure, CollidabilityMeasure):
        return measure.evaluate_detailed(state, scene).branches.copy()
    if isinstance(measure, MinDistanceMeasure):
        return (measure.compute_distances(state, scene) < measure.distance_floor).copy()
    return np.array([state.damped])


def check_gradient(robot, measure, seed, trials=12, h=1e-6, tol=1e-5, margin=1e-3):
    """Central differences on a separate Data; skips points within ``margin`` of a branch change."""
    rng = np.random.default_rng(seed)
    other = RobotState(robot)
    checked = skipped = 0
    for _ in range(trials):
        q = random_q(robot, rng)
        state = RobotState(robot).update(q, np.zeros(robot.nv))
        if state.damped:
            skipped += 1
            continue
        K = 5
        motions = [UniformMotion(state.ee_position + rng.normal(size=3) * 0.6, rng.normal(size=3)) for _ in range(K - 1)]
        motions.append(WaypointMotion([0, 1, 2], state.ee_position + rng.normal(size=(3, 3)) * 0.6))
        t = 0.5
        scene = SceneSample(t, np.array([m.position(t) for m in motions]), np.array([m.velocity(t) for m in motions]),
                            rng.uniform(0.05, 0.15, K), rng.normal(size=robot.task_dim))
        result = measure.evaluate(state, scene)
        base_labels = _labels(measure, state, scene)
        fd = np.zeros(robot.nv)
        near_boundary = False
        for k in range(robot.nv):
            dq = np.zeros(robot.nv)
            dq[k] = 1.0
            for s in (margin, -margin):
                other.update(pin.integrate(robot.model, q, s * dq), np.zeros(robot.nv))
                measure.evaluate(other, scene)
                near_boundary |= not np.array_equal(_labels(measure, other, scene), base_labels)
            vp = measure.evaluate(other.update(pin.integrate(robot.model, q, h * dq), np.zeros(robot.nv)), scene).value
            vm = measure.evaluate(other.update(pin.integrate(robot.model, q, -h * dq), np.zeros(robot.nv)), scene).value
            fd[k] = (vp - vm) / (2 * h)
        if near_boundary:
            skipped += 1
            continue
        err = np.linalg.norm(fd - result.gradient) / max(np.linalg.norm(fd), 1e-9)
        assert err < tol, f"relative gradient error {err:.2e} > {tol}"
        checked += 1
    print(f"{type(measure).__name__} on {robot.name}: {checked} checked, {skipped} skipped near a branch boundary")
    assert checked >= trials // 3
    return checked, skipped


@pytest.mark.parametrize("backend", ["numba", "numpy"])
@pytest.mark.parametrize("arm", ["paper", "panda"])
def test_collidability_gradient(arm, backend, paper_arm, paper_ellipsoids, panda, panda_ellipsoids):
    robot, ell = (paper_arm, paper_ellipsoids) if arm == "paper" else (panda, panda_ellipsoids)
    check_gradient(robot, CollidabilityMeasure(robot, ell, backend=backend), seed=10)


@pytest.mark.parametrize("arm", ["paper", "panda"])
@pytest.mark.parametrize("geometry", ["ellipsoid", "collision"])
def test_min_distance_gradient(arm, geometry, paper_arm, paper_ellipsoids, panda, panda_ellipsoids):
    robot, ell = (paper_arm, paper_ellipsoids) if arm == "paper" else (panda, panda_ellipsoids)
    # coal's GJK on curved shapes is accurate to ~1e-10 m, so a larger step keeps FD noise small.
    check_gradient(robot, MinDistanceMeasure(robot, ell, geometry=geometry), seed=11, trials=8, h=1e-4)


def test_min_distance_gradient_with_obstacle_centres_inside_ellipsoids(paper_arm, paper_ellipsoids):
    rng = np.random.default_rng(12)
    measure = MinDistanceMeasure(paper_arm, paper_ellipsoids)
    other = RobotState(paper_arm)
    for _ in range(4):
        q = random_q(paper_arm, rng)
        state = RobotState(paper_arm).update(q, np.zeros(paper_arm.nv))
        measure.links.update(state)
        links = measure.links
        inside = [links.centers[i] + links.rotations[i] @ (rng.uniform(-0.5, 0.5, 3) * links.radii[i])
                  for i in range(1, len(links))]  # the moving links
        scene = SceneSample(0.0, np.array(inside), np.zeros((len(inside), 3)), np.full(len(inside), 0.1),
                            np.zeros(3))
        d = measure.compute_distances(state, scene)
        assert np.all(np.diag(d[1:]) < -0.1)  # each centre inside its link's ellipsoid
        gradient = measure.evaluate(state, scene).gradient
        h, fd = 1e-6, np.zeros(paper_arm.nv)
        for k in range(paper_arm.nv):
            dq = np.eye(paper_arm.nv)[k]
            vp = measure.evaluate(other.update(pin.integrate(paper_arm.model, q, h * dq), np.zeros(4)), scene).value
            vm = measure.evaluate(other.update(pin.integrate(paper_arm.model, q, -h * dq), np.zeros(4)), scene).value
            fd[k] = (vp - vm) / (2 * h)
        assert np.linalg.norm(fd - gradient) <= 1e-6 * np.linalg.norm(fd)


@pytest.mark.parametrize("arm", ["paper", "panda"])
def test_manipulability_gradient(arm, paper_arm, panda):
    robot = paper_arm if arm == "paper" else panda
    check_gradient(robot, ManipulabilityMeasure(), seed=12)


def test_penetration_is_flagged_by_both_measures(paper_arm, paper_ellipsoids):
    state = RobotState(paper_arm).update([0.0, 0.6, 1.2, 0.9], np.zeros(4))
    inside = state.link_placement("link2").act(np.array([0, 0, 0.5]))
    for measure in (CollidabilityMeasure(paper_arm, paper_ellipsoids), MinDistanceMeasure(paper_arm, paper_ellipsoids)):
        scene = SceneSample(0, inside[None], np.zeros((1, 3)), np.array([0.1]), np.zeros(3))
        measure.evaluate(state, scene)
        assert measure.penetration
        far = SceneSample(0, (inside + 5)[None], np.zeros((1, 3)), np.array([0.1]), np.zeros(3))
        measure.evaluate(state, far)
        assert not measure.penetration


def test_links_moving_away_contribute_less(paper_arm, paper_ellipsoids):
    state = RobotState(paper_arm).update([0.0, 0.6, 1.2, 0.9], np.zeros(4))
    measure = CollidabilityMeasure(paper_arm, paper_ellipsoids)
    centre = state.link_placement("link3").act(np.array([0, 0, 0.5]))
    pos = centre + np.array([0, 0.6, 0])
    towards = SceneSample(0, pos[None], np.array([[0, -0.5, 0]]), np.array([0.1]), np.zeros(3))
    away = SceneSample(0, pos[None], np.array([[0, 0.5, 0]]), np.array([0.1]), np.zeros(3))
    r_towards = measure.evaluate_detailed(state, towards)
    assert COLLISION in r_towards.branches
    v_towards = r_towards.value
    v_away = measure.evaluate(state, away).value
    assert v_away < 0.05 * v_towards
    dist = MinDistanceMeasure(paper_arm, paper_ellipsoids)
    assert dist.evaluate(state, towards).value == pytest.approx(dist.evaluate(state, away).value)


def test_branch_labels_cover_all_cases():
    assert {ZERO, SPLINE, COLLISION, PENETRATION} == {0, 1, 2, 3}
