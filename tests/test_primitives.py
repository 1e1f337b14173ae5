"""Boxes and capsules: the shapes, their distances against coal and by hand, the barrier rows of
each witness feature against central differences, the compiled rows against the numpy ones, and
runs that keep off a box."""

import coal
import numpy as np
import pinocchio as pin
import pytest
from conftest import random_q
from scipy.spatial.transform import Rotation
from test_safety import central_differences

from collidability.control.primitive_barrier import primitive_records, primitive_rows
from collidability.control.safety import SafetyFilter
from collidability.errors import CollidabilityError
from collidability.geometry._primitive_kernel import (
    BOX,
    CAPSULE,
    DISTANCE,
    EXACT,
    FEATURE,
    FEATURE_POINT,
    LINE,
    NORMAL,
    PAIR_SIZE,
    PLANE,
    POINT,
    WITNESS,
    primitive_pairs,
)
from collidability.measures import SceneSample
from collidability.obstacles import Box, Capsule, Obstacle, Scene, SphereObstacle, StaticMotion, UniformMotion
from collidability.proximity import FALLBACK_EPA_TOLERANCE, LinkEllipsoids, ProximityPass, distance_request
from collidability.state import RobotState

I3 = np.eye(3)


def test_the_shapes_check_their_sizes():
    assert Box((0.2, 0.4, 0.6)).half_extents.tolist() == [0.1, 0.2, 0.3]
    assert Box((0.2, 0.4, 0.6)).bounding_radius == pytest.approx(np.sqrt(0.14))
    assert Capsule(0.05, 0.3).bounding_radius == pytest.approx(0.2)
    assert Capsule(0.05, 0.0).length == 0.0  # a sphere, as a capsule
    with pytest.raises(CollidabilityError, match=r"Box: size must be 3 positive finite number\(s\) of metres"):
        Box((0.2, 0.0, 0.1))
    with pytest.raises(CollidabilityError, match="Box: size must be 3"):
        Box((0.2, 0.1))
    with pytest.raises(CollidabilityError, match="Capsule: radius must be 1 positive"):
        Capsule(0.0, 0.3)
    with pytest.raises(CollidabilityError, match="Capsule: length must be 1 non-negative"):
        Capsule(0.1, -0.3)
    with pytest.raises(CollidabilityError, match="only a sphere may turn"):
        Scene([Obstacle(Box((0.1, 0.1, 0.1)), UniformMotion(np.zeros(3), np.zeros(3), angular_velocity_world=[0, 0, 1.0]),
                        "spinning")])


def test_the_scene_packs_boxes_and_capsules_with_their_frames():
    """Half extents, a capsule's (radius, half length), the frame at t = 0, positions that move,
    bounding radii and the places in the obstacle list, after spheres and half-spaces alike."""
    turned = pin.rpy.rpyToMatrix(0.0, 0.0, np.pi / 2)
    box = Obstacle(Box((0.2, 0.4, 0.6)), StaticMotion([1.0, 0.0, 0.0], turned), "box")
    pole = Obstacle(Capsule(0.05, 0.3), UniformMotion([0.0, 0.0, 1.0], [0.1, 0.0, 0.0]), "pole")
    scene = Scene([SphereObstacle(0.1, StaticMotion(np.zeros(3))), box, pole])
    assert scene.kinds == {"sphere", "primitive"} and scene.block_counts == (1, 0, 2)
    sample = scene.sample(2.0)
    boxes = sample.primitives
    assert boxes.kinds.tolist() == [BOX, CAPSULE] and boxes.indices.tolist() == [1, 2]
    assert np.allclose(boxes.sizes, [[0.1, 0.2, 0.3], [0.05, 0.15, 0.0]])
    assert np.allclose(boxes.frames[0], turned) and np.allclose(boxes.frames[1], I3)
    assert np.allclose(boxes.positions, [[1.0, 0.0, 0.0], [0.2, 0.0, 1.0]])
    assert np.allclose(boxes.velocities[1], [0.1, 0.0, 0.0])
    assert np.allclose(boxes.bounding, [np.sqrt(0.14), 0.2])
    grid = scene.sample_grid([0.0, 2.0])
    assert np.allclose(grid.primitives.positions[1], boxes.positions) and np.allclose(grid.row(0).primitives.positions[1],
                                                                                      [0.0, 0.0, 1.0])


