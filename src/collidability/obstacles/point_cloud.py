"""Point clouds as obstacles: read a cloud, thin it, and cover it with spheres.

A cloud (N, 3) in the world frame becomes spheres the measures and the filter read as they read
any sphere, in the order of issue #25:

1. :func:`crop`: the points within a reach of the arm's base;
2. :func:`outside_links`: the self-filter, which drops the points on the arm (inside a link
   ellipsoid grown by a margin);
3. :func:`voxel_spheres`: one sphere per occupied voxel, centred on its points' centroid, its
   radius the farthest of them from it. Every point lies in its voxel's sphere, so a clearance
   kept to the spheres is kept to the cloud itself; the radius is at most the voxel's half
   diagonal, ``voxel * sqrt(3) / 2``, when the centroid sits at the voxel's centre, and at most
   its diagonal ``voxel * sqrt(3)`` in any case: that is the cover's conservatism;
4. :func:`near_links`: only the spheres near some link enter the step (at most a cap of them,
   the nearest: :func:`nearest_spheres`).

:class:`CloudCover` runs 1 to 3 compiled, in two passes and no sort, on a voxel grid it keeps
between frames (:mod:`collidability.obstacles._cloud_kernel`; the numpy functions here are its
reference). :meth:`~collidability.control.reactive.ReactiveController.set_point_cloud` runs it
and 4 at the camera's rate; a config's ``shape: {type: point_cloud, file, voxel}`` runs 3 once.
:func:`load_points` reads ``.npy``, ``.ply`` (ASCII or binary) and ``.pcd`` (ASCII or binary)
files.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt

from ..errors import CollidabilityError
from ._cloud_kernel import cloud_spheres, sphere_gaps

MIN_SPHERE_RADIUS = 1e-3  # [m]: a voxel with one point still gets a sphere of this radius
MAX_GRID_CELLS = 1 << 24  # the compiled cover's voxel grid (int32: 64 MiB); finer grids take the numpy path

_PLY_TYPES = {"char": "i1", "uchar": "u1", "short": "i2", "ushort": "u2", "int": "i4", "uint": "u4",
              "float": "f4", "double": "f8", "int8": "i1", "uint8": "u1", "int16": "i2", "uint16": "u2",
              "int32": "i4", "uint32": "u4", "float32": "f4", "float64": "f8"}


def check_points(points: npt.ArrayLike, what: str = "points") -> np.ndarray:
    """``points`` as a finite (N, 3) float array; refused otherwise, naming ``what``."""
    array = np.asarray(points, dtype=float)
    if array.ndim != 2 or array.shape[1] != 3:
        raise CollidabilityError(f"{what}: expected an (N, 3) array of points [m], got shape {array.shape}")
    if not np.all(np.isfinite(array)):
        bad = int(np.sum(~np.isfinite(array).all(axis=1)))
        raise CollidabilityError(f"{what}: {bad} of {len(array)} points are not finite (NaN or inf); drop them first")
    return array


def load_points(path: str | Path) -> np.ndarray:
    """The (N, 3) points of a ``.npy``, ``.ply`` or ``.pcd`` file [m] (its x, y, z fields)."""
    path = Path(path)
    if not path.is_file():
        raise CollidabilityError(f"point cloud file not found: {path}")
    suffix = path.suffix.lower()
    if suffix == ".npy":
        return check_points(np.load(path), str(path))
    if suffix == ".ply":
        return check_points(_read_ply(path), str(path))
    if suffix == ".pcd":
        return check_points(_read_pcd(path), str(path))
    raise CollidabilityError(f"point cloud {path}: unknown format {suffix!r}; valid: .npy, .ply, .pcd")


def _read_ply(path: Path) -> np.ndarray:
    raw = path.read_bytes()
    end = raw.find(b"end_header")
    if not raw.startswith(b"ply") or end < 0:
        raise CollidabilityError(f"point cloud {path}: not a PLY file (no 'ply' magic or 'end_header')")
    header = raw[:end].decode("ascii", "replace").splitlines()
    body = raw[raw.index(b"\n", end) + 1:]
    fmt = next((line.split()[1] for line in header if line.startswith("format")), "")
    vertices, fields, in_vertex = 0, [], False
    for line in header:
        words = line.split()
        if words[:1] == ["element"]:
            in_vertex = words[1] == "vertex"
            if in_vertex:
                vertices = int(words[2])
        elif words[:1] == ["property"] and in_vertex:
            if words[1] == "list":
                raise CollidabilityError(f"point cloud {path}: a list property in the vertex element is not read")
            fields.append((words[2], _PLY_TYPES.get(words[1], "")))
    names = [n for n, _ in fields]
    if not {"x", "y", "z"} <= set(names) or any(not t for _, t in fields):
        raise CollidabilityError(f"point cloud {path}: the vertex element needs numeric x, y, z properties, got {fields}")
    if fmt == "ascii":
        table = np.loadtxt(body.decode("ascii").splitlines()[:vertices], ndmin=2)
        return table[:, [names.index(k) for k in "xyz"]]
    order = {"binary_little_endian": "<", "binary_big_endian": ">"}.get(fmt)
    if order is None:
        raise CollidabilityError(f"point cloud {path}: unknown PLY format {fmt!r}")
    dtype = np.dtype([(n, order + t) for n, t in fields])
    records: Any = np.frombuffer(body, dtype=dtype, count=vertices)  # a structured array: fields by name
    return np.stack([records[k].astype(float) for k in "xyz"], axis=1)


def _read_pcd(path: Path) -> np.ndarray:
    raw = path.read_bytes()
    header: dict[str, list[str]] = {}
    offset = 0
    for line in raw.split(b"\n"):
        offset += len(line) + 1
        words = line.decode("ascii", "replace").split()
        if not words or words[0].startswith("#"):
            continue
        header[words[0].upper()] = words[1:]
        if words[0].upper() == "DATA":
            break
    fields, data = header.get("FIELDS", []), (header.get("DATA") or [""])[0]
    if not {"x", "y", "z"} <= set(fields):
        raise CollidabilityError(f"point cloud {path}: a PCD file needs x, y, z fields, got {fields}")
    count = int((header.get("POINTS") or header.get("WIDTH") or ["0"])[0])
    if data == "ascii":
        table = np.loadtxt(raw[offset:].decode("ascii").splitlines()[:count], ndmin=2)
        return table[:, [fields.index(k) for k in "xyz"]]
    if data != "binary":
        raise CollidabilityError(f"point cloud {path}: PCD data {data!r} is not read; valid: ascii, binary")
    sizes, kinds = header.get("SIZE", []), header.get("TYPE", [])
    counts = header.get("COUNT", ["1"] * len(fields))
    dtype = np.dtype([(f, f"<{ {'F': 'f', 'I': 'i', 'U': 'u'}[k]}{s}", (int(c),) if int(c) > 1 else ())
                      for f, s, k, c in zip(fields, sizes, kinds, counts)])
    records: Any = np.frombuffer(raw[offset:], dtype=dtype, count=count)  # a structured array
    return np.stack([records[k].astype(float) for k in "xyz"], axis=1)


def crop(points: np.ndarray, center: npt.ArrayLike, reach: float) -> np.ndarray:
    """(N,) the points within ``reach`` [m] of ``center`` (the arm's base: what it can touch)."""
    offset = points - np.asarray(center, dtype=float)
    return np.einsum("ni,ni->n", offset, offset) <= reach * reach


def outside_links(points: np.ndarray, centers: np.ndarray, rotations: np.ndarray, radii: np.ndarray,
                  margin: float) -> np.ndarray:
    """(N,) the points outside every link ellipsoid (L) grown by ``margin`` [m] along each semi-axis:
    the self-filter (a camera sees the arm too; those points are the arm, not obstacles)."""
    keep = np.ones(len(points), dtype=bool)
    for c, R, a in zip(centers, rotations, radii):
        local = (points - c) @ R / (a + margin)
        keep &= np.einsum("ni,ni->n", local, local) > 1.0
    return keep


def voxel_spheres(points: np.ndarray, voxel: float, origin: npt.ArrayLike = (0.0, 0.0, 0.0)
                  ) -> tuple[np.ndarray, np.ndarray]:
    """``(centres (M, 3), radii (M,))``: one sphere per occupied voxel of edge ``voxel`` [m] (the
    grid's corner at ``origin``), at its points' centroid, its radius the farthest of them from
    it (at least :data:`MIN_SPHERE_RADIUS`): every point lies in its voxel's sphere (module
    docstring). Ordered by voxel."""
    if not (np.isfinite(voxel) and voxel > 0):
        raise CollidabilityError(f"voxel_spheres: the voxel edge must be a positive length [m], got {voxel}")
    if not len(points):
        return np.zeros((0, 3)), np.zeros(0)
    cells = np.floor((points - np.asarray(origin, dtype=float)) / voxel).astype(np.int64)
    cells -= cells.min(axis=0)
    span = cells.max(axis=0) + 1
    keys = (cells[:, 0] * span[1] + cells[:, 1]) * span[2] + cells[:, 2]
    order = np.argsort(keys, kind="stable")
    sorted_keys = keys[order]
    starts = np.flatnonzero(np.r_[True, sorted_keys[1:] != sorted_keys[:-1]])
    which = np.empty(len(points), dtype=np.int64)
    which[order] = np.cumsum(np.r_[False, sorted_keys[1:] != sorted_keys[:-1]])
    counts = np.diff(np.r_[starts, len(points)])
    centres = np.stack([np.bincount(which, points[:, i], len(starts)) for i in range(3)], axis=1) / counts[:, None]
    gap = points - centres[which]
    far = np.zeros(len(starts))
    np.maximum.at(far, which, np.einsum("ni,ni->n", gap, gap))
    return centres, np.maximum(np.sqrt(far), MIN_SPHERE_RADIUS)


def near_links(centres: np.ndarray, radii: np.ndarray, link_centers: np.ndarray, link_reach: np.ndarray,
               distance: float) -> np.ndarray:
    """(M,) the spheres within ``distance`` [m] of some link: the centre distance less the sphere's
    radius and the link's largest semi-axis ``link_reach`` (L,) (a lower bound of the gap)."""
    if not len(centres) or not len(link_centers):
        return np.zeros(len(centres), dtype=bool)
    gap = np.linalg.norm(centres[:, None, :] - link_centers[None], axis=-1) - radii[:, None] - link_reach[None]
    return gap.min(axis=1) <= distance


def nearest_spheres(centres: np.ndarray, radii: np.ndarray, link_centers: np.ndarray, link_reach: np.ndarray,
                    distance: float, cap: int) -> np.ndarray:
    """The indices of the spheres within ``distance`` [m] of some link (:func:`near_links`'s
    test, compiled: :func:`collidability.obstacles._cloud_kernel.sphere_gaps`), the nearest
    ``cap`` of them, nearest first."""
    if not len(centres) or not len(link_centers):
        return np.zeros(0, dtype=np.int64)
    gap = np.empty(len(centres))
    sphere_gaps(np.ascontiguousarray(centres, dtype=float), np.ascontiguousarray(radii, dtype=float),
                np.ascontiguousarray(link_centers, dtype=float), np.ascontiguousarray(link_reach, dtype=float), gap)
    near = np.flatnonzero(gap <= distance)
    if len(near) > cap:
        near = near[np.argpartition(gap[near], cap - 1)[:cap]]
    return near[np.argsort(gap[near], kind="stable")]


class CloudCover:
    """Crop, self-filter and voxel cover of camera frames, compiled, for one arm (base and reach)
    and one voxel edge: the voxel grid over the crop's cube and the work arrays are kept between
    frames, so a frame allocates only its outputs.

    Args:
        base: (3,) the arm's base, world frame [m] (the crop's centre).
        reach: the crop's radius [m].
        voxel: the voxel edge [m].
    """

    def __init__(self, base: npt.ArrayLike, reach: float, voxel: float) -> None:
        if not (np.isfinite(voxel) and voxel > 0):
            raise CollidabilityError(f"CloudCover: the voxel edge must be a positive length [m], got {voxel}")
        self.base, self.reach, self.voxel = np.asarray(base, dtype=float), float(reach), float(voxel)
        side = int(np.ceil(2.0 * self.reach / self.voxel)) + 1
        self.cells = np.array([side, side, side], dtype=np.int64)
        self.origin = self.base - self.reach
        self.compiled = bool(np.isfinite(self.reach) and side ** 3 <= MAX_GRID_CELLS)
        self._grid = np.full(side ** 3 if self.compiled else 0, -1, dtype=np.int32)
        self._work: tuple | None = None

    def spheres(self, points: np.ndarray, centers: np.ndarray, rotations: np.ndarray, radii: np.ndarray,
                margin: float) -> tuple[np.ndarray, np.ndarray]:
        """``(centres (M, 3), radii (M,))`` of the frame's points within the reach and outside every
        link ellipsoid grown by ``margin`` (the links' world ``centers`` (L, 3), ``rotations`` and
        semi-axes ``radii``): :func:`crop`, :func:`outside_links` and :func:`voxel_spheres`."""
        if not self.compiled:  # the grid would be too large: the numpy path
            kept = points[crop(points, self.base, self.reach)]
            kept = kept[outside_links(kept, centers, rotations, radii, margin)]
            return voxel_spheres(kept, self.voxel, self.origin)
        N = len(points)
        if self._work is None or len(self._work[0]) < N:
            self._work = (np.empty(N, np.int64), np.empty((N, 3)), np.empty(N), np.empty(N), np.empty(N, np.int64),
                          np.empty((N, 3)), np.empty(N))
        which, sums, far, counts, touched, out_c, out_r = self._work
        M = cloud_spheres(np.ascontiguousarray(points, dtype=float), self.base, self.reach ** 2,
                          np.ascontiguousarray(centers, dtype=float), np.ascontiguousarray(rotations, dtype=float),
                          np.ascontiguousarray(radii + margin, dtype=float), self.voxel, self.origin, self.cells,
                          self._grid, which, sums, far, counts, touched, out_c, out_r, MIN_SPHERE_RADIUS)
        return out_c[:M].copy(), out_r[:M].copy()
