"""The safety filter's settings and what it records per step (:mod:`collidability.control.safety`).

:class:`SafetySettings` is YAML's ``controller.safety``; :class:`SafetyRecord` is one step's
outcome; :func:`priority_weights` turns ``priority`` into the QP's weights.
"""

from __future__ import annotations

from dataclasses import dataclass, fields
from typing import Literal

import numpy as np

from ..errors import CollidabilityError
from ..log_schema import RunMetric, logged
from .barriers import ROW_KINDS  # noqa: F401 - the registered kinds; this module's interface too

SOLVERS = ("active_set", "quadprog", "proxsuite")
SLACK_TOLERANCE = 1e-6  # a safety slack above this [row units] flags the step infeasible
PRIORITY_STEP = 100.0  # each priority level's slack weight over the one below (the filter's docstring)


@dataclass(frozen=True)
class SafetySettings:
    """Parameters of :class:`SafetyFilter` (YAML ``controller.safety``).

    Attributes:
        priority: ``task`` (the task holds, clearance gives way when both cannot) or ``safety``.
        clearance_margin: ``h = d - margin`` for link-obstacle pairs [m].
        self_collision: add link-link barriers between non-adjacent links.
        self_clearance_margin: the margin of link-link pairs [m].
        joint_limits: add joint position and speed rows from the URDF.
        joint_limit_margin: keep this far inside the position limits [rad or m].
        speed_limit_scale: keep ``|v_i| <= scale * v_max,i``; the default 0.98 leaves room for
            the integrator: the rows predict one step at first order, and at dt = 2 ms RK4's
            stages on the xArm7's fast wrist gave 0.0094 v_max more than predicted.
        activation_distance: link-obstacle pairs enter the QP within this distance [m] ...
        horizon: ... or on a collision course reached within this time [s].
        self_activation_distance: link-link pairs enter when their bounding spheres are
            within this distance [m] (joint speeds are bounded, so a short one suffices).
        barrier_gain: ``k`` of the clearance barriers (both poles at ``-k``) [1/s].
        joint_limit_gain: ``k`` of the joint position barriers [1/s].
        slack_weight: ``w``, from which the three priority levels' weights follow (module
            docstring, :func:`priority_weights`).
        max_pair_rows: at most this many pair rows per step.
        solver: ``active_set`` (Goldfarb and Idnani's dual active-set method, compiled and
            started with the slacks at zero: the filter's whole step runs compiled; quadprog's
            solutions to rounding and 4-5x faster on the filter's own problems,
            ``benchmarks/bench_safety_qp.py``), ``quadprog`` (the same method, from Python; the
            reference) or ``proxsuite`` (dense, warm-started from the previous step; it can run
            out of iterations on the problems' LP-like slack terms, and such a step is flagged).
            With either reference solver the filter's QP runs in Python.
        solver_tolerance: proxsuite's absolute tolerance.
    """

    priority: Literal["task", "safety"] = "safety"
    clearance_margin: float = 0.02
    self_collision: bool = True
    self_clearance_margin: float = 0.01
    joint_limits: bool = True
    joint_limit_margin: float = 0.01
    speed_limit_scale: float = 0.98
    activation_distance: float = 0.3
    horizon: float = 0.5
    self_activation_distance: float = 0.1
    barrier_gain: float = 10.0
    joint_limit_gain: float = 10.0
    slack_weight: float = 1e4
    max_pair_rows: int = 24
    solver: Literal["active_set", "quadprog", "proxsuite"] = "active_set"
    solver_tolerance: float = 1e-9

    def __post_init__(self) -> None:
        if self.priority not in ("task", "safety"):
            raise CollidabilityError(f"safety.priority must be 'task' or 'safety', got {self.priority!r}")
        positive = ("activation_distance", "horizon", "self_activation_distance", "barrier_gain", "joint_limit_gain", "slack_weight",
                    "solver_tolerance")
        for name in positive:
            value = getattr(self, name)
            if not (np.isfinite(value) and value > 0):
                raise CollidabilityError(f"safety.{name} must be finite and > 0, got {value}")
        for name in ("clearance_margin", "self_clearance_margin", "joint_limit_margin"):
            value = getattr(self, name)
            if not (np.isfinite(value) and value >= 0):
                raise CollidabilityError(f"safety.{name} must be finite and >= 0, got {value}")
        if not 0 < self.speed_limit_scale <= 1:
            raise CollidabilityError(f"safety.speed_limit_scale must be in (0, 1], got {self.speed_limit_scale}")
        if self.solver not in SOLVERS:
            raise CollidabilityError(f"safety.solver must be one of {', '.join(map(repr, SOLVERS))}, got {self.solver!r}")
        if self.max_pair_rows < 1:
            raise CollidabilityError(f"safety.max_pair_rows must be >= 1, got {self.max_pair_rows}")


