"""A point on a link kept inside an axis-aligned box of the world: a workcell's limits.

Not a built-in kind: give it to the filter, ``SafetyFilter(..., barriers=[PointBounds(...)])``.
It is the example of a :class:`~collidability.control.barriers.RowBarrier` a user writes, with
its rows computed here, in Python (:meth:`PointBounds.rows`, the reference). The compiled step
also knows it: where every barrier a filter is given is a ``PointBounds``, the step computes
their rows itself (:func:`~collidability.control._safety_kernel.point_bound_rows`, from
:meth:`PointBounds.kernel_rows`), so no step goes to Python for them. A subclass runs in Python.

For each finite bound, ``h = p_i - lower_i - margin`` or ``upper_i - p_i - margin`` with ``p`` the
point in the world frame; ``hdot = +-v_i`` and ``hddot = +-(J_i qddot + a0_i)``, with ``v``, ``J``
and ``a0`` (the acceleration at ``qddot = 0``) the point's, exact
(:func:`~collidability.control._safety_kernel.point_kinematics`). A row enters as the link-obstacle
rows do: within ``activation_distance``, or closing to 0 within ``horizon``.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import TYPE_CHECKING

import numpy as np
import numpy.typing as npt

from ...errors import CollidabilityError
from .._safety_kernel import point_kinematics
from .._safety_numpy import entering_mask
from ..barrier_rows import BarrierRows, empty_rows
from .base import ROW_LEVELS, RowBarrier

if TYPE_CHECKING:
    from ...measures.base import SceneSample
    from ...state import RobotState
    from ..safety import SafetyFilter


class PointBounds(RowBarrier):
    """Keep ``point`` (in ``frame``'s frame) inside ``lower <= p <= upper`` (world frame) [m].

    Args:
        frame: a frame of the robot's model (a link, or the end-effector's frame); ``None``: the
            robot's end-effector.
        lower: (3,) the box's lower corner in the world frame [m]; ``-inf`` (or ``None``)
            leaves an axis open.
        upper: (3,) its upper corner [m]; ``inf`` (or ``None``) leaves an axis open.
        point: (3,) the point in ``frame``'s frame [m].
        margin: kept inside the box by this much [m].
        kind: the rows' name in the record and the log.
        level: ``limit`` (ranks with the joint limits) or ``clearance`` (with the link-obstacle rows).
    """

    def __init__(self, frame: str | None = None, lower: Sequence[float | None] | npt.ArrayLike | None = None,
                 upper: Sequence[float | None] | npt.ArrayLike | None = None, point: npt.ArrayLike = (0.0, 0.0, 0.0), margin: float = 0.0,
                 kind: str = "workspace", level: str = "limit") -> None:
        self.frame = frame
        self.lower = _corner(lower, -np.inf, "lower")
        self.upper = _corner(upper, np.inf, "upper")
        if not np.all(self.lower < self.upper):
            raise CollidabilityError(f"PointBounds: lower {self.lower.tolist()} must be below upper "
                                     f"{self.upper.tolist()} on every axis")
        self.point = np.asarray(point, dtype=float).reshape(-1)
        if self.point.shape != (3,) or not np.all(np.isfinite(self.point)):
            raise CollidabilityError(f"PointBounds: point must be 3 finite numbers [m], got {np.asarray(point).tolist()}")
        if not (np.isfinite(margin) and margin >= 0):
            raise CollidabilityError(f"PointBounds: margin must be >= 0 m, got {margin}")
        if level not in ROW_LEVELS:
            raise CollidabilityError(f"PointBounds: level {level!r} is unknown; valid levels: {list(ROW_LEVELS)}")
        self.margin = float(margin)
        self.kind = kind
        self.level = level
        finite = [(i, 1.0, self.lower[i]) for i in range(3) if np.isfinite(self.lower[i])]
        finite += [(i, -1.0, self.upper[i]) for i in range(3) if np.isfinite(self.upper[i])]
        self._axes = np.array([a for a, _, _ in finite], dtype=int)
        self._signs = np.array([s for _, s, _ in finite])
        self._bounds = np.array([b for _, _, b in finite])

    def kernel_rows(self) -> tuple[int, np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """``(joint, local point (3,), DoF mask (nv,), axes (R,), signs (R,), bounds (R,))``: what the
        compiled step reads to compute these rows itself
        (:func:`~collidability.control._safety_kernel.point_bound_rows`); after :meth:`bind`."""
        return self.joint, self.local_point, self.mask[0], self._axes, self._signs, self._bounds

    def regions(self) -> list[tuple[np.ndarray, np.ndarray]]:
        """The box itself, world frame [m] (the point is kept ``margin`` inside it)."""
        return [(self.lower.copy(), self.upper.copy())]

    def bind(self, filt: SafetyFilter) -> None:
        robot = filt.robot
        frame_id = robot.frame_id(self.frame if self.frame is not None else robot.end_effector)  # names valid ones
        frame = robot.model.frames[frame_id]
        self.joint = int(frame.parentJoint)
        placement = frame.placement
        self.local_point = np.asarray(placement.rotation) @ self.point + np.asarray(placement.translation)
        self.mask = np.ascontiguousarray(robot.joint_support[self.joint][None, :])
        self.settings = filt.settings
        nv = robot.nv
        self._velocity, self._drift, self._jacobian = np.zeros((1, 3)), np.zeros((1, 3)), np.zeros((1, 3, nv))

    def position(self, state: RobotState) -> np.ndarray:
        """(3,) the point in the world frame at ``state`` [m]."""
        pose = state.joint_poses[self.joint]
        return pose[:3, :3] @ self.local_point + pose[:3, 3]

    def rows(self, state: RobotState, scene: SceneSample | None = None, select: bool = True) -> BarrierRows:
        """The rows of the bounds that enter (every finite bound with ``select=False``)."""
        nv = state.v.shape[0]
        if len(self._axes) == 0:
            return empty_rows(nv)
        p = self.position(state)
        point_kinematics(state.joint_jacobians, state.joint_jacobians_dot, state.v, self.mask, p[None, :],
                         self._velocity, self._drift, self._jacobian)
        axes, signs = self._axes, self._signs
        h = signs * (p[axes] - self._bounds) - self.margin
        hdot = signs * self._velocity[0, axes]
        s = self.settings
        enter = entering_mask(h, hdot, s, select)
        if not enter.any():
            return empty_rows(nv)
        drift = signs * self._drift[0, axes]
        jacobian = signs[:, None] * self._jacobian[0, axes]
        pairs = np.stack([axes, (signs < 0).astype(int)], axis=1)  # (axis, 0 lower / 1 upper)
        return self.exponential_rows(jacobian[enter], h[enter], hdot[enter], drift[enter], s.barrier_gain,
                                     pairs[enter])


def _corner(value: Sequence[float | None] | npt.ArrayLike | None, default: float, name: str) -> np.ndarray:
    """(3,) a box corner: ``None`` entries become ``default``; NaN is refused."""
    if value is None:
        return np.full(3, default)
    out = np.array([default if v is None else v for v in np.asarray(value, dtype=object).reshape(-1)], dtype=float)
    if out.shape != (3,) or np.isnan(out).any():
        raise CollidabilityError(f"PointBounds: {name} must be 3 numbers [m] (inf or None leaves an axis open), "
                                 f"got {value!r}")
    return out