def _record(center, radii, kind, size, position=np.zeros(3), frame=I3, rotation=I3):
    out = np.zeros((1, 1, PAIR_SIZE))
    primitive_pairs(np.array([center], dtype=float), np.array([rotation], dtype=float), np.array([radii], dtype=float),
                    np.ones(1, dtype=np.int64), np.array([kind]), np.array([size], dtype=float),
                    np.array([position], dtype=float), np.array([frame], dtype=float), 40, out)
    return out[0, 0]


@pytest.mark.parametrize("offset, expected, feature", [
    ((0.0, 0.05, 0.5), 0.5 - 0.3 - 0.1, PLANE),  # over the top face
    ((0.4, 0.0, 0.7), np.hypot(0.3, 0.4) - 0.1, LINE),  # beyond the edge x = 0.1, z = 0.3
    ((0.4, 0.5, 0.6), np.sqrt(0.3**2 + 0.3**2 + 0.3**2) - 0.1, POINT),  # beyond the corner
])
def test_a_ball_near_a_box_face_edge_or_corner_has_the_known_distance(offset, expected, feature):
    """A ball of 0.1 m near the box 0.2 x 0.4 x 0.6 m at (1, 2, 3), turned 90 degrees about z: the
    distance to the face, edge or corner by hand, that feature, and witness points d apart."""
    frame = pin.rpy.rpyToMatrix(0.0, 0.0, np.pi / 2)
    position = np.array([1.0, 2.0, 3.0])
    center = position + frame @ np.array(offset)
    rec = _record(center, np.full(3, 0.1), BOX, [0.1, 0.2, 0.3], position, frame)
    assert rec[DISTANCE] == pytest.approx(expected, abs=1e-12)
    assert rec[EXACT] == 1.0 and rec[FEATURE] == feature
    normal = rec[NORMAL:NORMAL + 3]
    assert np.allclose(rec[WITNESS:WITNESS + 3], center + 0.1 * normal, atol=1e-12)
    local = frame.T @ (rec[WITNESS:WITNESS + 3] + expected * normal - position)  # the obstacle's witness
    assert np.all(np.abs(local) <= np.array([0.1, 0.2, 0.3]) + 1e-12)


def test_a_ball_beside_a_capsule_or_past_its_end_has_the_known_distance():
    """Capsule of radius 0.05 and length 0.4 along z: beside it, the axis distance less both radii
    (a line feature); past its end, the distance to the end cap's centre (a point)."""
    beside = _record([0.5, 0.0, 0.1], np.full(3, 0.1), CAPSULE, [0.05, 0.2, 0.0])
    assert beside[DISTANCE] == pytest.approx(0.5 - 0.05 - 0.1, abs=1e-12) and beside[FEATURE] == LINE
    past = _record([0.3, 0.0, 0.6], np.full(3, 0.1), CAPSULE, [0.05, 0.2, 0.0])
    assert past[DISTANCE] == pytest.approx(0.5 - 0.05 - 0.1, abs=1e-12) and past[FEATURE] == POINT
    assert np.allclose(past[FEATURE_POINT:FEATURE_POINT + 3], [0.0, 0.0, 0.2])


def _random_pair(rng, kind):
    radii = rng.uniform(0.02, 0.15, 3)
    rotation, frame = Rotation.random(2, random_state=rng).as_matrix()
    position = rng.normal(size=3) * 0.1
    if kind == BOX:
        size = rng.uniform(0.02, 0.3, 3)
        shape = coal.Box(*(2 * size))
    else:
        size = np.array([rng.uniform(0.01, 0.1), rng.uniform(0.0, 0.2), 0.0])
        shape = coal.Capsule(size[0], 2 * size[1])
    center = position + rng.normal(size=3) * 0.3
    return radii, rotation, frame, position, size, shape, center


