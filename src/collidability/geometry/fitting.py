"""One bounding ellipsoid per link, fitted to the link's collision geometry.

Default: the minimum-volume enclosing ellipsoid (MVEE) of the link's collision points, by
Khachiyan's algorithm, then scaled so that every point is inside. The paper's spheroid
(Eq. 6: ``r_a`` along the link axis, ``r_b`` radial) is :func:`spheroid_ellipsoid`.

Collision points per geometry, in the link frame:

- meshes and convex shapes: the vertices of their convex hull (the MVEE of a set is the MVEE
  of its hull, so this is exact);
- boxes: the 8 corners (exact);
- cylinders: two circles of ``CIRCLE_POINTS`` points on circumscribed polygons (radius
  ``r / cos(pi / n)``), so the hull of the points contains the cylinder exactly;
- spheres, capsules, ellipsoids: points of a polyhedron circumscribed about the sphere
  (its vertices scaled by 1 / its inradius), so containment is exact. The volume excess this
  sampling costs is below ``(1 / cos(pi / n))^2 - 1`` (0.5 % at n = 64); a test bounds it.
  A link whose only geometry is one sphere gets that sphere, exactly.
"""

from __future__ import annotations

from functools import lru_cache
from pathlib import Path
from typing import TYPE_CHECKING

import coal
import numpy as np
import numpy.typing as npt
import pinocchio as pin
import yaml

from ..errors import CollidabilityError
from .ellipsoid import Ellipsoid

if TYPE_CHECKING:
    from ..robot import Robot

CIRCLE_POINTS = 64
SPHERE_POINTS = 400
DEFAULT_TOLERANCE = 1e-3
# Degenerate (flat or linear) point sets are padded to this thickness [m].
MIN_THICKNESS = 1e-4


@lru_cache(maxsize=1)
def circumscribed_sphere_points() -> np.ndarray:
    """(SPHERE_POINTS, 3) vertices of a polyhedron whose hull contains the unit sphere."""
    from scipy.spatial import ConvexHull  # scipy loads only when a fit runs
    n = SPHERE_POINTS
    i = np.arange(n) + 0.5
    polar = np.arccos(1.0 - 2.0 * i / n)
    azimuth = np.pi * (1.0 + 5.0**0.5) * i
    pts = np.stack([np.cos(azimuth) * np.sin(polar), np.sin(azimuth) * np.sin(polar), np.cos(polar)], axis=1)
    hull = ConvexHull(pts)
    inradius = float(np.min(-hull.equations[:, 3]))  # facet planes n.x + d = 0 with unit n
    return pts / inradius


def _circle_points(radius: float, z: float) -> np.ndarray:
    angle = 2.0 * np.pi * np.arange(CIRCLE_POINTS) / CIRCLE_POINTS
    r = radius / np.cos(np.pi / CIRCLE_POINTS)
    return np.stack([r * np.cos(angle), r * np.sin(angle), np.full(CIRCLE_POINTS, z)], axis=1)


def hull_vertices(points: np.ndarray) -> np.ndarray:
    """The vertices of the convex hull of (P, 3) points; all points if the hull is degenerate."""
    from scipy.spatial import ConvexHull, QhullError
    if len(points) <= 4:
        return points
    try:
        return points[ConvexHull(points).vertices]
    except QhullError:
        return points


