"""The proximity pass: known answers, coal's values, the medial-axis choices and the scene's order."""

import coal
import numpy as np
import pytest
from conftest import random_q

from collidability.errors import CollidabilityError
from collidability.geometry import Ellipsoid
from collidability.obstacles import ObstacleSample, Scene, SphereObstacle, StaticMotion
from collidability.proximity import LinkEllipsoids, ProximityPass, convex_collision_shapes, distance_request
from collidability.state import RobotState

I3 = np.eye(3)


def coal_link_shapes(robot, links, state, li, geometry):
    """Link ``li``'s coal shapes placed in the world, built independently of the pass: its fitted
    ellipsoid, or its URDF collision shapes (meshes as convex hulls)."""
    if geometry == "ellipsoid":
        return [(coal.Ellipsoid(*links.radii[li]), coal.Transform3s(links.rotations[li], links.centers[li]))]
    oMi = state.joint_placement(int(links.joint_ids[li]))
    return [(shape, coal.Transform3s((oMi * placement).rotation, (oMi * placement).translation))
            for shape, placement in convex_collision_shapes(robot, links.names[li])]


def _ball_links(robot, radius):
    """Every moving link wrapped in a ball of ``radius`` about its frame's origin."""
    names = [link.name for link in robot.moving_links]
    return LinkEllipsoids(robot, {n: Ellipsoid(np.zeros(3), I3, np.full(3, radius)) for n in names}, names)


def test_a_ball_link_and_a_sphere_give_the_known_distance_witnesses_and_normal(panda):
    """Ball of 0.1 m about the link origin, sphere of 0.05 m 0.4 m away along u: d = 0.25 m,
    link witness at 0.1 u, obstacle witness 0.05 m back from its centre, normal u; and the
    pair's points are d apart."""
    rng = np.random.default_rng(60)
    state = RobotState(panda).update(random_q(panda, rng), np.zeros(panda.nv))
    links = _ball_links(panda, 0.1)
    proximity = ProximityPass(panda, links)
    links.update(state)
    u = rng.normal(size=3)
    u /= np.linalg.norm(u)
    li = len(links) - 1
    centre = links.centers[li] + 0.4 * u
    obstacles = Scene([SphereObstacle(0.05, StaticMotion(centre))]).sample(0.0)
    result = proximity.compute(state, obstacles)
    assert result.distance[li, 0] == pytest.approx(0.25, abs=1e-12)
    assert np.allclose(result.witness_link[li, 0], links.centers[li] + 0.1 * u, atol=1e-12)
    assert np.allclose(result.witness_obstacle[li, 0], centre - 0.05 * u, atol=1e-12)
    assert np.allclose(result.normal[li, 0], u, atol=1e-12)
    gaps = np.linalg.norm(result.witness_obstacle - result.witness_link, axis=-1)
    separated = result.distance > 0
    assert np.allclose(gaps[separated], result.distance[separated], atol=1e-10)
    assert result.exact.all()


@pytest.mark.parametrize("geometry", ["ellipsoid", "collision"])
def test_the_pass_equals_coal_on_every_pair(geometry, panda, panda_ellipsoids):
    """Random Panda poses and spheres near the arm, inside and out: every pair's distance and
    normal as coal gives them (the fitted ellipsoids, or the URDF's collision shapes)."""
    rng = np.random.default_rng(61)
    links = LinkEllipsoids(panda, panda_ellipsoids)
    proximity = ProximityPass(panda, links, geometry)
    request, result = distance_request(), coal.DistanceResult()
    for _ in range(4):
        state = RobotState(panda).update(random_q(panda, rng), np.zeros(panda.nv))
        positions = state.ee_position + rng.normal(size=(5, 3)) * 0.3
        radii = rng.uniform(0.02, 0.12, 5)
        out = proximity.compute(state, ObstacleSample.spheres_only(positions, np.zeros((5, 3)), radii))
        for li in range(len(links)):
            placed = coal_link_shapes(panda, links, state, li, geometry)
            for k in range(5):
                best, normal = np.inf, None
                for shape, tf in placed:
                    result.clear()
                    d = coal.distance(shape, tf, coal.Sphere(radii[k]), coal.Transform3s(I3, positions[k]), request,
                                      result)
                    if d < best:
                        best, normal = d, np.array(result.normal)
                assert out.distance[li, k] == pytest.approx(best, abs=2e-6)
                if abs(best) > 1e-3:
                    assert np.allclose(out.normal[li, k], normal, atol=1e-4)


def test_a_centre_on_the_medial_axis_goes_to_coal_or_is_pushed_out(panda, panda_ellipsoids):
    """A sphere centred on a link's ellipsoid centre: the exact solver leaves it; ``coal`` gives
    coal's depth, ``push_out`` the smallest semi-axis plus the radius."""
    rng = np.random.default_rng(62)
    state = RobotState(panda).update(random_q(panda, rng), np.zeros(panda.nv))
    links = LinkEllipsoids(panda, panda_ellipsoids)
    links.update(state)
    li = 3
    obstacles = ObstacleSample.spheres_only(links.centers[li:li + 1].copy(), np.zeros((1, 3)), np.array([0.02]))
    by_coal = ProximityPass(panda, links).compute(state, obstacles, update_links=False)
    assert not by_coal.exact[li, 0]
    tf = coal.Transform3s(links.rotations[li], links.centers[li])
    expected = coal.distance(coal.Ellipsoid(*links.radii[li]), tf, coal.Sphere(0.02),
                             coal.Transform3s(I3, links.centers[li]), distance_request(1e-6), coal.DistanceResult())
    assert by_coal.distance[li, 0] == pytest.approx(expected, abs=1e-5)
    pushed = ProximityPass(panda, links, medial_axis="push_out").compute(state, obstacles, update_links=False)
    assert pushed.distance[li, 0] == pytest.approx(-(links.radii[li].min() + 0.02), abs=1e-15)
    with pytest.raises(CollidabilityError, match="unknown medial_axis 'nearest'"):
        ProximityPass(panda, links, medial_axis="nearest")  # type: ignore[arg-type]


def test_the_pass_follows_the_scene_order_and_a_changing_count(panda, panda_ellipsoids):
    """Obstacle columns are the scene's obstacles in order; a sample of another count reallocates."""
    rng = np.random.default_rng(63)
    state = RobotState(panda).update(random_q(panda, rng), np.zeros(panda.nv))
    proximity = ProximityPass(panda, LinkEllipsoids(panda, panda_ellipsoids))
    positions = state.ee_position + rng.normal(size=(3, 3)) * 0.3
    radii = np.array([0.05, 0.08, 0.03])
    whole = proximity.compute(state, ObstacleSample.spheres_only(positions, np.zeros((3, 3)), radii)).distance.copy()
    for k in range(3):
        one = proximity.compute(state, ObstacleSample.spheres_only(positions[k:k + 1], np.zeros((1, 3)), radii[k:k + 1]))
        assert np.array_equal(one.distance[:, 0], whole[:, k])