@pytest.mark.parametrize("kind", [BOX, CAPSULE])
def test_the_compiled_distance_equals_coal_on_ten_thousand_random_pairs(kind):
    """Random ellipsoids, poses and sizes: every certified pair's distance within 1e-6 m of coal's
    at tight tolerance (separated, and a capsule's shallow penetration), its witness within
    1e-5 m; every pair the kernel leaves (penetration) gets a lower bound of coal's depth at its
    default EPA tolerance. And coal's tight EPA is wrong for these shapes: the pass avoids it."""
    rng = np.random.default_rng(80 + kind)
    tight, loose, result = distance_request(), distance_request(FALLBACK_EPA_TOLERANCE), coal.DistanceResult()
    separated = penetrating = left = wrong_tight = 0
    for _ in range(10_000):
        radii, rotation, frame, position, size, shape, center = _random_pair(rng, kind)
        rec = _record(center, radii, kind, size, position, frame, rotation)
        link, obstacle = (coal.Ellipsoid(*radii), coal.Transform3s(rotation, center)), (shape,
                                                                                       coal.Transform3s(frame, position))
        result.clear()
        d_tight = coal.distance(*link, *obstacle, tight, result)
        if d_tight > 0:
            separated += 1
            assert rec[EXACT] == 1.0
            assert rec[DISTANCE] == pytest.approx(d_tight, abs=1e-6)
            assert np.allclose(rec[WITNESS:WITNESS + 3], result.getNearestPoint1(), atol=1e-5)
            continue
        result.clear()
        d_loose = coal.distance(*link, *obstacle, loose, result)
        penetrating += 1
        wrong_tight += abs(d_tight - d_loose) > 1e-3
        if rec[EXACT] == 1.0:
            assert rec[DISTANCE] == pytest.approx(d_loose, abs=1e-5)
        else:
            left += 1
            assert rec[DISTANCE] <= d_loose + 1e-6
    assert separated > 5000 and penetrating > 200 and left > 0
    assert wrong_tight > 0


def test_the_pass_gives_coals_depth_where_the_kernel_leaves_a_pair_and_the_mount_is_out(panda, panda_ellipsoids):
    """A box through a moving link: coal's depth at its default EPA tolerance (``push_out``: the
    kernel's face bound, below it); a table under the base is its mount (inf)."""
    links = LinkEllipsoids(panda, panda_ellipsoids, list(panda_ellipsoids))  # the base's link too
    state = RobotState(panda).update(random_q(panda, np.random.default_rng(81)), np.zeros(panda.nv))
    links.update(state)
    li = len(links) - 2
    scene = Scene([Obstacle(Box((0.06, 0.06, 0.06)), StaticMotion(links.centers[li]), "through"),
                   Obstacle(Box((1.0, 1.0, 0.1)), StaticMotion([0.0, 0.0, -0.05]), "table")])
    out = ProximityPass(panda, links).compute(state, scene.sample(0.0))
    request, result = distance_request(FALLBACK_EPA_TOLERANCE), coal.DistanceResult()
    depth = coal.distance(coal.Ellipsoid(*links.radii[li]), coal.Transform3s(links.rotations[li], links.centers[li]),
                          coal.Box(0.06, 0.06, 0.06), coal.Transform3s(I3, links.centers[li]), request, result)
    assert depth < 0 and not out.exact[li, 0]
    assert out.distance[li, 0] == pytest.approx(depth, abs=1e-12)
    bound = ProximityPass(panda, links, medial_axis="push_out").compute(state, scene.sample(0.0))
    assert bound.distance[li, 0] <= depth + 1e-9
    base = [i for i, j in enumerate(links.joint_ids) if j == 0]
    assert base and np.all(out.distance[base, 1] == np.inf)