def shape_points(geometry: coal.CollisionGeometry) -> np.ndarray:
    """(P, 3) points, in the geometry's own frame, whose convex hull contains ``geometry``."""
    if isinstance(geometry, coal.Box):
        h = np.asarray(geometry.halfSide)
        corners = np.array([[sx, sy, sz] for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)], dtype=float)
        return corners * h
    if isinstance(geometry, coal.Cylinder):
        return np.vstack([_circle_points(geometry.radius, -geometry.halfLength),
                          _circle_points(geometry.radius, geometry.halfLength)])
    if isinstance(geometry, coal.Sphere):
        return circumscribed_sphere_points() * geometry.radius
    if isinstance(geometry, coal.Capsule):
        ball = circumscribed_sphere_points() * geometry.radius
        offset = np.array([0.0, 0.0, geometry.halfLength])
        return np.vstack([ball - offset, ball + offset])
    if isinstance(geometry, coal.Ellipsoid):
        return circumscribed_sphere_points() * np.asarray(geometry.radii)
    if isinstance(geometry, coal.BVHModelBase):
        return hull_vertices(np.asarray(geometry.vertices(), dtype=float))
    if isinstance(geometry, coal.ConvexBase):
        return hull_vertices(np.asarray(geometry.points(), dtype=float))
    raise CollidabilityError(
        f"cannot bound collision geometry of type {type(geometry).__name__}; supported: Box, Cylinder, "
        "Sphere, Capsule, Ellipsoid, meshes (BVHModel) and Convex"
    )


def link_collision_points(robot, link: str) -> np.ndarray:
    """(P, 3) points in the link frame whose hull contains all the link's collision geometry."""
    info = robot.link(link)
    link_from_joint = info.joint_from_link.inverse()
    chunks = []
    for gid in info.geometry_ids:
        geom = robot.collision_model.geometryObjects[gid]
        pts = shape_points(geom.geometry)
        link_from_geom = link_from_joint * geom.placement
        chunks.append(pts @ link_from_geom.rotation.T + link_from_geom.translation)
    return hull_vertices(np.vstack(chunks))


def _pad_degenerate(points: np.ndarray) -> np.ndarray:
    centred = points - points.mean(axis=0)
    _, sv, vt = np.linalg.svd(centred, full_matrices=True)
    sv = np.concatenate([sv, np.zeros(3 - len(sv))])
    thin = [vt[i] for i in range(3) if sv[i] < MIN_THICKNESS]
    if not thin:
        return points
    extra = [points + s * MIN_THICKNESS * d for d in thin for s in (-1.0, 1.0)]
    return np.vstack([points, *extra])


def minimum_volume_ellipsoid(points: npt.ArrayLike, tol: float = DEFAULT_TOLERANCE,
                             max_iterations: int = 200_000) -> Ellipsoid:
    """The minimum-volume ellipsoid enclosing (P, 3) points, by Khachiyan's algorithm.

    Iterates until ``max_i M_i <= (1 + tol) (d + 1)`` (the standard optimality gap), which puts
    the result within a factor ``(1 + tol)^(d/2)``-ish of the optimal volume, then scales it so
    that the farthest point lies exactly on the boundary: every point is inside.
    """
    pts = np.asarray(points, dtype=float).reshape(-1, 3)
    if len(pts) == 0:
        raise CollidabilityError("cannot fit an ellipsoid to no points")
    pts = _pad_degenerate(hull_vertices(pts))
    n, d = pts.shape
    lifted = np.hstack([pts, np.ones((n, 1))])  # (n, d + 1)
    u = np.full(n, 1.0 / n)
    for _ in range(max_iterations):
        X = lifted.T @ (lifted * u[:, None])
        M = np.einsum("ij,ij->i", lifted @ np.linalg.inv(X), lifted)
        j = int(np.argmax(M))
        if M[j] <= (1.0 + tol) * (d + 1):
            break
        step = (M[j] - d - 1.0) / ((d + 1.0) * (M[j] - 1.0))
        u *= 1.0 - step
        u[j] += step
    center = u @ pts
    cov = (pts * u[:, None]).T @ pts - np.outer(center, center)
    A = np.linalg.inv(cov) / d
    level = np.einsum("ij,jk,ik->i", pts - center, A, pts - center)
    A /= level.max()
    eigval, eigvec = np.linalg.eigh(A)
    order = np.argsort(eigval)  # longest axis first
    rotation = eigvec[:, order]
    if np.linalg.det(rotation) < 0:
        rotation[:, 2] *= -1.0
    return Ellipsoid(center, rotation, 1.0 / np.sqrt(eigval[order]))


