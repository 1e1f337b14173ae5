"""Boxes, capsules, cylinders and convex meshes: the shapes, their distances against coal and by hand, the barrier rows of
each witness feature against central differences, the compiled rows against the numpy ones, and
runs that keep off a box."""

import coal
import numpy as np
import pinocchio as pin
import pytest
from conftest import bundled_config_data, random_q
from scipy.spatial.transform import Rotation
from test_safety import central_differences

from collidability.control.primitive_barrier import primitive_records, primitive_rows
from collidability.control.safety import SafetyFilter
from collidability.errors import CollidabilityError
from collidability.geometry._hull_kernel import HULL_HEADER
from collidability.geometry._primitive_kernel import (
    BOX,
    CAPSULE,
    CIRCLE,
    CYLINDER,
    DISTANCE,
    ELLIPSOID,
    EXACT,
    FEATURE,
    FEATURE_POINT,
    HALF_SPACE,
    LINE,
    NORMAL,
    PAIR_SIZE,
    PLANE,
    POINT,
    POLYTOPE,
    SURFACE,
    WITNESS,
    primitive_pairs,
)
from collidability.geometry.distance import polish_ellipsoid_sphere
from collidability.measures import SceneSample
from collidability.obstacles import (
    Box,
    Capsule,
    ConvexMesh,
    Cylinder,
    HalfSpace,
    Obstacle,
    Scene,
    SolidEllipsoid,
    Sphere,
    SphereObstacle,
    StaticMotion,
    UniformMotion,
)
from collidability.obstacles.scene import primitive_shape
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
    spinning = Scene([Obstacle(Box((0.1, 0.1, 0.1)), UniformMotion(np.zeros(3), np.zeros(3),
                                                                    angular_velocity_world=[0, 0, 1.0]), "spinning")])
    assert spinning.sample(0.0).primitives.angular_velocities.tolist() == [[0.0, 0.0, 1.0]]  # a box may turn
    turning_plane = Scene([Obstacle(HalfSpace(), UniformMotion(np.zeros(3), np.zeros(3),
                                                               angular_velocity_world=[0, 0, 1.0]), "spinning")])
    assert turning_plane.sample(0.0).primitives.kinds.tolist() == [HALF_SPACE]  # a half-space may turn


def test_each_primitive_packs_itself_and_says_what_it_is():
    """Every convex primitive registers its kind code, packs into a sizes row that reads back to
    the same shape, names the geometry MuJoCo and the playback build, and its bounding box holds
    its points (sampled on its surface); a sphere is not a primitive, and says so by name."""
    from collidability.obstacles.scene import primitive_code, primitive_shape
    from collidability.obstacles.shapes import PRIMITIVE_CLASSES

    rng = np.random.default_rng(5)
    mesh = random_convex_mesh(rng)
    shapes = {BOX: Box((0.2, 0.4, 0.6)), CAPSULE: Capsule(0.05, 0.3), CYLINDER: Cylinder(0.04, 0.12),
              ELLIPSOID: SolidEllipsoid((0.09, 0.07, 0.12)), POLYTOPE: mesh, HALF_SPACE: HalfSpace((0.0, 0.6, 0.8))}
    assert {k: type(v) for k, v in shapes.items()} == PRIMITIVE_CLASSES  # a turning half-space packs as one too
    geometry = {BOX: "box", CAPSULE: "capsule", CYLINDER: "cylinder", ELLIPSOID: "ellipsoid", POLYTOPE: "mesh",
                HALF_SPACE: "half_space"}
    for kind, shape in shapes.items():
        code, size = primitive_code(shape)
        assert code == kind and shape.geometry()[0] == geometry[kind]
        again = primitive_shape(code, size)
        if kind == POLYTOPE:
            assert np.allclose(again.vertices, mesh.vertices)
        else:
            assert again == shape
        if kind == HALF_SPACE:  # unbounded
            assert np.all(shape.bounding_half_extents == np.inf)
            continue
        directions = rng.normal(size=(200, 3))
        directions /= np.linalg.norm(directions, axis=1, keepdims=True)
        coal_shape, result = shape.coal_shape(), coal.DistanceResult()
        for u in directions:  # the shape's surface points nearest points around it (coal's)
            result.clear()
            coal.distance(coal_shape, coal.Transform3s(I3, np.zeros(3)), coal.Sphere(1e-9),
                          coal.Transform3s(I3, 2.0 * shape.bounding_radius * u), distance_request(), result)
            assert np.all(np.abs(result.getNearestPoint1()) <= shape.bounding_half_extents + 1e-6)
    assert Sphere(0.1).geometry() == ("sphere", {"radius": 0.1}) and Sphere(0.1).primitive_kind is None
    with pytest.raises(CollidabilityError, match="Sphere is not a convex primitive; they are Box, Capsule"):
        primitive_code(Sphere(0.1))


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


