"""What every kind of the safety filter's rows gives: the :class:`Barrier` interface.

A barrier is one kind of row of :class:`~collidability.control.safety.SafetyFilter`'s QP over the
joint accelerations ``qddot``. It comes in one of four forms, and its ``level`` says where it
ranks:

- :class:`RowBarrier`: rows ``jacobian qddot >= lower`` (:class:`BarrierRows`), each with a slack
  whose linear weight is its level's (``clearance`` or ``limit``). The link-obstacle and link-link
  rows are of this form, and so is every barrier a user adds. They enter by urgency, at most
  ``max_pair_rows`` of them.
- :class:`JointBoundBarrier`: a lower and an upper bound on each joint's ``qddot`` (joint
  positions, joint speeds), one slack per joint at the ``limit`` level. Their bounds intersect;
  where they conflict, the barrier marked ``holds_alone`` holds by itself.
- :class:`TorqueBoundBarrier`: hard bounds on ``tau = M qddot + N``.
- :class:`TaskCostBarrier`: the task rows, a quadratic cost (level ``task``).

:mod:`collidability.control.barriers` registers the built-in kinds, in the order of
:data:`~collidability.control.barriers.ROW_KINDS`; the filter's record counts the binding rows per
kind in that order, then the user's kinds in the order given.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, ClassVar

import numpy as np

from ...errors import CollidabilityError
from ..barrier_rows import BarrierRows

if TYPE_CHECKING:
    from ...measures.base import SceneSample
    from ...state import RobotState
    from ..safety import SafetyFilter

#: The levels a row barrier's slack may rank at: ``clearance`` (the link-obstacle rows' weight,
#: which ``priority`` sets below or above the task's) or ``limit`` (the joint limits' and the
#: link-link rows', 100 times the higher of the two).
ROW_LEVELS = ("clearance", "limit")


class Barrier:
    """One kind of the filter's rows (the module docstring lists the forms).

    Attributes:
        kind: the kind's name, as the record and the log count it (unique in a filter).
        level: where its rows rank: ``clearance``, ``limit``, ``hard`` or ``task``.
    """

    kind: str = ""
    level: str = ""

    def bind(self, filt: SafetyFilter) -> None:
        """Called once by the filter that stacks this barrier, before any step (the robot, the
        settings, ``dt`` and the links are set then). Nothing by default."""

    def regions(self) -> list[tuple[np.ndarray, np.ndarray]]:
        """The world-frame boxes ``(lower (3,), upper (3,))`` [m] this barrier keeps a point of the
        arm inside (``-inf`` / ``inf`` where an axis is open), for the playback and the plots to
        draw; none by default."""
        return []


class RowBarrier(Barrier):
    """Rows ``jacobian qddot >= lower``, each with a slack at its level's weight.

    Write an exponential barrier on a scalar ``h(q, t) >= 0`` as its second-order condition
    ``hddot + 2 k hdot + k^2 h >= 0`` with ``hddot = jacobian qddot + drift``: then
    ``lower = -drift - 2 k hdot - k^2 h`` (:meth:`exponential_rows`). A subclass sets ``kind``,
    ``level`` (one of :data:`ROW_LEVELS`) and :meth:`rows`.
    """

    level = "clearance"

    def rows(self, state: RobotState, scene: SceneSample) -> BarrierRows:
        """The rows at ``state`` (updated at the step's q, v) and the scene's obstacles."""
        raise NotImplementedError

    @staticmethod
    def exponential_rows(jacobian: np.ndarray, h: np.ndarray, hdot: np.ndarray, drift: np.ndarray,
                         gain: float, pairs: np.ndarray | None = None) -> BarrierRows:
        """:class:`BarrierRows` of ``hddot + 2 k hdot + k^2 h >= 0`` with ``hddot = jacobian qddot +
        drift`` (P rows; ``pairs`` (P, 2) what each row is about, ``-1`` by default)."""
        h, hdot, drift = (np.asarray(a, dtype=float).reshape(-1) for a in (h, hdot, drift))
        P = len(h)
        lower = -drift - 2.0 * gain * hdot - gain * gain * h
        jacobian = np.asarray(jacobian, dtype=float)
        jacobian = jacobian.reshape(P, jacobian.shape[-1] if jacobian.ndim == 2 else -1)  # (0, nv) stays so
        return BarrierRows(jacobian, lower, h, hdot, drift,
                           np.zeros(P, dtype=int), np.full((P, 2), -1) if pairs is None else np.asarray(pairs))


class JointBoundBarrier(Barrier):
    """Bounds ``lo <= qddot <= hi`` (nv each) at the ``limit`` level; ``holds_alone``: where this
    barrier's interval and the others' do not meet, this one holds by itself (joint speed)."""

    level = "limit"
    holds_alone: ClassVar[bool] = False

    def bounds(self, state: RobotState) -> tuple[np.ndarray, np.ndarray]:
        """``(lo, hi)`` (nv each) on qddot [rad/s^2 or m/s^2]; ``-INFINITE_BOUND`` and
        ``INFINITE_BOUND`` where a joint has none."""
        raise NotImplementedError


class TorqueBoundBarrier(Barrier):
    """Hard bounds on ``tau`` (nv each)."""

    level = "hard"

    def bounds(self, state: RobotState) -> np.ndarray:
        """(nv,) ``|tau| <= limit`` [N m or N]."""
        raise NotImplementedError


class TaskCostBarrier(Barrier):
    """The task rows ``J qddot = J qddot_nom`` as a quadratic cost."""

    level = "task"

    def jacobian(self, state: RobotState) -> np.ndarray:
        """(m, nv) the task's rows."""
        raise NotImplementedError


def check_user_barriers(barriers: tuple[Barrier, ...], taken: tuple[str, ...]) -> None:
    """Refuse a user barrier that is not a :class:`RowBarrier`, has no kind or a taken one, or an
    unknown level; the error names it and what would be valid."""
    seen = list(taken)
    for barrier in barriers:
        name = type(barrier).__name__
        if not isinstance(barrier, RowBarrier):
            raise CollidabilityError(f"safety filter barrier {name}: a user barrier must be a RowBarrier (rows "
                                     f"jacobian qddot >= lower); joint, torque and task rows are the filter's own")
        if not isinstance(barrier.kind, str) or not barrier.kind:
            raise CollidabilityError(f"safety filter barrier {name}: set its kind, a name for its rows")
        if barrier.kind in seen:
            raise CollidabilityError(f"safety filter barrier {name}: kind {barrier.kind!r} is taken; "
                                     f"taken kinds: {seen}")
        if barrier.level not in ROW_LEVELS:
            raise CollidabilityError(f"safety filter barrier {name}: level {barrier.level!r} is unknown; "
                                     f"valid levels: {list(ROW_LEVELS)}")
        seen.append(barrier.kind)


def checked_rows(barrier: RowBarrier, rows: BarrierRows, nv: int) -> BarrierRows:
    """``rows`` if they are well formed for ``nv`` joints and finite; else an error that names the
    barrier and the bad array."""
    name = f"safety filter barrier {type(barrier).__name__} ({barrier.kind})"
    if not isinstance(rows, BarrierRows):
        raise CollidabilityError(f"{name}: rows() must return BarrierRows, got {type(rows).__name__}")
    P = len(rows.lower)
    shapes = {"jacobian": (P, nv), "lower": (P,), "h": (P,), "hdot": (P,), "drift": (P,)}
    for field, shape in shapes.items():
        value = np.asarray(getattr(rows, field))
        if value.shape != shape:
            raise CollidabilityError(f"{name}: {field} has shape {value.shape}, expected {shape} "
                                     f"({P} rows, {nv} joints)")
        if not np.all(np.isfinite(value)):
            raise CollidabilityError(f"{name}: {field} is not finite: {value.tolist()}")
    return rows
