"""Ellipsoid fitting: containment, near-minimal volume, known answers, YAML."""

import coal
import numpy as np
import pytest

from collidability.errors import CollidabilityError
from collidability.geometry import (
    fit_link_ellipsoids,
    link_collision_points,
    load_ellipsoids,
    minimum_volume_ellipsoid,
    save_ellipsoids,
    spheroid_ellipsoid,
)
from collidability.geometry.fitting import CIRCLE_POINTS, shape_points
from collidability.robot import Robot

ARMS = ["panda", "ur5", "kinova", "xarm7", "z1", "talos_left_arm"]


def tight_mvee_volume(points: np.ndarray, tol: float = 1e-4) -> float:
    """The test's own MVEE (Khachiyan with Todd-Yildirim away steps), to a tight tolerance.

    The volume is the dual ellipsoid's, before it is scaled to hold every point: it grows to
    the optimum from below as the iteration goes on, so a looser ``tol`` only makes the bound
    ``fitted <= 1.05 x this`` stricter. At 1e-4 it is within 1.2e-4 of the 1e-6 value on the
    Kinova's links, and 40 to 70 times faster."""
    from scipy.spatial import ConvexHull

    pts = points[ConvexHull(points).vertices]
    n, d = pts.shape
    Q = np.vstack([pts.T, np.ones(n)])
    u = np.ones(n) / n
    for _ in range(200_000):
        X = (Q * u) @ Q.T
        M = np.einsum("ij,ji->i", Q.T @ np.linalg.inv(X), Q)
        j = int(np.argmax(M))
        active = np.flatnonzero(u > 0)
        i = int(active[np.argmin(M[active])])
        up, down = M[j] / (d + 1) - 1, 1 - M[i] / (d + 1)
        if max(up, down) <= tol:
            break
        if up >= down:
            step = (M[j] - d - 1) / ((d + 1) * (M[j] - 1))
            u = (1 - step) * u
            u[j] += step
        else:
            step = min((d + 1 - M[i]) / ((d + 1) * (M[i] - 1)), u[i] / (1 - u[i]))
            u = (1 + step) * u
            u[i] -= step
            u[u < 0] = 0.0
    c = pts.T @ u
    A = np.linalg.inv((pts.T * u) @ pts - np.outer(c, c)) / d
    return 4 / 3 * np.pi / np.sqrt(np.linalg.det(A))


def mesh_vertices_in_link_frame(robot, link):
    info = robot.link(link)
    link_from_joint = info.joint_from_link.inverse()
    chunks = []
    for gid in info.geometry_ids:
        geom = robot.collision_model.geometryObjects[gid]
        if isinstance(geom.geometry, coal.BVHModelBase):
            M = link_from_joint * geom.placement
            chunks.append(np.asarray(geom.geometry.vertices()) @ M.rotation.T + M.translation)
    return np.vstack(chunks) if chunks else None


@pytest.mark.parametrize("name", ARMS)
def test_every_collision_vertex_is_inside_and_volume_is_near_minimal(name):
    robot = Robot.load(name)
    fitted = fit_link_ellipsoids(robot)
    checked = 0
    for link in robot.link_names:
        ell = fitted[link]
        verts = mesh_vertices_in_link_frame(robot, link)
        if verts is not None:
            assert np.all(ell.level(verts) <= 1 + 1e-9), link
            checked += 1
        points = link_collision_points(robot, link)
        assert np.all(ell.level(points) <= 1 + 1e-9), link
        if len(points) > 4 and np.linalg.matrix_rank(points - points.mean(0), tol=1e-4) == 3:
            assert ell.volume <= 1.05 * tight_mvee_volume(points), link
    assert checked > 0 or name == "z1"


def test_box_known_answer():
    half = np.array([0.3, 0.2, 0.1])
    corners = np.array([[sx, sy, sz] for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)]) * half
    ell = minimum_volume_ellipsoid(corners, tol=1e-7)
    assert np.allclose(np.sort(ell.radii), np.sort(np.sqrt(3) * half), rtol=1e-5)
    assert np.allclose(ell.center, 0, atol=1e-9)


def test_sphere_link_gets_the_sphere(tmp_path):
    urdf = tmp_path / "ball.urdf"
    urdf.write_text("""<robot name="ball"><link name="base"/>
      <joint name="j1" type="revolute"><parent link="base"/><child link="l1"/><axis xyz="0 0 1"/>
      <limit lower="-1" upper="1" effort="1" velocity="1"/></joint>
      <link name="l1"><collision><origin xyz="0.1 0.2 0.3"/><geometry><sphere radius="0.25"/></geometry></collision></link>
    </robot>""")
    robot = Robot.load(urdf, end_effector="l1")
    ell = fit_link_ellipsoids(robot)["l1"]
    assert np.allclose(ell.radii, 0.25)
    assert np.allclose(ell.center, [0.1, 0.2, 0.3])


def test_cylinder_sampling_contains_the_cylinder_with_bounded_excess():
    cyl = coal.Cylinder(0.1, 0.8)
    ell = minimum_volume_ellipsoid(shape_points(cyl), tol=1e-7)
    rng = np.random.default_rng(0)
    angle = rng.uniform(0, 2 * np.pi, 5000)
    z = rng.uniform(-0.4, 0.4, 5000)
    rim = np.stack([0.1 * np.cos(angle), 0.1 * np.sin(angle), z], axis=1)
    assert np.all(ell.level(rim) <= 1 + 1e-9)
    # The exact MVEE of a cylinder (radius r, half-length h): radii (sqrt(3/2) r, sqrt(3/2) r, sqrt(3) h).
    exact = 4 / 3 * np.pi * 1.5 * 0.1**2 * np.sqrt(3) * 0.4
    excess = (1 / np.cos(np.pi / CIRCLE_POINTS)) ** 2
    assert exact <= ell.volume <= exact * excess * (1 + 1e-3)


def test_spheroid_mode_contains_and_is_a_spheroid(panda):
    points = link_collision_points(panda, "panda_link3")
    ell = spheroid_ellipsoid(points)
    assert ell.radii[1] == pytest.approx(ell.radii[2])
    assert np.all(ell.level(points) <= 1 + 1e-9)
    assert ell.volume >= minimum_volume_ellipsoid(points).volume * 0.999


def test_yaml_round_trip_and_errors(tmp_path, paper_arm):
    fitted = fit_link_ellipsoids(paper_arm, method="spheroid")
    path = tmp_path / "ell.yaml"
    save_ellipsoids(path, fitted, paper_arm.name)
    loaded = load_ellipsoids(path, paper_arm)
    for name in fitted:
        assert np.allclose(loaded[name].radii, fitted[name].radii)
        assert np.allclose(loaded[name].rotation, fitted[name].rotation)
    path.write_text("links:\n  link1: {radii: [1, -1, 1]}\n")
    with pytest.raises(CollidabilityError, match="links.link1"):
        load_ellipsoids(path)
    path.write_text("links:\n  nope: {radii: [1, 1, 1]}\n")
    with pytest.raises(CollidabilityError, match="nope"):
        load_ellipsoids(path, paper_arm)


def test_paper_spheroid_of_a_cylinder_link(paper_arm):
    ell = fit_link_ellipsoids(paper_arm, method="spheroid")["link2"]
    axis = ell.rotation[:, 0]
    assert abs(abs(axis[2]) - 1) < 1e-6  # along the link
    assert ell.radii[0] > 0.5 and ell.radii[1] > 0.05