def spheroid_ellipsoid(points: npt.ArrayLike, axis: npt.ArrayLike | None = None,
                       center: npt.ArrayLike | None = None) -> Ellipsoid:
    """The paper's spheroid (Eq. 6): radii ``(r_a, r_b, r_b)``, ``r_a`` along ``axis``.

    ``axis`` defaults to the longest axis of the MVEE and ``center`` to its centre. ``r_a`` is
    chosen to minimise the volume ``r_a r_b^2`` with ``r_b`` the smallest radial semi-axis that
    keeps every point inside; every point is inside.
    """
    from scipy.optimize import minimize_scalar
    pts = np.asarray(points, dtype=float).reshape(-1, 3)
    mvee = minimum_volume_ellipsoid(pts)
    u = mvee.rotation[:, 0] if axis is None else np.asarray(axis, dtype=float)
    u = u / np.linalg.norm(u)
    c = mvee.center if center is None else np.asarray(center, dtype=float)
    rel = pts - c
    a = rel @ u
    b = np.linalg.norm(rel - np.outer(a, u), axis=1)
    a_max = max(float(np.max(np.abs(a))), MIN_THICKNESS)
    b = np.maximum(b, MIN_THICKNESS)

    def radial(r_a: float) -> float:
        return float(np.max(b / np.sqrt(1.0 - (a / r_a) ** 2)))

    res = minimize_scalar(lambda r: r * radial(r) ** 2, bounds=(a_max * (1 + 1e-9), 20 * (a_max + b.max())),
                          method="bounded", options={"xatol": 1e-10 * a_max})
    r_a = float(res.x)
    r_b = radial(r_a) * (1 + 1e-12)
    helper = np.eye(3)[int(np.argmin(np.abs(u)))]
    e2 = np.cross(u, helper)
    e2 /= np.linalg.norm(e2)
    rotation = np.stack([u, e2, np.cross(u, e2)], axis=1)
    return Ellipsoid(c, rotation, np.array([r_a, r_b, r_b]))


def fit_link_ellipsoids(robot: Robot, method: str = "mvee", links: list[str] | None = None,
                        tol: float = DEFAULT_TOLERANCE) -> dict[str, Ellipsoid]:
    """One ellipsoid per link, in the link frame, keyed by link name.

    Args:
        robot: A :class:`collidability.robot.Robot`.
        method: ``"mvee"`` (minimum-volume) or ``"spheroid"`` (the paper's Eq. 6).
        links: Links to fit; all links with collision geometry by default.
        tol: Khachiyan tolerance.
    """
    if method not in ("mvee", "spheroid"):
        raise CollidabilityError(f"unknown ellipsoid fit method {method!r}; valid choices: 'mvee', 'spheroid'")
    names = robot.link_names if links is None else list(links)
    fitted: dict[str, Ellipsoid] = {}
    for name in names:
        info = robot.link(name)
        geoms = [robot.collision_model.geometryObjects[g] for g in info.geometry_ids]
        if method == "mvee" and len(geoms) == 1 and isinstance(geoms[0].geometry, coal.Sphere):
            link_from_geom = info.joint_from_link.inverse() * geoms[0].placement
            fitted[name] = Ellipsoid.sphere(link_from_geom.translation, geoms[0].geometry.radius)
            continue
        points = link_collision_points(robot, name)
        fitted[name] = minimum_volume_ellipsoid(points, tol) if method == "mvee" else spheroid_ellipsoid(points)
    return fitted


def save_ellipsoids(path: str | Path, ellipsoids: dict[str, Ellipsoid], robot_name: str | None = None) -> None:
    """Write ellipsoids (link frame) to YAML: ``{robot: ..., frame: link, links: {name: {...}}}``."""
    doc = {"robot": robot_name, "frame": "link", "links": {k: e.to_dict() for k, e in ellipsoids.items()}}
    Path(path).write_text(yaml.safe_dump(doc, sort_keys=False))


