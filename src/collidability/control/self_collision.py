"""Which link-ellipsoid pairs can collide with each other, and their distances (coal GJK)."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import coal
import numpy as np
import pinocchio as pin

from ..errors import CollidabilityError
from ..geometry.ellipsoid import Ellipsoid
from ..proximity import LinkEllipsoids
from ..robot import Robot


@dataclass(frozen=True)
class ExcludedPair:
    """A link pair left out of self-collision checks, and why (``adjacent``, ``same joint``,
    ``fixed`` (no joint moves either), or ``overlaps at <pose>``)."""

    link_a: str
    link_b: str
    reason: str


class SelfCollisionPairs:
    """Non-adjacent link-ellipsoid pairs and their signed distances from coal.

    Pairs are excluded when both links hang on the same joint, when one link's joint is the
    other's parent (adjacent links), when no joint moves either link, and when their ellipsoids
    are closer than ``margin`` [m] at any of the ``reference_qs`` (the neutral pose is always
    one): such pairs touch by construction, and a barrier on them would fight every motion.
    ``excluded`` lists them with the reason.

    Attributes:
        links: the :class:`LinkEllipsoids` of every link with an ellipsoid, the fixed base included.
        first, second: (P,) indices into ``links`` of each checked pair.
        bounding_radii: (L,) the largest semi-axis of each ellipsoid [m].
    """

    def __init__(self, robot: Robot, ellipsoids: dict[str, Ellipsoid], margin: float = 0.0,
                 reference_qs: Sequence[np.ndarray] = ()) -> None:
        names = [n for n in robot.link_names if n in ellipsoids]
        self.links = LinkEllipsoids(robot, ellipsoids, names)
        self.bounding_radii = self.links.radii.max(axis=1) if len(names) else np.zeros(0)
        self._shapes = [coal.Ellipsoid(*r) for r in self.links.radii]
        self._request = coal.DistanceRequest()
        self._request.enable_signed_distance = True
        self._request.gjk_tolerance = 1e-10  # witness points and normals for the barrier rows
        self._result = coal.DistanceResult()
        parents = robot.model.parents
        joints = [int(j) for j in self.links.joint_ids]
        candidates, excluded = [], []
        for a in range(len(names)):
            for b in range(a + 1, len(names)):
                ja, jb = joints[a], joints[b]
                reason = None
                if ja == jb:
                    reason = "fixed" if ja == 0 else "same joint"
                elif parents[jb] == ja or parents[ja] == jb:
                    reason = "adjacent"
                if reason:
                    excluded.append(ExcludedPair(names[a], names[b], reason))
                else:
                    candidates.append((a, b))
        data = robot.model.createData()
        poses = [("neutral", robot.neutral())] + [(f"reference pose {i}", np.asarray(q, dtype=float))
                                                   for i, q in enumerate(reference_qs)]
        kept = []
        for a, b in candidates:
            for label, q in poses:
                pin.forwardKinematics(robot.model, data, q)
                self.links.update_from_placements(data.oMi)
                d = self.pair_distance(a, b)[0]
                if d < margin:
                    excluded.append(ExcludedPair(names[a], names[b], f"overlaps at {label} (distance {d:.4f} m)"))
                    break
            else:
                kept.append((a, b))
        self.first = np.array([a for a, _ in kept], dtype=int)
        self.second = np.array([b for _, b in kept], dtype=int)
        self._functors = [coal.ComputeDistance(self._shapes[a], self._shapes[b]) for a, b in kept]
        self._transforms = [coal.Transform3s() for _ in names]
        self.excluded = excluded
        self.margin = float(margin)

    def __len__(self) -> int:
        return len(self.first)

    @property
    def names(self) -> list[tuple[str, str]]:
        """The checked pairs as (link, link)."""
        return [(self.links.names[a], self.links.names[b]) for a, b in zip(self.first, self.second)]

    def pair_distance(self, a: int, b: int) -> tuple[float, np.ndarray, np.ndarray, np.ndarray]:
        """Signed distance [m] of links ``a`` and ``b`` at the current :attr:`links` poses, with the
        witness points on a and on b and the unit normal from a to b (world)."""
        links, res = self.links, self._result
        res.clear()
        d = coal.distance(self._shapes[a], coal.Transform3s(links.rotations[a], links.centers[a]),
                          self._shapes[b], coal.Transform3s(links.rotations[b], links.centers[b]),
                          self._request, res)
        if not np.isfinite(d) or d < -1e100:
            raise CollidabilityError(f"coal could not compute the distance of links {links.names[a]!r} and "
                                     f"{links.names[b]!r}")
        return float(d), np.array(res.getNearestPoint1()), np.array(res.getNearestPoint2()), np.array(res.normal)

    def lower_bounds(self) -> np.ndarray:
        """(P,) a lower bound of each pair's distance at the current :attr:`links` poses [m], by the
        compiled kernel (reference: :func:`collidability.reference.safety.self_collision_lower_bounds`).

        The gap of the two ellipsoids' projections on the line of their centres,
        ``|c_b - c_a| - sqrt(u^T S_a u) - sqrt(u^T S_b u)`` with ``S = R diag(a^2) R^T`` (each
        ellipsoid's support function along ``u``): a separating-axis bound, tight when the
        closest points lie on that line, and far tighter than bounding spheres for long links.
        """
        from ._safety_kernel import separating_axis_bounds

        out = np.empty(len(self.first))
        separating_axis_bounds(self.links.centers, self.links.rotations, self.links.radii, self.first, self.second,
                               out)
        return out


    def witnesses(self, pair_indices: np.ndarray, centers: np.ndarray | None = None,
                  rotations: np.ndarray | None = None):
        """For checked pairs (indices into :attr:`first`): distances (P,) [m], witness points on the
        first and second link (P, 3) and unit normals from first to second (P, 3), world frame,
        at the current :attr:`links` poses (or at the given (L, 3) ``centers`` and (L, 3, 3)
        ``rotations``)."""
        P = len(pair_indices)
        d = np.zeros(P)
        pa, pb, n = np.zeros((P, 3)), np.zeros((P, 3)), np.zeros((P, 3))
        links, res, req, tfs = self.links, self._result, self._request, self._transforms
        centers = links.centers if centers is None else centers
        rotations = links.rotations if rotations is None else rotations
        for li in self.links_of(pair_indices):
            tfs[li].setRotation(rotations[li])
            tfs[li].setTranslation(centers[li])
        for r, i in enumerate(pair_indices):
            res.clear()
            d[r] = self._functors[i](tfs[self.first[i]], tfs[self.second[i]], req, res)
            pa[r] = res.getNearestPoint1()
            pb[r] = res.getNearestPoint2()
            n[r] = res.normal
        if not d.min(initial=0.0) > -1e100:  # coal's failure value, or NaN
            bad = int(pair_indices[np.flatnonzero(~(np.isfinite(d) & (d > -1e100)))[0]])
            raise CollidabilityError(f"coal could not compute the distance of links "
                                     f"{links.names[self.first[bad]]!r} and {links.names[self.second[bad]]!r}")
        return d, pa, pb, n

    def links_of(self, pair_indices: np.ndarray) -> list[int]:
        """The link indices that the given pairs involve, sorted."""
        return sorted({int(self.first[i]) for i in pair_indices} | {int(self.second[i]) for i in pair_indices})

    def near_pairs(self, distance: float) -> np.ndarray:
        """Indices of the pairs that may be within ``distance`` [m] (:meth:`lower_bounds`)."""
        if not len(self):
            return np.zeros(0, dtype=int)
        return np.flatnonzero(self.lower_bounds() <= distance)

    def minimum_distance(self, joint_placements) -> float:
        """The smallest signed distance over every checked pair at the given ``data.oMi`` [m]
        (``inf`` with no pair)."""
        self.links.update_from_placements(joint_placements)
        best = np.inf
        for a, b in zip(self.first, self.second):
            best = min(best, self.pair_distance(int(a), int(b))[0])
        return float(best)