@dataclass
class SafetyRecord:
    """What the filter did at one step (torques in [N m]).

    Attributes:
        tau: (nv,) the filtered torque; ``tau_nominal`` the one it was given.
        intervened: the nominal broke some row, so the QP ran.
        active_rows: (6,) rows binding at the solution per kind, in :data:`ROW_KINDS` order
            (``task``: the task slack is nonzero, the task gave way).
        max_slack: the largest safety slack (joint and clearance rows) [row units].
        task_slack: the largest task slack [m/s^2 or rad/s^2].
        infeasible: ``max_slack > SLACK_TOLERANCE``: some safety row could not be kept.
        solver_failed: the solver failed: proxsuite did not converge (the torque is its last
            iterate, clipped), or the lexicographic solve of ``priority: safety`` could not solve
            its capped problem (the torque is the least-slack solution without the task).
        solve_time_us: time of the QP update and solve [us] (0 when it did not run).
        pair_rows: how many pair rows entered; ``dropped_rows``: candidates over ``max_pair_rows``.
        min_obstacle_distance: the smallest link-obstacle ellipsoid distance ``d`` seen [m]; past
            ``activation_distance + clearance_margin`` a lower bound (the broad phase of
            :func:`~collidability.control._safety_kernel.obstacle_barrier_rows`).
        min_self_distance: the smallest link-link distance of the pairs checked this step [m]
            (``inf`` if none was near).

    A field declared with :func:`~collidability.log_schema.logged` is the log's
    ``safety_<name>`` array, with the unit, meaning and ``metrics.json`` fields it declares.
    """

    tau: np.ndarray
    tau_nominal: np.ndarray
    intervened: bool = logged(
        False, dtype=bool, meaning="The safety filter changed the torque.",
        metrics=(RunMetric("safety_active_steps", "steps", "Steps where the safety filter changed the torque."),))
    active_rows: np.ndarray = logged(
        default_factory=lambda: np.zeros(len(ROW_KINDS), dtype=int), axes="kinds", dtype=int,
        meaning=("Binding filter rows per kind, in safety_row_kinds' order: obstacle, self, position, velocity, "
                 "torque, task, then any of the user's (workspace)."))
    max_slack: float = logged(
        0.0, meaning="The largest safety-row slack.",
        metrics=(RunMetric("max_safety_slack", "max", "The largest slack of a safety row over the run."),))
    task_slack: float = logged(
        0.0, meaning="The task row's slack.",
        metrics=(RunMetric("max_task_slack", "max", "The largest slack of the task row (how far the task gave way)."),))
    infeasible: bool = logged(
        False, dtype=bool, meaning="Some filter row gave way.",
        metrics=(RunMetric("safety_infeasible_steps", "steps", "Steps where some filter row "
                                                               "had to give way (non-zero slack)."),))
    solver_failed: bool = logged(
        False, dtype=bool, meaning="The filter's QP solver failed.",
        metrics=(RunMetric("safety_solver_failures", "steps", "Steps where the filter's QP solver reported a failure "
                                                              "(its last iterate, clipped to the torque bounds, was applied)."),))
    solve_time_us: float = logged(
        0.0, unit="us",
        meaning=("The QP's solve time (0 where no QP ran): the process's CPU time in the compiled step, the wall "
                 "time in the Python one."))
    pair_rows: int = logged(0, dtype=int, meaning="Link-obstacle rows in the filter's QP.")
    dropped_rows: int = 0
    min_obstacle_distance: float = np.inf
    min_self_distance: float = logged(
        np.inf, unit="m", fill=np.inf,
        meaning="The smallest link-link ellipsoid distance the filter saw (inf where it checked none).")


_SCALAR_TYPES = {"bool": bool, "int": int, "float": float}
#: :class:`SafetyRecord`'s scalar fields and their types, in their order: the compiled step's
#: record slots (``control/_filter_kernel.py``), its record and its log are read by these names.
RECORD_SLOT_TYPES = {f.name: _SCALAR_TYPES[str(f.type)] for f in fields(SafetyRecord) if str(f.type) in _SCALAR_TYPES}
RECORD_SLOTS = tuple(RECORD_SLOT_TYPES)


def priority_weights(settings: SafetySettings) -> tuple[float, float, float]:
    """``(task, clearance, joint)`` weights: the task's quadratic, the slacks' linear (module docstring)."""
    w, step = settings.slack_weight, PRIORITY_STEP
    if settings.priority == "task":
        return w, w / step, w * step
    return w / step, w, w * step