def _moving_box_scene(robot, rng, links, kind):
    """q(t) = q0 (+) (v t + a t^2 / 2) and three primitives near the arm translating with constant
    acceleration, small enough that many pairs meet an edge or a corner."""
    q0, v, a = random_q(robot, rng, 1.2), rng.normal(size=robot.nv), rng.normal(size=robot.nv) * 3.0
    state = RobotState(robot).update(q0, v)
    links.update(state)
    frames = Rotation.random(3, random_state=rng).as_matrix()
    p0 = links.centers[rng.integers(1, len(links), 3)] + rng.normal(size=(3, 3)) * 0.25
    vo, ao = rng.normal(size=(3, 3)), rng.normal(size=(3, 3))
    sizes = rng.uniform(0.02, 0.12, (3, 3)) * np.array([[1.0], [1.0], [4.0]])  # one large box: faces
    shapes = [Box(tuple(s)) if kind == BOX else Capsule(s[0] / 2, s[1]) for s in sizes]

    def at(t):  # a fresh Data each time
        q = pin.integrate(robot.model, q0, v * t + 0.5 * a * t * t)
        st = RobotState(robot).update(q, v + a * t)
        scene = Scene([Obstacle(shape, UniformMotion(p + (vk + 0.5 * ak * t) * t, vk + ak * t, t0=t,
                                                     start_rotation_world=frame), f"o{i}")
                       for i, (shape, frame, p, vk, ak) in enumerate(zip(shapes, frames, p0, vo, ao))])
        sample = scene.sample(t)
        sample.primitives.accelerations[:] = ao  # the uniform motion's snapshot, with its acceleration
        return st, SceneSample.trusted(t, sample, np.zeros(robot.task_dim))

    return at, a


@pytest.mark.parametrize("kind", [BOX, CAPSULE])
@pytest.mark.parametrize("name", ["panda", "xarm7"])
def test_primitive_barrier_derivatives_match_central_differences_on_every_feature(name, kind, panda, panda_ellipsoids,
                                                                                  xarm7, xarm7_ellipsoids):
    """hdot and hddot = drift + jacobian qddot against central differences of h, for every
    separated pair whose witness feature stays put over the stencil (a face, an edge, a corner;
    a capsule's side or end), near contact and far. The differences are Richardson-extrapolated
    (steps 1e-4 and 5e-5 s), so their own error is far below the bounds."""
    robot, ell = (panda, panda_ellipsoids) if name == "panda" else (xarm7, xarm7_ellipsoids)
    filt = SafetyFilter(robot, ell)
    rng = np.random.default_rng(82 + kind)
    eps = 1e-4
    checked = {PLANE: 0, LINE: 0, POINT: 0}
    near = 0
    for _ in range(25):
        at, a = _moving_box_scene(robot, rng, filt.links, kind)

        def rows_at(t, at=at):
            state, scene = at(t)
            filt.links.update(state)
            return primitive_rows(filt, state, scene, select=False)[0], primitive_records(filt, scene)

        rows, records = rows_at(0.0)
        features = [rows_at(t)[1][..., FEATURE].reshape(-1) for t in (-eps, eps)]
        coarse, fine = (central_differences(lambda t, rows_at=rows_at: rows_at(t)[0].h, step) for step in (eps, eps / 2))
        hdot_fd, hddot_fd = ((4.0 * f - c) / 3.0 for c, f in zip(coarse[1:], fine[1:]))  # Richardson: O(eps^4)
        feature = records[..., FEATURE].reshape(-1)
        distance = records[..., DISTANCE].reshape(-1)
        keep = (feature == features[0]) & (feature == features[1]) & (records[..., EXACT].reshape(-1) == 1.0) \
            & (distance > 1e-3)
        scale = 1.0 + np.abs(hddot_fd[keep])
        assert np.allclose(rows.hdot[keep], hdot_fd[keep], rtol=1e-6, atol=1e-6)
        assert np.all(np.abs((rows.drift + rows.jacobian @ a - hddot_fd)[keep]) <= 1e-6 * scale)
        for f in checked:
            checked[f] += int(np.sum(keep & (feature == f)))
        near += int(np.sum(keep & (distance < 0.05)))
    assert checked[LINE] >= 20 and checked[POINT] >= 20 and (kind == CAPSULE or checked[PLANE] >= 20)
    assert near >= 5


