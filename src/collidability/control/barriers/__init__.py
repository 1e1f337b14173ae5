"""The safety filter's rows behind one interface: one module per kind, and their registration.

Each kind is a :class:`Barrier` (:mod:`.base` states the four forms). :data:`BUILT_IN` registers
the filter's own kinds in their order; :data:`ROW_KINDS` is their names, the order in which
:class:`~collidability.control.safety_settings.SafetyRecord` and the log count binding rows. The
filter stacks the registered barriers, and then any a user gives
(``SafetyFilter(..., barriers=[...])``): a user's kind is a :class:`RowBarrier`, and its rows run in
Python, then enter the compiled step beside the built-in ones.

The compiled step (:func:`collidability.control._filter_kernel.filter_step`) computes the built-in
kinds itself; it reads their indices from here (:data:`OBSTACLE_KIND`, ...).
"""

from ..barrier_rows import BarrierRows, empty_rows, stack_rows
from .base import (
    ROW_LEVELS,
    Barrier,
    JointBoundBarrier,
    RowBarrier,
    TaskCostBarrier,
    TorqueBoundBarrier,
    check_user_barriers,
    checked_rows,
)
from .joint_position import JointPositionBarrier
from .joint_speed import SPEED_GAP_PER_STEP, JointSpeedBarrier
from .link_link import SELF_DRIFT_STEP, LinkLinkBarrier
from .link_obstacle import LinkObstacleBarrier
from .point_bounds import PointBounds
from .task import TaskBarrier
from .torque import TorqueBarrier

#: The filter's own kinds, in the order the record counts them.
BUILT_IN: tuple[type[Barrier], ...] = (LinkObstacleBarrier, LinkLinkBarrier, JointPositionBarrier,
                                       JointSpeedBarrier, TorqueBarrier, TaskBarrier)
ROW_KINDS: tuple[str, ...] = tuple(barrier.kind for barrier in BUILT_IN)
OBSTACLE_KIND, SELF_KIND, POSITION_KIND, SPEED_KIND, TORQUE_KIND, TASK_KIND = (
    ROW_KINDS.index(name) for name in ("obstacle", "self", "position", "velocity", "torque", "task"))

__all__ = [
    "BUILT_IN",
    "OBSTACLE_KIND",
    "POSITION_KIND",
    "ROW_KINDS",
    "ROW_LEVELS",
    "SELF_DRIFT_STEP",
    "SELF_KIND",
    "SPEED_GAP_PER_STEP",
    "SPEED_KIND",
    "TASK_KIND",
    "TORQUE_KIND",
    "Barrier",
    "BarrierRows",
    "JointBoundBarrier",
    "JointPositionBarrier",
    "JointSpeedBarrier",
    "LinkLinkBarrier",
    "LinkObstacleBarrier",
    "PointBounds",
    "RowBarrier",
    "TaskBarrier",
    "TaskCostBarrier",
    "TorqueBarrier",
    "TorqueBoundBarrier",
    "check_user_barriers",
    "checked_rows",
    "empty_rows",
    "stack_rows",
]