def ellipsoid_from_dict(entry: dict, where: str) -> Ellipsoid:
    """An ellipsoid from ``{center, rotation (3x3) or rpy, radii}``; errors name ``where``."""
    if not isinstance(entry, dict):
        raise CollidabilityError(f"{where}: expected a mapping with center, radii and rotation or rpy")
    unknown = set(entry) - {"center", "rotation", "rpy", "radii"}
    if unknown:
        raise CollidabilityError(f"{where}: unknown keys {sorted(unknown)}; valid keys: center, radii, rotation, rpy")
    try:
        center = np.asarray(entry.get("center", [0, 0, 0]), dtype=float).reshape(3)
        radii = np.asarray(entry["radii"], dtype=float).reshape(3)
        if "rpy" in entry:
            rotation = pin.rpy.rpyToMatrix(*np.asarray(entry["rpy"], dtype=float).reshape(3))
        else:
            rotation = np.asarray(entry.get("rotation", np.eye(3)), dtype=float).reshape(3, 3)
        return Ellipsoid(center, rotation, radii)
    except KeyError as exc:
        raise CollidabilityError(f"{where}: missing key {exc.args[0]!r}") from exc
    except (ValueError, TypeError, CollidabilityError) as exc:
        raise CollidabilityError(f"{where}: {exc}") from exc


def load_ellipsoids(path: str | Path, robot=None) -> dict[str, Ellipsoid]:
    """Read ellipsoids written by :func:`save_ellipsoids`; checks them against ``robot``.

    With a ``robot``, a file whose ``robot:`` key names another model is refused, and so is a
    link that is not one of the robot's links with collision geometry. Every error names the
    file and the key.
    """
    path = Path(path)
    if not path.is_file():
        raise CollidabilityError(f"ellipsoid file not found: {path}")
    try:
        doc = yaml.safe_load(path.read_text())
    except yaml.YAMLError as exc:
        raise CollidabilityError(f"{path}: not valid YAML ({str(exc).splitlines()[0]}); expected a mapping "
                                 "with keys robot, frame and links, as written by 'collidability fit'") from exc
    if doc is None:
        doc = {}
    if not isinstance(doc, dict):
        raise CollidabilityError(f"{path}: the top level is a {type(doc).__name__}; expected a mapping with keys "
                                 "robot, frame and links, as written by 'collidability fit'")
    unknown = set(doc) - {"robot", "frame", "links"}
    if unknown:
        raise CollidabilityError(f"{path}: unknown keys {sorted(unknown)}; valid keys: robot, frame, links")
    frame = doc.get("frame", "link")
    if frame != "link":
        raise CollidabilityError(f"{path}: frame: {frame!r}; the only valid frame is 'link' (each ellipsoid in "
                                 "its link's joint frame)")
    links = doc.get("links")
    if not isinstance(links, dict):
        raise CollidabilityError(f"{path}: expected a 'links' mapping of link name to ellipsoid")
    if robot is not None:
        written_for = doc.get("robot")
        if written_for is not None and str(written_for) not in (robot.name, robot.model.name):
            raise CollidabilityError(f"{path}: robot: {written_for!r}, but the loaded robot is {robot.name!r}; "
                                     f"fit ellipsoids for it with 'collidability fit', or remove the robot key "
                                     "if the file does fit this model")
    out = {name: ellipsoid_from_dict(entry, f"{path}: links.{name}") for name, entry in links.items()}
    if robot is not None:
        for name in out:
            if name not in robot.link_names:
                raise CollidabilityError(f"{path}: links.{name}: not a link with collision geometry of "
                                         f"{robot.name!r}; valid links: {', '.join(robot.link_names)}")
    return out