@pytest.mark.parametrize("kind", [BOX, CAPSULE])
def test_the_compiled_rows_equal_the_numpy_rows(kind, panda, panda_ellipsoids):
    """Every pair's row (select off), in the same order: Jacobian, bound, h, hdot and drift."""
    from collidability.control._safety_kernel import primitive_barrier_rows
    from collidability.control.safety import kernel_scene

    filt = SafetyFilter(panda, panda_ellipsoids)
    rng = np.random.default_rng(84 + kind)
    moving = filt.constants.moving
    for _ in range(10):
        at, _ = _moving_box_scene(panda, rng, filt.links, kind)
        state, scene = at(0.0)
        filt.links.update(state)
        reference, least = primitive_rows(filt, state, scene, select=False)
        boxes = kernel_scene(scene.obstacles)[2]
        P = len(moving) * len(boxes[0])
        jacobian, lower, h, hdot, drift = np.zeros((P, panda.nv)), np.zeros(P), np.zeros(P), np.zeros(P), np.zeros(P)
        link, obstacle, smallest = np.zeros(P, np.int64), np.zeros(P, np.int64), np.zeros(1)
        params = np.array([filt.settings.clearance_margin, filt.settings.barrier_gain,
                           filt.settings.activation_distance, filt.settings.horizon, 0.0])
        count = primitive_barrier_rows(state.joint_jacobians, state.joint_jacobians_dot, state.v,
                                       filt.constants.moving_support, np.ascontiguousarray(filt.links.centers[moving]),
                                       np.ascontiguousarray(filt.links.rotations[moving]), filt.constants.moving_radii,
                                       *boxes, params, 40, 0, jacobian, lower, h, hdot, drift, link, obstacle, smallest)
        assert count == P == len(reference.h)
        for ours, theirs in ((jacobian, reference.jacobian), (lower, reference.lower), (h, reference.h),
                             (hdot, reference.hdot), (drift, reference.drift)):
            assert np.allclose(ours, theirs, rtol=1e-12, atol=1e-12)
        assert np.array_equal(link, reference.pairs[:, 0]) and smallest[0] == pytest.approx(least, abs=1e-15)


def test_the_compiled_filter_step_keeps_the_references_box_rows(panda, panda_ellipsoids):
    """With spheres, boxes and capsules, the compiled filter step (its rows, broad phase, QP and
    record) against the Python reference (numpy rows, quadprog), state by state."""
    from collidability.control.safety import SafetySettings

    compiled = SafetyFilter(panda, panda_ellipsoids, SafetySettings(self_collision=False))
    reference = SafetyFilter(panda, panda_ellipsoids, SafetySettings(self_collision=False, solver="quadprog"))
    rng = np.random.default_rng(86)
    solved = feasible = 0
    for trial in range(30):
        at, _ = _moving_box_scene(panda, rng, compiled.links, BOX if trial % 2 else CAPSULE)
        state, boxes = at(0.0)
        spheres = rng.normal(size=(2, 3)) * 0.3 + state.ee_position
        block = boxes.primitives
        obstacles = ([SphereObstacle(0.05, UniformMotion(c, rng.normal(size=3)), f"s{i}") for i, c in enumerate(spheres)]
                     + [Obstacle(Box(tuple(2 * size)) if code == BOX else Capsule(size[0], 2 * size[1]),
                                 UniformMotion(p, u, start_rotation_world=frame), f"b{i}")
                        for i, (code, size, p, u, frame) in enumerate(zip(block.kinds, block.sizes, block.positions,
                                                                          block.velocities, block.frames))])
        scene = SceneSample.trusted(0.0, Scene(obstacles).sample(0.0), np.zeros(panda.task_dim))
        nominal = np.clip(state.N + rng.normal(size=panda.nv) * 20.0, -panda.torque_limits, panda.torque_limits)
        a, b = compiled.filter(state, scene, nominal), reference.filter(state, scene, nominal)
        # an infeasible QP's least-slack solution is the two solvers' to their tolerance
        tolerance = 1e-6 if b.infeasible else 1e-9
        assert np.abs(a.tau - b.tau).max() <= tolerance * (1.0 + np.abs(b.tau).max())
        assert (a.intervened, a.infeasible, a.pair_rows) == (b.intervened, b.infeasible, b.pair_rows)
        if not b.infeasible:
            assert np.array_equal(a.active_rows, b.active_rows)
            feasible += 1
        if b.min_obstacle_distance < compiled.settings.activation_distance:  # beyond it, a lower bound
            assert a.min_obstacle_distance == pytest.approx(b.min_obstacle_distance, abs=1e-12)
        solved += a.intervened
    assert solved >= 10 and feasible >= 10