def random_convex_mesh(rng, scale=1.0):
    """A convex mesh of one of three families: random points (many small faces), a prism (a
    polygon's edges and corners, coplanar side triangles merged) or a scaled, turned icosahedron."""
    family = rng.integers(3)
    if family == 0:
        points = rng.normal(size=(int(rng.integers(8, 40)), 3)) * rng.uniform(0.03, 0.15, 3)
    elif family == 1:
        sides = int(rng.integers(3, 13))
        angles = 2 * np.pi * np.arange(sides) / sides
        ring = np.stack([np.cos(angles), np.sin(angles)], axis=1) * rng.uniform(0.02, 0.15)
        height = rng.uniform(0.02, 0.3)
        points = np.concatenate([np.column_stack([ring, np.full(sides, z)]) for z in (-height / 2, height / 2)])
    else:
        t = (1 + 5 ** 0.5) / 2
        base = np.array([[-1, t, 0], [1, t, 0], [-1, -t, 0], [1, -t, 0], [0, -1, t], [0, 1, t], [0, -1, -t],
                         [0, 1, -t], [t, 0, -1], [t, 0, 1], [-t, 0, -1], [-t, 0, 1]], dtype=float)
        points = base @ (Rotation.random(random_state=rng).as_matrix() * rng.uniform(0.01, 0.08, 3))
    return ConvexMesh(points * scale + rng.normal(size=3) * 0.02)


def _random_pair(rng, kind):
    radii = rng.uniform(0.02, 0.15, 3)
    rotation, frame = Rotation.random(2, random_state=rng).as_matrix()
    position = rng.normal(size=3) * 0.1
    if kind == BOX:
        size = rng.uniform(0.02, 0.3, 3)
        shape = coal.Box(*(2 * size))
    elif kind == CAPSULE:
        size = np.array([rng.uniform(0.01, 0.1), rng.uniform(0.0, 0.2), 0.0])
        shape = coal.Capsule(size[0], 2 * size[1])
    elif kind == CYLINDER:
        size = np.array([rng.uniform(0.01, 0.15), rng.uniform(0.005, 0.2), 0.0])
        shape = coal.Cylinder(size[0], 2 * size[1])
    elif kind == ELLIPSOID:
        size = rng.uniform(0.01, 0.2, 3)
        shape = coal.Ellipsoid(*size)
    elif kind == HALF_SPACE:
        size = rng.normal(size=3)
        size /= np.linalg.norm(size)
        shape = coal.Halfspace(size, 0.0)
    else:
        mesh = random_convex_mesh(rng)
        size, shape = mesh.packed(), mesh.coal_shape()
    center = position + rng.normal(size=3) * 0.3
    return radii, rotation, frame, position, size, shape, center


@pytest.mark.parametrize("kind", [BOX, CAPSULE, POLYTOPE, CYLINDER, ELLIPSOID, HALF_SPACE])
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
    if kind == HALF_SPACE:  # a turning half-space's closed form: every pair exact, penetrating too
        assert separated > 3000 and penetrating > 3000 and left == 0
    else:
        assert separated > 5000 and penetrating > 200 and left > 0
        assert wrong_tight > 0


def _point_distance(center, radii, rotation, point):
    """The signed distance of ``point`` from the ellipsoid and its nearest point, by the sphere solve (a sphere
    of radius 0)."""
    solved, d, witness, _ = polish_ellipsoid_sphere(np.array([radii]), np.array([rotation]), np.array([center]),
                                                    np.array([point]), np.zeros(1))
    assert solved[0, 0]
    return d[0, 0], witness[0, 0]


def test_a_rim_or_a_corner_record_is_the_point_distance_of_its_own_point():
    """A cylinder pair on its rim (the circle's solve ends in closed form from its multiplier, not
    a point solve) and a mesh pair at a corner (certified without the polytope's nearest point):
    the record's distance is the point-ellipsoid distance of the rim's point, or of the corner,
    to 1e-12, that point lies on the rim, or is one of the hull's corners, and the witness is the
    ellipsoid's nearest point to it."""
    rng = np.random.default_rng(31)
    circles = corners = 0
    for kind in (CYLINDER, POLYTOPE):
        for _ in range(3000):
            radii, rotation, frame, position, size, _, center = _random_pair(rng, kind)
            rec = _record(center, radii, kind, size, position, frame, rotation)
            if rec[EXACT] != 1.0 or rec[FEATURE] not in (CIRCLE, POINT):
                continue
            d, normal, witness = rec[DISTANCE], rec[NORMAL:NORMAL + 3], rec[WITNESS:WITNESS + 3]
            point = witness + d * normal
            local = frame.T @ (point - position)
            if rec[FEATURE] == CIRCLE:
                circles += 1
                assert np.hypot(local[0], local[1]) == pytest.approx(size[0], abs=1e-12)
                assert abs(local[2]) == pytest.approx(size[1], abs=1e-12)
            else:
                corners += 1
                count = int(size[0])
                vertices = size[HULL_HEADER:HULL_HEADER + 3 * count].reshape(count, 3)
                assert np.min(np.linalg.norm(vertices - local, axis=1)) < 1e-12
            expected, nearest = _point_distance(center, radii, rotation, point)
            assert d == pytest.approx(expected, abs=1e-12)
            assert np.allclose(witness, nearest, atol=1e-12)
    assert circles > 300 and corners > 300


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


