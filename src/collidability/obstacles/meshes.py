"""Mesh obstacles: a convex mesh (its hull, from vertices or an STL/OBJ/PLY file), and a
non-convex mesh split into convex pieces once and cached on disk.

A :class:`ConvexMesh` is the convex hull of its points (scipy's qhull), in its frame. It packs
into the primitive block as one flat row (:mod:`collidability.geometry._hull_kernel` has the
layout): its corners, its faces as planes (coplanar triangles merged into one face) and its
edges. The compiled pair solve reads its faces, edges and corners as the box's features.

A non-convex mesh is split by CoACD (:func:`convex_pieces`): collision-aware approximate convex
decomposition (Wei et al., SIGGRAPH 2022), which obj2mjcf, the MuJoCo asset converter, moved to
from V-HACD. Its concavity bound ``threshold`` is the largest distance of the mesh's surface from its
pieces' hulls, relative to the mesh's bounding-box diagonal: the pieces cover the mesh, so the
distances to them are at most that much smaller than to the mesh. The pieces are cached under
:func:`cache_directory`, keyed by the mesh's vertices and faces and the settings, so a scene
loads its pieces after the first time in milliseconds.
"""

from __future__ import annotations

import hashlib
import os
import sys
import tempfile
import time
import warnings
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, ClassVar

import numpy as np

from ..errors import CollidabilityError
from ..geometry._hull_kernel import HULL_HEADER
from ..geometry._primitive_kernel import POLYTOPE
from .shapes import Shape

MANY_CORNERS = 256  # a hull with more corners warns: its pair solve slows (CoACD's default cap a piece)
MERGE_TOLERANCE = 1e-9  # [relative to the scale]: triangles whose planes agree this closely are one face
MESH_SUFFIXES = (".stl", ".obj", ".ply", ".off", ".glb", ".gltf", ".dae")
DECOMPOSITION_THRESHOLD = 0.05  # CoACD's default concavity bound (relative to the bounding-box diagonal)
_DECOMPOSITION_VERSION = 1  # bump when the cached pieces' form changes