def _moving_box_scene(robot, rng, links, kind, turning=False):
    """q(t) = q0 (+) (v t + a t^2 / 2) and three primitives near the arm translating with constant
    acceleration (``turning``: and turning at constant rates), small enough that many pairs meet
    an edge or a corner."""
    q0, v, a = random_q(robot, rng, 1.2), rng.normal(size=robot.nv), rng.normal(size=robot.nv) * 3.0
    state = RobotState(robot).update(q0, v)
    links.update(state)
    frames = Rotation.random(3, random_state=rng).as_matrix()
    p0 = links.centers[rng.integers(1, len(links), 3)] + rng.normal(size=(3, 3)) * 0.25
    vo, ao = rng.normal(size=(3, 3)), rng.normal(size=(3, 3))
    sizes = rng.uniform(0.02, 0.12, (3, 3)) * np.array([[1.0], [1.0], [4.0]])  # one large box: faces
    if kind == POLYTOPE:
        shapes = [random_convex_mesh(rng, scale) for scale in (1.0, 1.0, 3.0)]
    elif kind == ELLIPSOID:
        shapes = [SolidEllipsoid(tuple(s)) for s in sizes]
    elif kind == HALF_SPACE:  # planes through points near the arm (only turning ones are primitives)
        shapes = [HalfSpace(tuple(n)) for n in rng.normal(size=(3, 3))]
    else:
        shapes = [Box(tuple(s)) if kind == BOX else (Capsule if kind == CAPSULE else Cylinder)(s[0] / 2, s[1])
                  for s in sizes]

    spins = rng.normal(size=(3, 3)) * 2.0 if turning else np.zeros((3, 3))

    def at(t):  # a fresh Data each time
        q = pin.integrate(robot.model, q0, v * t + 0.5 * a * t * t)
        st = RobotState(robot).update(q, v + a * t)
        scene = Scene([Obstacle(shape, UniformMotion(p + (vk + 0.5 * ak * t) * t, vk + ak * t, t0=t,
                                                     angular_velocity_world=w,
                                                     start_rotation_world=pin.exp3(w * t) @ frame), f"o{i}")
                       for i, (shape, frame, p, vk, ak, w) in enumerate(zip(shapes, frames, p0, vo, ao, spins))])
        sample = scene.sample(t)
        sample.primitives.accelerations[:] = ao  # the uniform motion's snapshot, with its acceleration
        return st, SceneSample.trusted(t, sample, np.zeros(robot.task_dim))

    return at, a


@pytest.mark.parametrize("turning, kind", [(turning, kind) for kind in (BOX, CAPSULE, POLYTOPE, CYLINDER, ELLIPSOID)
                                            for turning in (False, True)] + [(True, HALF_SPACE)])
@pytest.mark.parametrize("name", ["panda", "xarm7"])
def test_primitive_barrier_derivatives_match_central_differences_on_every_feature(name, kind, turning, panda,
                                                                                  panda_ellipsoids, xarm7,
                                                                                  xarm7_ellipsoids):
    """hdot and hddot = drift + jacobian qddot against central differences of h, for every
    separated pair whose witness feature stays put over the stencil (a face, an edge, a corner;
    a capsule's side or end), near contact and far, translating shapes and turning ones. The
    differences are Richardson-extrapolated (steps 1e-4 and 5e-5 s), so their own error is far
    below the bounds."""
    robot, ell = (panda, panda_ellipsoids) if name == "panda" else (xarm7, xarm7_ellipsoids)
    filt = SafetyFilter(robot, ell)
    rng = np.random.default_rng(82 + kind)
    eps = 1e-4
    checked = {PLANE: 0, LINE: 0, POINT: 0, CIRCLE: 0, SURFACE: 0}
    near = 0
    for _ in range(25):
        at, a = _moving_box_scene(robot, rng, filt.links, kind, turning)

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
    if kind == CYLINDER:  # its side (a line), its caps (planes) and their rims (circles)
        assert checked[LINE] >= 20 and checked[PLANE] >= 10 and checked[CIRCLE] >= 20
    elif kind == ELLIPSOID:  # one smooth surface
        assert checked[SURFACE] >= 40 and checked[SURFACE] == sum(checked.values())
    elif kind == HALF_SPACE:  # a turning plane
        assert checked[PLANE] >= 40 and checked[PLANE] == sum(checked.values())
    else:
        assert checked[LINE] >= 20 and checked[POINT] >= 20 and (kind == CAPSULE or checked[PLANE] >= 20)
    assert near >= 5


@pytest.mark.parametrize("turning, kind", [(turning, kind) for kind in (BOX, CAPSULE, POLYTOPE, CYLINDER, ELLIPSOID)
                                            for turning in (False, True)] + [(True, HALF_SPACE)])