@dataclass(frozen=True, eq=False)
class ConvexMesh(Shape):
    """The convex hull of ``vertices`` (N, 3) [m], in the obstacle frame (the frame's origin
    need not be inside it).

    Attributes:
        vertices: (V, 3) the hull's corners, float (the points inside the hull are dropped).
        planes: (F, 4) its faces ``(m, b)``: the solid is ``m . x <= b`` for every face, ``m`` the
            outward unit normal; coplanar triangles make one face.
        edges: (E, 2) the corner pairs of the edges between two faces.
        triangles: (T, 3) the hull's triangles, outward by the right-hand rule (for drawing,
            coal and MuJoCo).
    """

    kind: ClassVar[str] = "primitive"
    primitive_kind: ClassVar[int | None] = POLYTOPE
    vertices: np.ndarray
    planes: np.ndarray = field(init=False)
    edges: np.ndarray = field(init=False)
    triangles: np.ndarray = field(init=False)

    def __post_init__(self) -> None:
        from scipy.spatial import ConvexHull, QhullError

        points = np.asarray(self.vertices, dtype=float)
        if points.ndim != 2 or points.shape[1] != 3 or len(points) < 4 or not np.all(np.isfinite(points)):
            raise CollidabilityError(f"ConvexMesh: vertices must be an (N, 3) array of N >= 4 finite points [m], "
                                     f"got shape {points.shape}")
        try:
            hull = ConvexHull(points)
        except QhullError as exc:
            raise CollidabilityError(f"ConvexMesh: the {len(points)} points span no volume (all on one plane or "
                                     f"line?); qhull says: {str(exc).splitlines()[0]}") from exc
        corners = np.asarray(hull.vertices)
        renumber = np.full(len(points), -1)
        renumber[corners] = np.arange(len(corners))
        vertices = points[corners]
        scale = float(np.max(np.linalg.norm(vertices, axis=1)))
        equations = hull.equations  # (T, 4): m . x + e = 0 on the plane, m outward
        faces: list[int] = []  # each triangle's face
        planes: list[np.ndarray] = []
        for eq in equations:
            for f, plane in enumerate(planes):
                if (np.max(np.abs(plane[:3] - eq[:3])) <= MERGE_TOLERANCE
                        and abs(plane[3] + eq[3]) <= MERGE_TOLERANCE * (1.0 + scale)):
                    faces.append(f)
                    break
            else:
                faces.append(len(planes))
                planes.append(np.array([*eq[:3], -eq[3]]))
        simplices = renumber[hull.simplices]
        triangles = simplices.copy()
        for t, (a, b, c) in enumerate(triangles):  # outward by the right-hand rule
            if np.dot(np.cross(vertices[b] - vertices[a], vertices[c] - vertices[a]), equations[t, :3]) < 0:
                triangles[t] = (a, c, b)
        edges = set()
        for t, neighbours in enumerate(hull.neighbors):
            for slot, u in enumerate(neighbours):  # the edge opposite vertex ``slot`` is shared with ``u``
                if faces[t] != faces[u]:
                    pair = tuple(sorted(int(x) for x in np.delete(simplices[t], slot)))
                    edges.add(pair)
        if len(vertices) > MANY_CORNERS:
            warnings.warn(f"ConvexMesh: its hull has {len(vertices)} corners; a link pair's solve scans them all "
                          f"(about 10 us at 162 corners, 200 us at 2 562: benchmarks/bench_shapes.py): a coarser "
                          f"mesh, or type: mesh (CoACD keeps {MANY_CORNERS} corners a piece), is faster",
                          stacklevel=2)
        object.__setattr__(self, "vertices", vertices)
        object.__setattr__(self, "planes", np.array(planes).reshape(-1, 4))
        object.__setattr__(self, "edges", np.array(sorted(edges), dtype=np.int64).reshape(-1, 2))
        object.__setattr__(self, "triangles", np.ascontiguousarray(triangles, dtype=np.int64))
        for array in (self.vertices, self.planes, self.edges, self.triangles):
            array.flags.writeable = False

    @classmethod
    def from_file(cls, path: str | os.PathLike, scale: float | Sequence[float] = 1.0) -> ConvexMesh:
        """The hull of a mesh file's vertices (:func:`load_mesh`), times ``scale``."""
        vertices, _ = load_mesh(path, scale)
        return cls(vertices)

    @property
    def bounding_radius(self) -> float:
        """The largest corner norm [m]: the hull lies in that sphere about the frame's origin."""
        return float(np.max(np.linalg.norm(self.vertices, axis=1)))

    @property
    def packed_length(self) -> int:
        """The length of :meth:`packed`."""
        return HULL_HEADER + 3 * len(self.vertices) + 4 * len(self.planes) + 2 * len(self.edges)

    def packed(self) -> np.ndarray:
        """The flat row the compiled kernels read (:mod:`collidability.geometry._hull_kernel`)."""
        return np.concatenate([[len(self.vertices), len(self.planes), len(self.edges), self.bounding_radius],
                               self.vertices.ravel(), self.planes.ravel(), self.edges.ravel().astype(float)])

    def packed_size(self) -> np.ndarray:
        return self.packed()

    def geometry(self) -> tuple[str, dict[str, Any]]:
        return "mesh", {"vertices": self.vertices, "triangles": self.triangles}

    @classmethod
    def from_packed(cls, row: np.ndarray) -> ConvexMesh:
        """The mesh of a packed row (its corners: the hull is the same)."""
        n_vertices = int(row[0])
        return cls(np.asarray(row[HULL_HEADER:HULL_HEADER + 3 * n_vertices]).reshape(-1, 3))

    def coal_shape(self):
        """The hull as coal's ``Convex`` (its corners and triangles)."""
        import coal

        points = coal.StdVec_Vec3s()
        points.extend(list(self.vertices))
        triangles = coal.StdVec_Triangle()
        triangles.extend([coal.Triangle(int(a), int(b), int(c)) for a, b, c in self.triangles])
        return coal.Convex(points, triangles)

    def __repr__(self) -> str:
        return f"ConvexMesh({len(self.vertices)} corners, {len(self.planes)} faces)"


ROUND_SIDES = 32  # a cylinder's or cone's polygon: it reaches 1 / cos(pi / 32) - 1 < 0.5 % of the radius out


def _ring(radius: float, sides: int, z: float) -> np.ndarray:
    """The corners of the ``sides``-gon that circumscribes the circle of ``radius`` at height ``z``."""
    angles = 2.0 * np.pi * (np.arange(sides) + 0.5) / sides
    outer = radius / np.cos(np.pi / sides)
    return np.column_stack([outer * np.cos(angles), outer * np.sin(angles), np.full(sides, z)])


def cylinder_prism(radius: float, length: float, sides: int = ROUND_SIDES) -> ConvexMesh:
    """A cylinder of ``radius`` and ``length`` [m] on the frame's z axis, centred on the origin,
    as the prism of the ``sides``-gon around its circle: the prism holds the cylinder and reaches
    at most ``radius (1 / cos(pi / sides) - 1)`` beyond it (0.48 % of the radius for 32 sides), so
    its distances are that much smaller at most (coal's ``Cylinder`` is the exact shape)."""
    _check_round(radius, length, sides, "cylinder")
    return ConvexMesh(np.concatenate([_ring(radius, sides, -0.5 * length), _ring(radius, sides, 0.5 * length)]))


def cone_pyramid(radius: float, length: float, sides: int = ROUND_SIDES) -> ConvexMesh:
    """A cone of base ``radius`` and height ``length`` [m] along the frame's z, centred on the
    origin (its base at ``z = -length / 2``, its apex at ``+length / 2``, as MoveIt's), as the
    pyramid on the ``sides``-gon around its base: it holds the cone and reaches at most
    ``radius (1 / cos(pi / sides) - 1)`` beyond it."""
    _check_round(radius, length, sides, "cone")
    return ConvexMesh(np.concatenate([_ring(radius, sides, -0.5 * length), [[0.0, 0.0, 0.5 * length]]]))


def ellipsoid_polytope(radii, subdivisions: int = 2) -> ConvexMesh:
    """An ellipsoid of semi-axes ``radii`` (3,) [m] along its frame's axes, centred on the origin,
    as a polytope that holds it: the geodesic sphere of ``subdivisions`` (1 to 3: 42, 162 or 642
    corners), pushed out until every face clears the unit sphere, then stretched by ``radii``
    (a linear map keeps the sphere inside). It reaches at most ``max(radii) (1 / rho - 1)``
    beyond the ellipsoid, ``rho`` the faces' least distance from the centre: 7.0 %, 1.8 % and
    0.45 % of the largest semi-axis (:data:`ELLIPSOID_REACH`)."""
    import trimesh

    axes = np.asarray(radii, dtype=float).reshape(-1)
    if axes.shape != (3,) or not (np.all(np.isfinite(axes)) and np.all(axes > 0)):
        raise CollidabilityError(f"an ellipsoid needs 3 positive semi-axes [m], got {radii}")
    if int(subdivisions) != subdivisions or not 1 <= subdivisions <= 3:
        raise CollidabilityError(f"an ellipsoid's subdivisions must be 1, 2 or 3, got {subdivisions}")
    sphere = trimesh.creation.icosphere(int(subdivisions), 1.0)
    inner = float(np.min(np.einsum("ij,ij->i", sphere.face_normals, sphere.vertices[sphere.faces[:, 0]])))
    return ConvexMesh(sphere.vertices / inner * axes)


#: How far :func:`ellipsoid_polytope` reaches beyond the ellipsoid, per subdivision, as a share of
#: the largest semi-axis (measured on trimesh's geodesic spheres).
ELLIPSOID_REACH = {1: 0.0705, 2: 0.0181, 3: 0.00455}


def _check_round(radius: float, length: float, sides: int, what: str) -> None:
    if not (np.isfinite(radius) and radius > 0 and np.isfinite(length) and length > 0):
        raise CollidabilityError(f"a {what} needs a positive radius and length [m], got radius {radius}, "
                                 f"length {length}")
    if int(sides) != sides or sides < 3:
        raise CollidabilityError(f"a {what}'s polygon needs 3 or more sides, got {sides}")


def load_mesh(path: str | os.PathLike, scale: float | Sequence[float] = 1.0) -> tuple[np.ndarray, np.ndarray]:
    """A mesh file's ``(vertices (N, 3), faces (T, 3))``, vertices times ``scale`` (one number
    or one per axis), read by trimesh (STL, OBJ, PLY, OFF, glTF, COLLADA; a scene's meshes are
    joined)."""
    import trimesh

    path = Path(path)
    if not path.is_file():
        raise CollidabilityError(f"mesh file {str(path)!r} not found")
    if path.suffix.lower() not in MESH_SUFFIXES:
        raise CollidabilityError(f"mesh file {str(path)!r}: unknown format {path.suffix!r}; valid: "
                                 f"{', '.join(MESH_SUFFIXES)}")
    try:
        mesh = trimesh.load(path, force="mesh")
    except Exception as exc:  # trimesh raises many kinds
        raise CollidabilityError(f"mesh file {str(path)!r} could not be read: {exc}") from exc
    vertices = np.asarray(getattr(mesh, "vertices", np.zeros((0, 3))), dtype=float).reshape(-1, 3)
    faces = np.asarray(getattr(mesh, "faces", np.zeros((0, 3))), dtype=np.int64).reshape(-1, 3)
    if len(vertices) < 4:
        raise CollidabilityError(f"mesh file {str(path)!r} has {len(vertices)} vertices; a solid needs 4 or more")
    factor = np.broadcast_to(np.asarray(scale, dtype=float), (3,))
    if not (np.all(np.isfinite(factor)) and np.all(factor > 0)):
        raise CollidabilityError(f"mesh scale must be one or three positive numbers, got {scale}")
    return vertices * factor, faces


def cache_directory() -> Path:
    """Where the convex pieces are cached: ``$COLLIDABILITY_CACHE/convex_pieces``, else
    ``~/.cache/collidability/convex_pieces`` (``$XDG_CACHE_HOME`` if set)."""
    root = os.environ.get("COLLIDABILITY_CACHE")
    if root:
        return Path(root) / "convex_pieces"
    base = os.environ.get("XDG_CACHE_HOME") or str(Path.home() / ".cache")
    return Path(base) / "collidability" / "convex_pieces"