def test_the_compiled_rows_equal_the_numpy_rows(kind, turning, panda, panda_ellipsoids):
    """Every pair's row (select off), in the same order: Jacobian, bound, h, hdot and drift
    (translating shapes, and turning ones)."""
    from collidability.control._safety_kernel import SharedPairs, primitive_barrier_rows
    from collidability.control.safety import kernel_scene

    filt = SafetyFilter(panda, panda_ellipsoids)
    rng = np.random.default_rng(84 + kind)
    moving = filt.constants.moving
    for _ in range(10):
        at, _ = _moving_box_scene(panda, rng, filt.links, kind, turning)
        state, scene = at(0.0)
        filt.links.update(state)
        reference, least = primitive_rows(filt, state, scene, select=False)
        boxes = kernel_scene(scene.obstacles)[2]
        P = len(moving) * len(boxes[0])
        jacobian, lower, h, hdot, drift = np.zeros((P, panda.nv)), np.zeros(P), np.zeros(P), np.zeros(P), np.zeros(P)
        link, obstacle, smallest = np.zeros(P, np.int64), np.zeros(P, np.int64), np.zeros(1)
        params = np.array([filt.settings.clearance_margin, filt.settings.barrier_gain,
                           filt.settings.activation_distance, filt.settings.horizon, 0.0])
        centers = np.ascontiguousarray(filt.links.centers[moving])
        rotations = np.ascontiguousarray(filt.links.rotations[moving])

        buffers = (jacobian, lower, h, hdot, drift, link, obstacle, smallest)

        def rows(shared, centers=centers, rotations=rotations, state=state, boxes=boxes, params=params,
                 buffers=buffers):
            count = primitive_barrier_rows(state.joint_jacobians, state.joint_jacobians_dot, state.v,
                                           filt.constants.moving_support, centers, rotations,
                                           filt.constants.moving_radii, *boxes, params, 40, 0, *buffers, shared)
            return count, [a[:count].copy() for a in buffers[:6]]

        count, solved = rows(SharedPairs.none(len(moving)))
        assert count == P == len(reference.h)
        for ours, theirs in zip(solved, (reference.jacobian, reference.lower, reference.h, reference.hdot,
                                         reference.drift)):
            assert np.allclose(ours, theirs, rtol=1e-12, atol=1e-12)
        assert np.array_equal(link, reference.pairs[:, 0]) and smallest[0] == pytest.approx(least, abs=1e-15)
        # the step's pass (the min-distance measure's records, links in reverse order) read in place of
        # the solve: the same rows, bit for bit; and read indeed (a record moved 1 mm moves h by 1 mm)
        order = np.arange(len(moving))[::-1]
        records = np.zeros((len(moving), len(boxes[0]), PAIR_SIZE))
        primitive_pairs(np.ascontiguousarray(centers[order]), np.ascontiguousarray(rotations[order]),
                        np.ascontiguousarray(filt.constants.moving_radii[order]), np.ones(len(moving), np.int64),
                        boxes[0], boxes[1], boxes[2], boxes[3], 40, records)
        shared = SharedPairs(order.copy(), np.ones(1, np.bool_), np.zeros((0, 0), np.bool_), np.zeros((0, 0)),
                             np.zeros((0, 0, 3)), np.zeros((0, 0, 3)), records)
        count_shared, read = rows(shared)
        assert count_shared == count and all(np.array_equal(a, b) for a, b in zip(read, solved))
        records[0, 0, DISTANCE] += 1e-3
        moved = (len(moving) - 1) * len(boxes[0])  # the row of the last moving link and the first shape
        assert rows(shared)[1][2][moved] == pytest.approx(solved[2][moved] + 1e-3, abs=1e-12)