def convex_pieces(vertices: np.ndarray, faces: np.ndarray, threshold: float = DECOMPOSITION_THRESHOLD,
                  max_pieces: int = -1, cache: bool = True) -> list[ConvexMesh]:
    """A non-convex mesh's convex pieces (CoACD, module docstring), from the disk cache when
    there.

    Args:
        vertices: (N, 3) [m]; ``faces``: (T, 3) vertex indices, a closed surface.
        threshold: CoACD's concavity bound, in (0, 1] (relative to the bounding-box diagonal;
            smaller: more, tighter pieces).
        max_pieces: at most this many pieces (CoACD merges the rest); -1: no limit.
        cache: read and write the cache (:func:`cache_directory`).

    A mesh whose hull holds it within the threshold is one piece, its hull, with no CoACD run.
    """
    vertices = np.ascontiguousarray(vertices, dtype=float)
    faces = np.ascontiguousarray(faces, dtype=np.int64)
    if vertices.ndim != 2 or vertices.shape[1] != 3 or not np.all(np.isfinite(vertices)):
        raise CollidabilityError(f"mesh: vertices must be an (N, 3) array of finite numbers, got {vertices.shape}")
    if faces.ndim != 2 or faces.shape[1] != 3 or len(faces) == 0 or faces.min() < 0 or faces.max() >= len(vertices):
        raise CollidabilityError(f"mesh: faces must be a (T, 3) array of vertex indices 0..{len(vertices) - 1}, "
                                 f"got shape {faces.shape}")
    if not 0.0 < threshold <= 1.0:
        raise CollidabilityError(f"mesh: the decomposition threshold must be in (0, 1], got {threshold}")
    key = hashlib.sha256()
    for part in (vertices.tobytes(), faces.tobytes(), repr((threshold, max_pieces, _DECOMPOSITION_VERSION)).encode()):
        key.update(part)
    path = cache_directory() / f"{key.hexdigest()}.npz"
    if cache and path.is_file():
        stored = np.load(path)
        counts = np.cumsum(stored["counts"])[:-1]
        return [ConvexMesh(piece) for piece in np.split(stored["vertices"], counts)]
    started = time.perf_counter()
    print(f"collidability: splitting a mesh of {len(faces)} triangles into convex pieces (CoACD, threshold "
          f"{threshold}); once: they are cached in {path.parent}", file=sys.stderr, flush=True)
    pieces = _decompose(vertices, faces, threshold, max_pieces)
    print(f"collidability: {len(pieces)} convex piece(s) in {time.perf_counter() - started:.1f} s",
          file=sys.stderr, flush=True)
    if cache:
        path.parent.mkdir(parents=True, exist_ok=True)
        # A file of this process's own, then one rename: two processes may split the same mesh.
        fd, partial = tempfile.mkstemp(dir=path.parent, prefix=path.stem, suffix=".tmp.npz")
        with os.fdopen(fd, "wb") as stream:
            np.savez(stream, vertices=np.concatenate([p.vertices for p in pieces]),
                     counts=np.array([len(p.vertices) for p in pieces]))
        os.replace(partial, path)
    return pieces


def _decompose(vertices: np.ndarray, faces: np.ndarray, threshold: float, max_pieces: int) -> list[ConvexMesh]:
    import trimesh

    mesh = trimesh.Trimesh(vertices, faces, process=True)
    hull = ConvexMesh(vertices)
    if mesh.is_volume and hull_excess(mesh, hull) <= threshold * float(np.linalg.norm(mesh.extents)):
        return [hull]
    try:
        import coacd
    except ImportError as exc:
        raise CollidabilityError("a non-convex mesh needs CoACD to split it into convex pieces: "
                                 "pip install coacd") from exc
    coacd.set_log_level("error")
    parts = coacd.run_coacd(coacd.Mesh(mesh.vertices, mesh.faces), threshold=threshold, max_convex_hull=max_pieces,
                            seed=0)
    return [ConvexMesh(np.asarray(piece_vertices, dtype=float)) for piece_vertices, _ in parts]


def hull_excess(mesh, hull: ConvexMesh, samples: int = 2000) -> float:
    """How far the hull reaches beyond a closed mesh [m]: the largest distance from the hull's
    surface to the mesh's, over its corners and ``samples`` points on its triangles (a lower
    bound of the true value; it is 0 for a convex mesh)."""
    import trimesh

    hull_mesh = trimesh.Trimesh(hull.vertices, hull.triangles, process=False)
    points = np.concatenate([hull.vertices, trimesh.sample.sample_surface(hull_mesh, samples, seed=0)[0]])
    _, distance, _ = trimesh.proximity.closest_point(mesh, points)
    return float(np.max(distance))