def test_the_compiled_filter_step_keeps_the_references_box_rows(panda, panda_ellipsoids):
    """With spheres, boxes and capsules (30 states), then convex meshes (20), the compiled filter
    step (its rows, broad phase, QP and record) against the Python reference (numpy rows,
    quadprog), state by state."""
    from collidability.control.safety import SafetySettings

    compiled = SafetyFilter(panda, panda_ellipsoids, SafetySettings(self_collision=False))
    reference = SafetyFilter(panda, panda_ellipsoids, SafetySettings(self_collision=False, solver="quadprog"))
    rng = np.random.default_rng(86)
    solved, feasible = np.zeros(2, int), np.zeros(2, int)
    for trial in range(50):
        group = int(trial >= 30)
        at, _ = _moving_box_scene(panda, rng, compiled.links, POLYTOPE if group else (BOX if trial % 2 else CAPSULE))
        state, boxes = at(0.0)
        spheres = rng.normal(size=(2, 3)) * 0.3 + state.ee_position
        block = boxes.primitives
        obstacles = ([SphereObstacle(0.05, UniformMotion(c, rng.normal(size=3)), f"s{i}") for i, c in enumerate(spheres)]
                     + [Obstacle(primitive_shape(code, size), UniformMotion(p, u, start_rotation_world=frame), f"b{i}")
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
            feasible[group] += 1
        if b.min_obstacle_distance < compiled.settings.activation_distance:  # beyond it, a lower bound
            assert a.min_obstacle_distance == pytest.approx(b.min_obstacle_distance, abs=1e-12)
        solved[group] += a.intervened
    assert solved[0] >= 10 and feasible[0] >= 10
    assert solved[1] >= 5 and feasible[1] >= 3


def _shelf_config(**changes):
    return bundled_config_data("panda_shelf", **changes)


def test_the_yaml_takes_boxes_and_capsules_with_poses_and_motions():
    from collidability.errors import ConfigError
    from collidability.experiment.run import build_obstacles

    data, parse = _shelf_config()
    data["obstacles"] += [
        {"name": "crate", "shape": {"type": "box", "size": [0.2, 0.1, 0.3]},
         "pose": {"position": [1.0, 1.0, 0.2], "rpy": [0.0, 0.0, 0.5]}},
        {"name": "pole", "shape": {"type": "capsule", "radius": 0.03, "length": 0.4},
         "motion": {"type": "uniform", "start": [1.0, -1.0, 0.5], "velocity": [0.0, 0.2, 0.0]}},
    ]
    scene = build_obstacles(parse(data, "t.yaml"))
    block = scene.sample(1.0).primitives
    assert scene.names[-2:] == ["crate", "pole"] and np.array_equal(block.indices, [0, 1, 2, 3, 4, 5, 7, 8])
    assert np.allclose(block.sizes[-2], [0.1, 0.05, 0.15]) and np.allclose(block.sizes[-1], [0.03, 0.2, 0.0])
    assert np.allclose(block.frames[-2], pin.rpy.rpyToMatrix(0.0, 0.0, 0.5))
    assert np.allclose(block.positions[-1], [1.0, -0.8, 0.5])
    for shape, message in (({"type": "box", "size": [0.2, 0.1]}, "at least 3 items"),
                           ({"type": "box", "size": [0.2, 0.0, 0.1]}, "greater than 0"),
                           ({"type": "capsule", "radius": 0.1}, "length"),
                           ({"type": "capsule", "radius": 0.1, "length": -1.0}, "greater than or equal to 0")):
        data, parse = _shelf_config()
        data["obstacles"] = [{"name": "x", "shape": shape, "pose": {"position": [2, 2, 2]}}]
        with pytest.raises(ConfigError, match=message):
            parse(data, "t.yaml")


def test_a_box_the_arm_starts_in_is_refused_and_the_table_is_the_mount():
    from collidability.errors import ObstacleInsideLink
    from collidability.experiment.run import build_experiment

    data, parse = _shelf_config()
    build_experiment(parse(data, "t.yaml"))  # the base on the table box: its mount
    data["obstacles"][1]["pose"]["position"] = [0.48, 0.0, 0.41]  # a board through the hand
    with pytest.raises(ObstacleInsideLink, match="obstacle 'shelf_bottom'.*move it or shrink it"):
        build_experiment(parse(data, "t.yaml"))


def test_live_spheres_keep_the_scenes_boxes():
    """set_obstacles replaces the spheres; the boxes stay in the step's sample, the compiled step
    reads them and gives the per-step Python path's torque."""
    from collidability.experiment.run import build_experiment

    data, parse = _shelf_config()
    experiment = build_experiment(parse(data, "t.yaml"))
    reactive = experiment.simulator.reactive
    reactive.set_obstacles([[0.5, 0.3, 0.5]], [[0.0, -0.3, 0.0]], radii=0.05)
    sample = reactive._obstacles_at(0.0)
    assert np.array_equal(sample.spheres.indices, [0]) and np.array_equal(sample.primitives.indices, np.arange(1, 7))
    assert reactive.compiled_step() is not None, reactive.compiled_reason
    tau = reactive.compute(0.0, experiment.q0, experiment.v0)
    reference = build_experiment(parse(data, "t.yaml")).simulator.reactive
    reference.compiled = False  # the per-step Python path
    reference.set_obstacles([[0.5, 0.3, 0.5]], [[0.0, -0.3, 0.0]], radii=0.05)
    assert np.abs(reference.compute(0.0, experiment.q0, experiment.v0) - tau).max() <= 1e-9 * (1 + np.abs(tau).max())


def test_the_playback_draws_boxes_capsules_cylinders_and_ellipsoids_and_looks_past_the_shelf():
    import meshcat
    import umsgpack

    from collidability.experiment.run import build_experiment
    from collidability.simulation_log import SimulationLog
    from collidability.viz.playback import RecordingWindow, build_scene

    data, parse = _shelf_config()
    data["obstacles"].append({"name": "pole", "shape": {"type": "capsule", "radius": 0.03, "length": 0.4},
                              "pose": {"position": [-1.0, 1.0, 0.5]}})
    data["obstacles"].append({"name": "can", "shape": {"type": "cylinder", "radius": 0.04, "length": 0.12},
                              "pose": {"position": [-1.0, -1.0, 0.5]}})
    data["obstacles"].append({"name": "head", "shape": {"type": "ellipsoid", "radii": [0.09, 0.07, 0.12]},
                              "pose": {"position": [-1.0, 0.0, 1.0]}})
    experiment = build_experiment(parse(data, "t.yaml"))
    robot = experiment.robot
    log = SimulationLog.allocate(3, robot.nq, robot.nv, robot.task_dim, len(experiment.obstacles), [], 0.01)
    log.q[:] = experiment.q0
    log.x_e[:] = [0.6, 0.0, 0.3]  # the hand in the shelf
    log.record_obstacles(slice(0, 3), experiment.obstacles.sample_grid([0.0, 0.01, 0.02]).poses)
    log.steps = 3
    window = RecordingWindow()
    build_scene(meshcat.Visualizer(window=window), robot, experiment.ellipsoids, log, experiment.obstacles)
    obstacles = window.tree["meshcat"]["obstacles"]
    assert b"BoxGeometry" in obstacles["obstacle2"]["shape"].object
    pole = obstacles[f"obstacle{len(experiment.obstacles) - 2}"]["shape"]
    assert b"CylinderGeometry" in pole["body"].object and b"SphereGeometry" in pole["cap_top"].object
    can = obstacles[f"obstacle{len(experiment.obstacles) - 1}"]["shape"]
    assert b"CylinderGeometry" in can["body"].object and "cap_top" not in can
    head = umsgpack.unpackb(obstacles[f"obstacle{len(experiment.obstacles)}"]["shape"].object)["object"]
    assert head["geometries"][0]["type"] == "SphereGeometry"  # meshcat's ellipsoid: a unit sphere, scaled
    assert np.allclose(np.reshape(head["object"]["matrix"], (4, 4)).T[:3, :3], np.diag([0.09, 0.07, 0.12]))
    (command,) = [umsgpack.unpackb(c) for c in window.tree["Cameras"]["default"]["rotated"]["<object>"].properties]
    x, z, minus_y = command["value"]  # meshcat's y-up frame
    assert x < 0.0  # from behind the arm: the shelf's sides and back are not in front of the hand


def test_mujoco_gets_the_boxes_capsules_cylinders_and_ellipsoids_as_mocap_geoms():
    mujoco = pytest.importorskip("mujoco")
    from collidability.engines.mujoco_engine import MujocoEngine
    from collidability.experiment.run import build_experiment

    data, parse = _shelf_config()
    data["obstacles"].append({"name": "pole", "shape": {"type": "capsule", "radius": 0.03, "length": 0.4},
                              "pose": {"position": [-1.0, 1.0, 0.5], "rpy": [np.pi / 2, 0.0, 0.0]}})
    data["obstacles"].append({"name": "can", "shape": {"type": "cylinder", "radius": 0.04, "length": 0.12},
                              "pose": {"position": [-1.0, -1.0, 0.5], "rpy": [0.0, np.pi / 2, 0.0]}})
    data["obstacles"].append({"name": "head", "shape": {"type": "ellipsoid", "radii": [0.09, 0.07, 0.12]},
                              "pose": {"position": [-1.0, 0.0, 1.0], "rpy": [0.0, 0.0, np.pi / 2]}})
    experiment = build_experiment(parse(data, "t.yaml"))
    engine = MujocoEngine(experiment.robot, experiment.obstacles, 1e-3)
    model = engine.mj_model
    (head,) = [g for g in range(model.ngeom) if model.geom_type[g] == mujoco.mjtGeom.mjGEOM_ELLIPSOID
               and model.geom_bodyid[g] >= model.nbody - 10]
    assert np.allclose(model.geom_size[head], [0.09, 0.07, 0.12])
    (can,) = [g for g in range(model.ngeom) if model.geom_type[g] == mujoco.mjtGeom.mjGEOM_CYLINDER
              and model.geom_bodyid[g] >= model.nbody - 10]
    assert np.allclose(model.geom_size[can][:2], [0.04, 0.06])
    boxes = [g for g in range(model.ngeom) if model.geom_type[g] == mujoco.mjtGeom.mjGEOM_BOX
             and model.geom_bodyid[g] >= model.nbody - 10]
    capsules = [g for g in range(model.ngeom) if model.geom_type[g] == mujoco.mjtGeom.mjGEOM_CAPSULE
                and model.geom_bodyid[g] >= model.nbody - 10]
    assert len(boxes) == 6 and len(capsules) == 1
    assert np.allclose(model.geom_size[boxes[0]], [0.8, 0.6, 0.02])  # half sizes
    assert np.allclose(model.geom_size[capsules[0]][:2], [0.03, 0.2])
    data_mj = mujoco.MjData(model)
    mujoco.mj_forward(model, data_mj)
    assert np.allclose(data_mj.geom_xpos[boxes[1]], [0.8, 0.0, 0.1])
    assert np.allclose(data_mj.geom_xmat[capsules[0]].reshape(3, 3)[:, 2], [0.0, -1.0, 0.0], atol=1e-12)
    assert np.allclose(data_mj.geom_xmat[can].reshape(3, 3)[:, 2], [1.0, 0.0, 0.0], atol=1e-12)
    assert np.allclose(data_mj.geom_xpos[head], [-1.0, 0.0, 1.0])
    assert np.allclose(data_mj.geom_xmat[head].reshape(3, 3)[:, 0], [0.0, 1.0, 0.0], atol=1e-12)


def test_the_look_ahead_predicts_the_backup_among_the_boxes():
    from collidability.experiment.run import build_experiment

    data, parse = _shelf_config()
    experiment = build_experiment(parse(data, "t.yaml"), lookahead=True)
    supervisor = experiment.simulator.reactive.lookahead
    sample = experiment.obstacles.sample(0.5)
    spheres = sample.spheres
    clearance = supervisor.predicted_clearance(experiment.q0, experiment.v0, spheres.positions, spheres.velocities,
                                               spheres.radii, primitives=sample.primitives)
    predicted = supervisor._prediction_simulator.obstacles.sample(0.0).primitives
    assert np.isfinite(clearance) and len(predicted.indices) == 6
    assert np.allclose(predicted.positions, sample.primitives.positions) and np.allclose(predicted.sizes,
                                                                                         sample.primitives.sizes)


@pytest.mark.slow
@pytest.mark.parametrize("measure", ["collidability", "min_distance"])
def test_the_compiled_loop_logs_what_the_python_loop_logs_in_the_shelf(measure):
    """The shelf scene with the filter: the compiled loop against the per-step Python loop, every
    logged field step by step (the min-distance measure reads the boxes too)."""
    from test_compiled_loop import _assert_same_log, _both

    from collidability.experiment.run import build_experiment

    data, parse = _shelf_config()
    python, compiled = _both(build_experiment(parse(data, "t.yaml"), measure=measure, duration=1.5), 1.5)
    assert compiled.python_steps == 0 and compiled.safety_intervened.any()
    _assert_same_log(python, compiled, tol=1e-9)


def _filter_keeps_clear_on_both_engines(config_for) -> None:
    """With the filter, on the Pinocchio engine (the compiled loop, no step in Python) and on
    MuJoCo: no collision, 1.5 cm kept, no torque or speed violation, the goal reached.
    ``config_for(engine)`` gives the YAML mapping and its parser."""
    from collidability.experiment.run import run_experiment

    for engine in ("pinocchio", "mujoco"):
        data, parse = config_for(engine)
        filtered = run_experiment(parse(data, "t.yaml"), None, None, safety=True)
        m = filtered.metrics
        assert not m["collided"] and m["min_clearance_m"] > 0.015 and m["torque_bound_violations"] == 0, engine
        assert m["speed_violation_steps"] == 0 and m["final_tracking_error_m"] < 1e-3, engine
        if engine == "pinocchio":
            assert filtered.log.loop == "compiled" and filtered.log.python_steps == 0


@pytest.mark.slow
def test_in_the_shelf_the_law_hits_a_board_and_the_filter_keeps_clear():
    """The bundled shelf scene: the paper's law alone takes a link into the shelf (hit_obstacle
    names the board); with the filter every link keeps clear, within every limit, and the hand
    reaches its goal; MuJoCo gives the same outcome."""
    from collidability.experiment.run import run_experiment

    data, parse = _shelf_config(simulation__duration=3.5)
    law = run_experiment(parse(data, "t.yaml"), None, None, safety=False).metrics
    assert law["collided"] and law["hit_obstacle"].startswith("shelf_"), (law["min_clearance_m"], law["hit_obstacle"])
    _filter_keeps_clear_on_both_engines(lambda engine: _shelf_config(simulation__duration=3.5,
                                                                     simulation__engine=engine))


@pytest.mark.slow
def test_beside_the_wall_the_law_meets_the_sliding_crate_and_the_filter_keeps_clear():
    """The bundled wall scene: a crate slides over the upper arm. The paper's law alone, reading
    the crate by its nearest point, still touches it; with the filter every link keeps clear of
    the crate, the wall and the table, within every limit, compiled; MuJoCo gives the same."""
    from collidability.experiment.run import run_experiment

    data, parse = bundled_config_data("panda_wall")
    law = run_experiment(parse(data, "t.yaml"), None, None, safety=False)
    assert law.metrics["collided"] and law.metrics["hit_obstacle"] == "crate", law.metrics["min_clearance_m"]
    assert np.any(law.log.measure_values["collidability"] > 0)
    _filter_keeps_clear_on_both_engines(lambda engine: bundled_config_data("panda_wall", simulation__engine=engine))


def _turning_can_config(engine="pinocchio"):
    """The wall scene with its crate an exact cylinder lying across the path, turning about the
    world's x and z as it slides."""
    data, parse = bundled_config_data("panda_wall", simulation__engine=engine)
    crate = data["obstacles"][2]
    crate["shape"] = {"type": "cylinder", "radius": 0.07, "length": 0.2}
    crate["motion"] = {**crate["motion"], "angular_velocity": [1.0, 0.0, 0.5], "rpy": [np.pi / 2, 0.0, 0.0]}
    return data, parse


@pytest.mark.slow
def test_a_turning_cylinder_runs_compiled_as_in_python_and_the_filter_keeps_clear_of_it():
    """The wall scene with the crate a turning cylinder: the compiled loop logs what the per-step
    Python loop logs (1.5 s, every field); with the filter every link keeps clear of it on both
    engines, within every limit."""
    from test_compiled_loop import _assert_same_log, _both

    from collidability.experiment.run import build_experiment

    data, parse = _turning_can_config()
    python, compiled = _both(build_experiment(parse(data, "t.yaml"), duration=1.5), 1.5)
    assert compiled.python_steps == 0 and compiled.safety_intervened.any()
    _assert_same_log(python, compiled, tol=1e-9)
    _filter_keeps_clear_on_both_engines(_turning_can_config)


def test_live_shapes_replace_the_scene_and_move_under_their_motions():
    """set_shapes with tracked boxes and a sphere: the step's sample is theirs, extrapolated by
    their motions; the compiled step gives the torque of a controller built with that scene;
    None goes back to the construction's scene."""
    from collidability.experiment.run import build_experiment

    data, parse = _shelf_config()
    experiment = build_experiment(parse(data, "t.yaml"))
    reactive = experiment.simulator.reactive
    tracked = [Obstacle(Box((0.3, 0.6, 0.02)), UniformMotion([0.8, 0.0, 0.1], [0.0, 0.0, 0.05], t0=0.2), "board"),
               Obstacle(Capsule(0.03, 0.4), StaticMotion([0.6, 0.3, 0.4], pin.rpy.rpyToMatrix(np.pi / 2, 0, 0)), "pole"),
               SphereObstacle(0.05, UniformMotion([0.5, 0.6, 0.5], [0.0, -0.3, 0.0]), "ball")]
    reactive.set_shapes(tracked)
    sample = reactive._obstacles_at(0.4)
    assert np.allclose(sample.primitives.positions[0], [0.8, 0.0, 0.11]) and np.array_equal(sample.spheres.indices, [2])
    assert reactive.compiled_step() is not None, reactive.compiled_reason
    tau = reactive.compute(0.4, experiment.q0, experiment.v0)
    assert reactive.last_obstacle_poses.shape == (3, 7)
    data["obstacles"] = [{"name": "x", "radius": 0.05, "motion": {"type": "static", "position": [3, 3, 3]}}]
    other = build_experiment(parse(data, "t.yaml")).simulator.reactive
    other.obstacles = Scene(tracked)
    assert np.abs(other.compute(0.4, experiment.q0, experiment.v0) - tau).max() <= 1e-9 * (1 + np.abs(tau).max())
    reactive.set_shapes(None)
    assert len(reactive._obstacles_at(0.4).poses) == len(experiment.obstacles)


def test_the_own_loop_pages_live_shapes_run_as_written():
    import re
    from pathlib import Path

    import collidability as co
    from collidability.experiment.run import build_experiment

    page = (Path(__file__).resolve().parents[1] / "docs" / "own-loop.md").read_text()
    (block,) = [b for b in re.findall(r"```python\n(.*?)```", page, re.S) if "co.Box" in b]
    data, parse = _shelf_config()
    ctrl = build_experiment(parse(data, "t.yaml")).simulator.reactive
    exec(block, {"co": co, "ctrl": ctrl, "R_crate": pin.rpy.rpyToMatrix(0.0, 0.0, 0.3)})
    sample = ctrl._obstacles_at(1.0)
    assert sample.primitives.indices.tolist() == [0] and sample.spheres.indices.tolist() == [1]
    assert np.allclose(sample.primitives.positions[0], [0.6, -0.25, 0.2])


def _turning_head_config(engine="pinocchio"):
    """The wall scene with its crate an exact ellipsoid (a head's size), turning about the
    world's x and z as it slides over the arm."""
    data, parse = bundled_config_data("panda_wall", simulation__engine=engine)
    crate = data["obstacles"][2]
    crate["shape"] = {"type": "ellipsoid", "radii": [0.09, 0.07, 0.12]}
    crate["motion"] = {**crate["motion"], "angular_velocity": [1.0, 0.0, 0.5], "rpy": [np.pi / 2, 0.0, 0.0]}
    return data, parse


@pytest.mark.slow
def test_a_turning_ellipsoid_runs_compiled_as_in_python_and_the_filter_keeps_clear_of_it():
    """The wall scene with the crate a turning ellipsoid: the compiled loop logs what the per-step
    Python loop logs (1.5 s, every field); the law alone reads it (its collidability is not
    zero); with the filter every link keeps clear of it on both engines, within every limit."""
    from test_compiled_loop import _assert_same_log, _both

    from collidability.experiment.run import build_experiment

    data, parse = _turning_head_config()
    python, compiled = _both(build_experiment(parse(data, "t.yaml"), duration=1.5), 1.5)
    assert compiled.python_steps == 0 and compiled.safety_intervened.any()
    _assert_same_log(python, compiled, tol=1e-9)
    law = build_experiment(parse(data, "t.yaml"), duration=1.5, safety=False)
    log = law.simulator.run(law.q0, law.v0, 1.5)
    assert np.any(log.measure_values["collidability"][: log.steps] > 0)
    _filter_keeps_clear_on_both_engines(_turning_head_config)


@pytest.mark.slow
def test_as_a_person_walks_past_the_law_breaks_speed_limits_and_the_filter_keeps_them():
    """The bundled person scene (an ellipsoid torso and head, a capsule forearm, walking past):
    the paper's law alone keeps off the person, reading the ellipsoids, but only by breaking the
    URDF speed limits; with the filter every link keeps clear within every limit and the hand
    reaches its goal, compiled, and MuJoCo gives the same outcome."""
    from collidability.experiment.run import run_experiment

    data, parse = bundled_config_data("panda_person")
    law = run_experiment(parse(data, "t.yaml"), None, None, safety=False)
    assert not law.metrics["collided"] and law.metrics["speed_violation_steps"] > 0
    assert np.any(law.log.measure_values["collidability"] > 0)
    _filter_keeps_clear_on_both_engines(lambda engine: bundled_config_data("panda_person", simulation__engine=engine))


def _turning_wall_config(engine="pinocchio"):
    """The wall scene with its wall (a half-space) turning about the world's z through its
    origin at 0.05 rad/s, towards the arm: at the hand's reach it closes in by about 10 cm."""
    data, parse = bundled_config_data("panda_wall", simulation__engine=engine)
    wall = data["obstacles"][1]
    assert wall["name"] == "wall"
    wall.pop("pose")
    wall["motion"] = {"type": "uniform", "start": [0.0, -0.4, 0.0], "velocity": [0.0, 0.0, 0.0],
                      "angular_velocity": [0.0, 0.0, 0.05]}
    return data, parse


@pytest.mark.slow
def test_a_turning_wall_runs_compiled_as_in_python_and_the_filter_keeps_clear_of_it():
    """A turning half-space packs as a primitive: the compiled loop logs what the per-step Python
    loop logs (1.5 s, every field, no step in Python); with the filter every link keeps clear of
    the wall, the table and the crate on both engines, within every limit."""
    from test_compiled_loop import _assert_same_log, _both

    from collidability.experiment.run import build_experiment

    data, parse = _turning_wall_config()
    experiment = build_experiment(parse(data, "t.yaml"), duration=1.5)
    assert experiment.obstacles.block_counts == (0, 1, 2)  # the table stays a half-space; the wall turns
    python, compiled = _both(experiment, 1.5)
    assert compiled.python_steps == 0 and compiled.safety_intervened.any()
    _assert_same_log(python, compiled, tol=1e-9)
    _filter_keeps_clear_on_both_engines(_turning_wall_config)
    mujoco = pytest.importorskip("mujoco")
    from collidability.engines.mujoco_engine import MujocoEngine

    model = MujocoEngine(experiment.robot, experiment.obstacles, 1e-3).mj_model
    data_mj = mujoco.MjData(model)
    mujoco.mj_forward(model, data_mj)
    planes = [g for g in range(model.ngeom) if model.geom_type[g] == mujoco.mjtGeom.mjGEOM_PLANE]
    normals = sorted(data_mj.geom_xmat[g].reshape(3, 3)[:, 2].round(12).tolist() for g in planes)
    assert normals == [[0.0, 0.0, 1.0], [0.0, 1.0, 0.0]]  # MuJoCo's planes: the table's and the wall's, as at t = 0
