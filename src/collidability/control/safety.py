"""A torque-level safety filter around any nominal torque: one small QP per control step.

Not in the paper. The paper's law (``tau_nom = tau_R + Sat(tau_N)``) avoids obstacles only through
its null-space subtask and bounds nothing but torque; this layer makes clearance, self-clearance,
joint positions, joint speeds and torque hard, and stays out of the way when nothing is at risk.

Each step it solves, over the joint accelerations ``qddot`` (nv) and slacks ``s``,

.. math::

    \\min\\ (\\tau - \\tau_{nom})^T M^{-1} (\\tau - \\tau_{nom}) + \\sum w_k s_k^2
    = (\\ddot q - \\ddot q_{nom})^T M (\\ddot q - \\ddot q_{nom}) + \\sum w_k s_k^2,
    \\qquad \\tau = M \\ddot q + N,

subject to

- torque bounds, hard: ``-tau_max - N <= M qddot <= tau_max - N``;
- the task, ``J qddot = J qddot_nom`` (the nominal's own task acceleration, which is the paper's
  ``xddot_d + K_v edot + K_p e - Jdot v`` whenever its torque was feasible, Eq. 41), as a
  heavily weighted cost;
- joint speeds (first order, gain ``1 / (2 dt)``: ``v`` closes at most half its gap to the limit
  per step): ``(-v_max - v) / (2 dt) <= qddot <= (v_max - v) / (2 dt)``;
- joint positions (second-order exponential barrier on ``h = q_max - q`` and ``q - q_min``):
  ``-k^2 (q - q_min) - 2 k v <= qddot <= k^2 (q_max - q) - 2 k v``; one row per joint holds both,
  and where they conflict the speed row holds alone;
- clearance, for every link-obstacle and link-link pair near enough to matter (below): the
  exponential barrier ``hddot + 2 k hdot + k^2 h + s >= 0`` on ``h = d - margin``, with ``d`` the
  signed distance of the link ellipsoid to the obstacle sphere (or to the other ellipsoid).

Slack weights set the priority (``w = slack_weight``, each level :data:`PRIORITY_STEP` = 100
times the one below): with ``priority: task``, clearance ``w / 100``, task ``w``, joint limits
and link-link rows ``100 w`` (clearance gives way first); with ``priority: safety``, task
``w / 100``, clearance ``w``, joint limits and link-link rows ``100 w``. Slack costs are linear,
an exact penalty: a row's slack stays exactly 0 as long as keeping the row costs less than its
weight per unit of slack.

**Strict priority for safety.** The task's cost is quadratic, ``w_t |J (qddot - qddot_nom)|^2``,
so its marginal cost grows with how far the task is pushed off the nominal. A nominal at its
torque bounds can push hard enough that a clearance row gives way although some torque keeps
it (on the paper arm at about 50 m/s^2 off the task; for a row near the base, whose Jacobian is
small, sooner). No finite weight rules that out, so with ``priority: safety`` a step whose rows
gave way is solved lexicographically: a second QP without the task finds the least slack each
row needs; if the first solution gave way more than that, a third QP keeps the task's cost with
every slack capped at the second's. Then a row gives way only as far as no torque within the
bounds can keep it. The extra QPs run only on steps where some row gave way.

The task equality of the objective above holds up to ``O(1 / w_t)`` where it competes with a row.

**Barrier derivatives, link-obstacle** (exact: no curvature term is dropped). With ``c`` the
obstacle centre, ``v_o``, ``a_o`` its velocity and acceleration from its motion model, ``n``
the ellipsoid's outward unit normal at the witness point, ``(v_0, w)`` the link's spatial
velocity in the world frame (``v(x) = v_0 + w x x`` for a point x on the link) and
``u = v_o - v(c)`` (the obstacle's velocity relative to the link point it coincides with):

- ``hdot = n . u``;
- ``hddot = u^T H u + n . (a_o - a(c) - 2 w x u)``, where ``H`` is the Hessian of the
  point-ellipsoid distance (:func:`collidability.geometry.distance.point_distance_hessian`; it
  is the normal's rate of change, ``ndot``) and ``a(c) = J_c qddot + dJ v``-terms is the
  acceleration of the link point at ``c``.

**Barrier derivatives, link-link** (ellipsoid-ellipsoid distance and witness points ``p_a``,
``p_b`` from the compiled solver :func:`collidability.geometry._distance_kernel.ellipsoid_pair_distance`
in every driver, from coal's GJK in the Python reference; normal ``n`` from a to b): ``hdot = n . (v_b(p_b) - v_a(p_a))`` is exact,
and so is ``hddot``'s term in ``qddot``, ``n^T (J_b(p_b) - J_a(p_a)) qddot``. Its part at
``qddot = 0`` (``ndot . (v_b - v_a)``, the witness points' sliding, and the material points'
velocity-product accelerations) is not written out: it is a central difference of ``hdot`` along
the current joint velocity over +-``SELF_DRIFT_STEP`` (O(step^2); tests bound it against a
finite difference of the distance).

**Which pairs enter.** A link-obstacle pair enters when ``h <= activation_distance`` or when it is
on a collision course within ``horizon`` (``hdot < 0`` and ``h <= -hdot horizon``); a link-link
pair when the bounding spheres are within ``self_activation_distance``. At most ``max_pair_rows``
pairs enter, the most urgent first (smallest ``h + min(hdot, 0) horizon``). A link that no joint
moves (the fixed base) gets no rows: an obstacle that reaches it cannot be avoided.

**Transparency.** If ``qddot_nom`` already satisfies every row (and ``tau_nom`` the torque bounds),
the QP is not solved and ``tau = tau_nom`` exactly. Otherwise the ``active_set`` solver (the
default) solves it: Goldfarb and Idnani's dual active-set method compiled
(:mod:`collidability.control._qp_kernel`), started with the slacks at zero. Reference solvers:
quadprog (the same method) and proxsuite's dense solver (warm-started from the previous
solution). The filter never raises on an infeasible problem: the slacks absorb it, and the step
is flagged.

**Barriers.** Each kind of row is one module of :mod:`collidability.control.barriers` behind one
interface; the filter stacks the registered kinds, then a user's (``barriers=``), and the
record counts binding rows per kind in that order (:attr:`SafetyFilter.row_kinds`).

**One compiled step.** With the ``active_set`` solver and an arm of revolute, prismatic or
continuous joints, :meth:`SafetyFilter.filter` is one compiled call
(:func:`collidability.control._filter_kernel.filter_step`: rows, selection, transparency, the QP
and its lexicographic solve, the record), the same call the simulator's compiled loop and
``ReactiveController.compute`` make. The Python step (this module's methods, coal's link-link
distances, :class:`~collidability.control.safety_qp.SlotQP`) is its reference
(``backend="numpy"``, or a reference solver), and where two link ellipsoids overlap (whose
distance the compiled solver leaves to coal) the filter takes it for that step.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Sequence
from typing import NamedTuple

import numpy as np
import numpy.typing as npt

from .._kernel_cache import call_cached
from ..engines.chain import ChainDynamics, unsupported_reason
from ..errors import CollidabilityError
from ..geometry.distance import NEWTON_ITERATIONS
from ..geometry.ellipsoid import Ellipsoid
from ..measures.base import SceneSample
from ..obstacles import ObstacleSample
from ..robot import Robot
from ..state import RobotState
from . import _filter_kernel
from ._safety_kernel import point_kinematics
from .barrier_rows import BarrierRows, stack_rows
from .barriers import (
    BUILT_IN,
    SELF_DRIFT_STEP,
    SELF_KIND,
    SPEED_GAP_PER_STEP,
    TASK_KIND,
    TORQUE_KIND,
    Barrier,
    JointBoundBarrier,
    JointPositionBarrier,
    JointSpeedBarrier,
    LinkLinkBarrier,
    LinkObstacleBarrier,
    PointBounds,
    RowBarrier,
    TaskCostBarrier,
    TorqueBoundBarrier,
    check_user_barriers,
    checked_rows,
)
from .safety_qp import INFINITE_BOUND, SlotQP, slot_sizes, strict_safety
from .safety_settings import (  # noqa: F401 - ROW_KINDS, PRIORITY_STEP: this module's interface too
    PRIORITY_STEP,
    RECORD_SLOT_TYPES,
    ROW_KINDS,
    SLACK_TOLERANCE,
    SafetyRecord,
    SafetySettings,
    priority_weights,
)
from .self_collision import SelfCollisionPairs


class FilterConstants(NamedTuple):
    """What the compiled transparency test reads of a :class:`SafetyFilter` (its owner's bundle).

    Attributes:
        moving: (Lm,) indices, into ``links``, of the links that move (they get obstacle rows).
        support: (L, nv) which joints move each link (1.0 or 0.0).
        moving_support: (Lm, nv) the same rows for the moving links.
        moving_radii: (Lm, 3) their ellipsoids' semi-axes [m].
        position_limited: (nv,) joints with a position row.
        q_min, q_max: (nv,) the position rows' bounds, the margin taken in [rad or m].
        v_max: (nv,) the speed rows' bounds, ``speed_limit_scale`` taken [rad/s or m/s]; inf without one.
        idx_q: (nv,) each velocity coordinate's configuration index.
    """

    moving: np.ndarray
    support: np.ndarray
    moving_support: np.ndarray
    moving_radii: np.ndarray
    position_limited: np.ndarray
    q_min: np.ndarray
    q_max: np.ndarray
    v_max: np.ndarray
    idx_q: np.ndarray


class SafetyFilter:
    """The least, dynamically consistent change of a nominal torque that keeps the arm safe.

    Build it once per robot and control period ``dt`` [s]; call :meth:`filter` every step with
    the :class:`RobotState` (updated at the step's q, v), the obstacle sample and the nominal
    torque. State kept between calls: the QP's last solution (its warm start), cleared by
    :meth:`reset`. See the module docstring for the QP.

    The rows come from barriers (:mod:`collidability.control.barriers`): the built-in kinds
    (:data:`~collidability.control.barriers.BUILT_IN`), then ``barriers``, rows of the user's
    (each a :class:`~collidability.control.barriers.RowBarrier`, such as
    :class:`~collidability.control.barriers.PointBounds`). A user's rows are computed in Python
    every step and enter the compiled step beside the built-in ones; in the simulator they hand
    each step's filter to Python (the rest of the step stays compiled).

    Args:
        robot: the arm.
        ellipsoids: one ellipsoid per link, in link frames (:func:`fit_link_ellipsoids`).
        settings: :class:`SafetySettings`.
        dt: control period [s] (the joint-speed rows' gain is ``1 / (2 dt)``).
        reference_qs: poses at which overlapping link pairs are excluded from self-collision,
            besides the neutral pose (give the start pose).
        torque_limits: (nv,) [N m]; the robot's by default.
        backend: ``numba`` (compiled link-obstacle rows) or ``numpy`` (their reference).
        barriers: the user's row barriers, stacked after the built-in ones.
    """

    def __init__(self, robot: Robot, ellipsoids: dict[str, Ellipsoid], settings: SafetySettings | None = None,
                 dt: float = 1e-3, reference_qs: tuple = (), torque_limits: npt.ArrayLike | None = None,
                 backend: str = "numba", barriers: Sequence[Barrier] = ()) -> None:
        if not (np.isfinite(dt) and dt > 0):
            raise CollidabilityError(f"safety filter: dt must be > 0 s, got {dt}")
        self.robot = robot
        self.settings = settings = settings or SafetySettings()
        self.dt = float(dt)
        nv = robot.nv
        self.torque_limits = np.broadcast_to(np.asarray(
            robot.torque_limits if torque_limits is None else torque_limits, dtype=float), (nv,)).copy()
        self.self_pairs = SelfCollisionPairs(robot, ellipsoids, settings.self_clearance_margin, reference_qs)
        if not settings.self_collision:
            self.self_pairs.first = self.self_pairs.first[:0]
            self.self_pairs.second = self.self_pairs.second[:0]
        links = self.self_pairs.links
        self.links = links
        self._moving = np.flatnonzero(links.joint_ids != 0)  # links that can get obstacle rows
        self._support = np.ascontiguousarray(links.support)  # (L, nv)
        self._moving_support = np.ascontiguousarray(self._support[self._moving])
        self._moving_radii = np.ascontiguousarray(links.radii[self._moving])
        if backend not in ("numba", "numpy"):
            raise CollidabilityError(f"safety filter: backend must be 'numba' or 'numpy', got {backend!r}")
        self.backend = backend

        built_in = tuple(kind() for kind in BUILT_IN)
        user = tuple(barriers)
        check_user_barriers(user, tuple(b.kind for b in built_in))
        self.barriers: tuple[Barrier, ...] = built_in + user
        for barrier in self.barriers:
            barrier.bind(self)
        self.user_barriers = user
        self.row_kinds: tuple[str, ...] = tuple(b.kind for b in self.barriers)
        self._rows = tuple((i, b) for i, b in enumerate(self.barriers) if isinstance(b, RowBarrier))
        self._joint_bounds = tuple((i, b) for i, b in enumerate(self.barriers) if isinstance(b, JointBoundBarrier))
        self._torque = next(b for b in self.barriers if isinstance(b, TorqueBoundBarrier))
        self._task = next(b for b in self.barriers if isinstance(b, TaskCostBarrier))
        self._obstacle = next(b for b in built_in if isinstance(b, LinkObstacleBarrier))
        self._self = next(b for b in built_in if isinstance(b, LinkLinkBarrier))
        self._position = next(b for b in built_in if isinstance(b, JointPositionBarrier))
        self._speed = next(b for b in built_in if isinstance(b, JointSpeedBarrier))

        self.n_rows = settings.max_pair_rows
        # linear (exact-penalty) weights of the clearance and joint slacks; the task's is quadratic
        self._task_weight, self._pair_weight, self._joint_weight = priority_weights(settings)
        self._level_weights = {"clearance": self._pair_weight, "limit": self._joint_weight}
        self._no_points = _filter_kernel.PointBoundArrays.empty(robot.nv)
        # a user's barriers whose rows the compiled step computes itself: every one a PointBounds
        # (a subclass may compute its rows otherwise: it runs in Python)
        bounds = [(i, b, self._level_weights[b.level]) for i, b in enumerate(self.barriers)
                  if b in user and isinstance(b, PointBounds) and type(b) is PointBounds]
        self._point_bounds = bounds if bounds and len(bounds) == len(user) else None
        # the compiled step (_filter_kernel.filter_step): the chain for the link-link rows' drift
        self._chain = ChainDynamics(robot.model) if unsupported_reason(robot.model) is None else None
        self._kernel_arrays: dict[tuple[int, int, int], _filter_kernel.FilterBundles] = {}  # per (sphere, half-space, primitive) count
        self._filter_runners: dict[tuple[int, int, int], Callable] = {}  # filter_step's overload, per count
        self._kernel_qp: tuple | None = None
        self._qps: dict[int, SlotQP] = {}  # one warm-started QP per number of pair slots
        self._strict_qps: dict[int, SlotQP] = {}  # and one for the lexicographic solve's stages
        self._last: SlotQP | None = None
        self._min_obstacle_distance = self._min_self_distance = np.inf

    @property
    def excluded_self_pairs(self):
        """The link pairs left out of self-collision, with the reason (:class:`ExcludedPair`)."""
        return self.self_pairs.excluded

    @property
    def min_obstacle_distance(self) -> float:
        """The smallest link-obstacle distance the last step's rows saw [m] (``inf``: none)."""
        return self._min_obstacle_distance

    def reset(self) -> None:
        """Forget the warm start (new QP objects at the next solve)."""
        self._qps.clear()
        self._strict_qps.clear()
        self._last = None
        self._kernel_qp = None

    @property
    def compiled(self) -> bool:
        """Whether :meth:`filter` runs the compiled step (:func:`collidability.control._filter_kernel.filter_step`):
        the numba backend, the ``active_set`` solver and a chain the kernels take (revolute,
        prismatic and continuous joints). Otherwise it runs the Python step (coal's link-link
        distances, :class:`SlotQP`)."""
        return self.backend == "numba" and self.settings.solver == "active_set" and self._chain is not None

    @property
    def kernel_params(self) -> np.ndarray:
        """The settings as the compiled step reads them: ``(clearance margin, barrier gain,
        activation distance, horizon, max pair rows, self activation distance, joint-limit gain,
        speed gain SPEED_GAP_PER_STEP / dt, link-link margin, drift step, unused, task weight,
        clearance weight, joint weight, safety first, Newton iterations)``."""
        s = self.settings
        return np.array([s.clearance_margin, s.barrier_gain, s.activation_distance, s.horizon, self.n_rows,
                         s.self_activation_distance, s.joint_limit_gain, SPEED_GAP_PER_STEP / self.dt,
                         s.self_clearance_margin, SELF_DRIFT_STEP, 0.0, self._task_weight, self._pair_weight,
                         self._joint_weight, float(s.priority == "safety"), float(NEWTON_ITERATIONS)])

    def kernel_bundles(self, obstacle_count: int, half_space_count: int = 0,
                       primitive_count: int = 0) -> _filter_kernel.FilterBundles:
        """The compiled step's bundles and buffers (:class:`~collidability.control._filter_kernel.FilterBundles`)
        for ``obstacle_count`` spheres, ``half_space_count`` half-spaces and ``primitive_count``
        primitives (made once per set of counts; see
        :func:`collidability.control._filter_kernel.filter_step`). Its ``user`` rows hold no row:
        :meth:`filter` hands each step's user rows over."""
        counts = (obstacle_count, half_space_count, primitive_count)
        entry = self._kernel_arrays.get(counts)
        if entry is None:
            if self._chain is None:
                raise CollidabilityError(f"the compiled safety filter needs a chain of revolute, prismatic or "
                                         f"continuous joints: {unsupported_reason(self.robot.model)}")
            links, c, nv, K = self.links, self.constants, self.robot.nv, obstacle_count
            L, Lm = len(links), len(c.moving)
            fk = _filter_kernel
            pairs = fk.SelfPairs(self.self_pairs.first.astype(np.int64), self.self_pairs.second.astype(np.int64))
            P = Lm * (K + half_space_count + primitive_count) + len(pairs.first)
            entry = self._kernel_arrays[counts] = fk.FilterBundles(
                links=fk.FilterLinks(links.joint_ids.astype(np.int64), np.ascontiguousarray(links.center_joint),
                                     np.ascontiguousarray(links.rotation_joint), np.ascontiguousarray(links.radii),
                                     np.ascontiguousarray(c.support, dtype=float), c.moving.astype(np.int64),
                                     c.moving_support, c.moving_radii),
                joints=fk.JointLimits(c.position_limited, c.q_min, c.q_max, c.v_max, c.idx_q.astype(np.int64),
                                      self.torque_limits),
                pairs=pairs,
                user=point_bounds_rows(self._point_bounds, nv) if self._point_bounds else fk.UserRows.empty(nv),
                chain=fk.FilterChain(self._chain.model_int, self._chain.model_float, self._chain.work),
                params=self.kernel_params, rows=fk.FilterRows.zeros(L, Lm, K, P, nv),
                qp=fk.QPBuffers.zeros(2 * nv + self.n_rows, 4 * nv + 2 * self.n_rows),
                record=np.zeros(fk.RECORD_SIZE), active_rows=np.zeros(len(self.row_kinds), np.int64),
                filtered=np.zeros(nv), shared=fk.SharedPairs.none(Lm))
        return entry

    # ---- rows -------------------------------------------------------------------------------

    @property
    def constants(self) -> FilterConstants:
        """The filter's per-link and per-joint constants (:class:`FilterConstants`)."""
        position = self._position
        return FilterConstants(self._moving, self._support, self._moving_support, self._moving_radii,
                               position.limited, position.q_min, position.q_max, self._speed.v_max, position.idx_q)

    def point_kinematics(self, state: RobotState, link_index: np.ndarray, points: np.ndarray):
        """For links (P,) and world points (P, 3) fixed to them: velocity (P, 3), drift
        acceleration at ``qddot = 0`` (P, 3), Jacobian (P, 3, nv), angular velocity (P, 3).
        Compiled (:func:`collidability.control._safety_kernel.point_kinematics`), or with
        ``backend="numpy"`` :func:`collidability.control._safety_numpy.point_kinematics`."""
        if self.backend == "numpy":
            from ._safety_numpy import point_kinematics as reference_point_kinematics

            return reference_point_kinematics(self, state, link_index, points)
        P, nv = len(link_index), self.robot.nv
        masks = np.ascontiguousarray(self._support[link_index])
        velocity, drift, jac = np.empty((P, 3)), np.empty((P, 3)), np.empty((P, 3, nv))
        point_kinematics(state.joint_jacobians, state.joint_jacobians_dot, state.v, masks,
                         np.ascontiguousarray(points, dtype=float), velocity, drift, jac)
        omega = (state.joint_jacobians[3:] @ (masks * state.v).T).T
        return velocity, drift, jac, omega

    def obstacle_rows(self, state: RobotState, scene: SceneSample, select: bool = True,
                      update_links: bool = True) -> BarrierRows:
        """Barrier rows of the link-sphere pairs that enter (all moving pairs with ``select=False``):
        :meth:`LinkObstacleBarrier.sphere_rows <collidability.control.barriers.LinkObstacleBarrier.sphere_rows>`."""
        if update_links:  # ``filter`` places the links once per step for every kind of row
            self.links.update(state)
        rows = self._obstacle.sphere_rows(state, scene, select)
        self._min_obstacle_distance = self._obstacle.least_distance
        return rows

    def self_rows(self, state: RobotState, select: bool = True, update_links: bool = True) -> BarrierRows:
        """Barrier rows of the link-link pairs that enter (every checked pair with ``select=False``):
        :meth:`LinkLinkBarrier.rows <collidability.control.barriers.LinkLinkBarrier.rows>`."""
        if update_links:
            self.links.update(state)
        rows = self._self.rows(state, None, select)
        rows.kind[:] = SELF_KIND
        self._min_self_distance = self._self.least_distance
        return rows

    def joint_bounds(self, state: RobotState) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """``(speed_lo, speed_hi, position_lo, position_hi)`` (nv each) on qddot [rad/s^2 or m/s^2]."""
        return (*self._speed.bounds(state), *self._position.bounds(state))

    def _stacked_rows(self, entries: tuple, state: RobotState, scene: SceneSample) -> tuple[BarrierRows, np.ndarray]:
        """The rows of the row barriers ``entries`` (``(kind index, barrier)``), stacked, each
        row's ``kind`` its barrier's index, and each row's slack weight (its level's). A user's
        rows are checked."""
        nv = self.robot.nv
        blocks, weights = [], []
        for index, barrier in entries:
            rows = barrier.rows(state, scene)
            if barrier in self.user_barriers:
                rows = checked_rows(barrier, rows, nv)
            rows.kind = np.full(len(rows.lower), index, dtype=np.int64)
            blocks.append(rows)
            weights.append(np.full(len(rows.lower), self._level_weights[barrier.level]))
        return stack_rows(*blocks), np.concatenate(weights)

    @property
    def user_rows_in_python(self) -> bool:
        """Whether a user's barrier's rows are computed in Python at each step (and the simulator's
        compiled loop hands each step's filter to Python): any barrier but
        :class:`~collidability.control.barriers.PointBounds`, whose rows the compiled step computes."""
        return bool(self.user_barriers) and self._point_bounds is None

    def regions(self) -> list[tuple[np.ndarray, np.ndarray]]:
        """Every barrier's world-frame boxes ``(lower, upper)`` [m] (:meth:`Barrier.regions`): what
        the playback and the plots draw of the filter (``controller.safety.workspace``'s box)."""
        return [region for barrier in self.barriers for region in barrier.regions()]

    def user_rows(self, state: RobotState, scene: SceneSample) -> _filter_kernel.UserRows:
        """The user barriers' rows at ``state``, stacked, as the compiled step reads them
        (:class:`~collidability.control._filter_kernel.UserRows`, no point bound in its ``points``;
        none at all without a barrier)."""
        if not self.user_barriers:
            return _filter_kernel.UserRows.empty(self.robot.nv)
        rows, weights = self._stacked_rows(self._rows[len(self._rows) - len(self.user_barriers):], state, scene)
        return _filter_kernel.UserRows(
            np.ascontiguousarray(rows.jacobian, dtype=float), np.ascontiguousarray(rows.lower, dtype=float),
            np.ascontiguousarray(rows.h, dtype=float), np.ascontiguousarray(rows.hdot, dtype=float),
            np.ascontiguousarray(weights, dtype=float), np.ascontiguousarray(rows.kind, dtype=np.int64),
            self._no_points)

    # ---- the filter -------------------------------------------------------------------------

    def filter(self, state: RobotState, scene: SceneSample, tau_nominal: npt.ArrayLike,
               keep_task: bool = True) -> SafetyRecord:
        """The filtered torque for the state's (q, v), the obstacles of ``scene`` and ``tau_nominal``.

        ``keep_task=False`` drops the task rows (a nominal torque with no task, such as holding
        still): then only safety and the least change of the nominal count.
        """
        tau_nom = np.asarray(tau_nominal, dtype=float)
        if self.compiled:
            record = self._filter_compiled(state, scene, tau_nom, keep_task)
            if record is not None:
                return record
        s = self.settings
        nv = self.robot.nv
        M, N = state.M, state.N
        a_nom = np.linalg.solve(M, tau_nom - N)
        self.links.update(state)  # once per step, for every kind of row
        stacked, row_weights = self._stacked_rows(self._rows, state, scene)
        self._min_obstacle_distance = self._obstacle.least_distance
        self._min_self_distance = self._self.least_distance
        joint_bounds = self._joint_bound_values(state)
        joint_lo, joint_hi = self.joint_interval(state, joint_bounds)
        record = SafetyRecord(tau_nom.copy(), tau_nom.copy(), active_rows=np.zeros(len(self.row_kinds), dtype=int),
                              min_obstacle_distance=self._min_obstacle_distance,
                              min_self_distance=self._min_self_distance)

        jac, lower, row_kinds = stacked.jacobian, stacked.lower, stacked.kind
        if len(lower) > self.n_rows:  # the most urgent first
            urgency = stacked.h + np.minimum(stacked.hdot, 0) * s.horizon
            keep = np.argsort(urgency, kind="stable")[: self.n_rows]
            record.dropped_rows = len(lower) - self.n_rows
            jac, lower, row_weights, row_kinds = jac[keep], lower[keep], row_weights[keep], row_kinds[keep]
        P = len(lower)
        record.pair_rows = P
        tol = 1e-12
        limit = self._torque.bounds(state)
        if (np.all(np.abs(tau_nom) <= limit * (1 + tol)) and np.all(a_nom >= joint_lo - tol)
                and np.all(a_nom <= joint_hi + tol) and (P == 0 or np.all(jac @ a_nom >= lower - tol))):
            return record  # transparent: the nominal keeps every row
        record.intervened = True
        start = time.perf_counter()
        # proxsuite warm-starts, so it keeps one QP per slot count; the active-set solvers solve from
        # scratch, so their QP has exactly the rows that entered
        slots = P if s.solver != "proxsuite" else next(size for size in slot_sizes(self.n_rows) if size >= P)
        qp = self._slot_qp(self._qps, slots)
        task_jacobian = self._task.jacobian(state) if keep_task else None
        problem = (M, N, tau_nom, a_nom, task_jacobian, self._task_weight, limit, joint_lo, joint_hi, jac, lower,
                   row_weights)
        x, failed = qp.solve(*problem)
        if (task_jacobian is not None and s.priority == "safety" and not failed
                and np.abs(x[nv: 2 * nv + P]).max(initial=0.0) > SLACK_TOLERANCE):
            strict_qp = self._slot_qp(self._strict_qps, slots)  # its own warm start: its problems differ
            x, failed, strict = strict_safety(strict_qp, problem, x)
            if strict:
                qp = strict_qp  # the QP that solved x (row values and qp_problem read it)
        self._last = qp
        self._kernel_qp = None
        record.solve_time_us = (time.perf_counter() - start) * 1e6
        record.solver_failed = failed
        qddot = x[:nv]
        record.tau = np.clip(M @ qddot + N, -limit, limit)  # the bound exactly (the solver's tolerance aside)
        slack = x[nv: 2 * nv + P]  # the joint slacks, then the pair rows' in use
        record.max_slack = float(np.abs(slack).max()) if slack.size else 0.0
        if task_jacobian is not None and task_jacobian.size:
            record.task_slack = float(np.abs(task_jacobian @ (qddot - a_nom)).max())
        record.infeasible = record.max_slack > SLACK_TOLERANCE
        torque_binding, joint_binding, pair_binding = qp.row_values(x)
        counts = record.active_rows
        np.add.at(counts, row_kinds[pair_binding[:P]], 1)
        # a binding joint row counts for the kind whose bound qddot sits at (speed first, as it holds alone)
        by_bound = sorted(joint_bounds, key=lambda entry: not entry[1])  # those that hold alone first
        counted = np.zeros(nv, bool)
        for index, _, (lo, hi) in by_bound[:-1]:
            nearest = np.where(np.abs(qddot - lo) < np.abs(qddot - hi), lo, hi)
            at = joint_binding & ~counted & np.isclose(qddot, nearest, rtol=0.0, atol=1e-9)
            counts[index] += int(np.sum(at))
            counted |= at
        counts[by_bound[-1][0]] += int(np.sum(joint_binding & ~counted))
        counts[TORQUE_KIND] = int(np.sum(torque_binding))
        counts[TASK_KIND] = int(record.task_slack > SLACK_TOLERANCE)
        return record

    def _filter_compiled(self, state: RobotState, scene: SceneSample, tau_nom: np.ndarray,
                         keep_task: bool) -> SafetyRecord | None:
        """:meth:`filter` by the compiled step; ``None`` where a link-link pair overlaps (coal's case)."""
        bundles = self.kernel_bundles(len(scene.spheres.radii), len(scene.half_spaces.offsets),
                                      len(scene.primitives.indices))
        user, qp, out, active, tau = bundles.user, bundles.qp, bundles.record, bundles.active_rows, bundles.filtered
        if self.user_rows_in_python:
            user = self.user_rows(state, scene)
        scene_arrays = kernel_scene(scene.obstacles)
        state_arrays = (state.M, state.N, state.q, state.v, state.joint_jacobians, state.joint_jacobians_dot,
                        state.joint_poses, self._task.jacobian(state))
        arguments = (state_arrays, scene_arrays, bundles.links, bundles.joints, bundles.pairs, user, bundles.chain,
                     bundles.params, tau_nom, bool(keep_task), True, bundles.rows, qp, tau, out, active,
                     bundles.shared)
        # numba types the nested tuples at every call through its dispatcher (about half the call);
        # the overload itself is safe while every argument keeps its type: the scene's and the
        # user's arrays are packed contiguous here, the filter's own are fixed, the state's checked
        counts = (len(scene.spheres.radii), len(scene.half_spaces.offsets), len(scene.primitives.indices))
        plain = all(a.dtype == np.float64 and a.flags.c_contiguous for a in (*state_arrays, tau_nom))
        status = call_cached(_filter_kernel.filter_step, self._filter_runners, counts, arguments) if plain \
            else _filter_kernel.filter_step(*arguments)
        self._min_obstacle_distance = float(out[_filter_kernel.MIN_OBSTACLE_DISTANCE])
        self._min_self_distance = float(out[_filter_kernel.MIN_SELF_DISTANCE])
        if status == _filter_kernel.NEEDS_PYTHON:
            return None
        if status == _filter_kernel.FILTERED:
            self._kernel_qp = qp
            self._last = None
        return record_from_kernel(tau_nom, tau, out, active)

    def _slot_qp(self, qps: dict[int, SlotQP], slots: int) -> SlotQP:
        """The QP of ``qps`` with ``slots`` pair rows, made on first use."""
        qp = qps.get(slots)
        if qp is None:
            s = self.settings
            qp = qps[slots] = SlotQP(self.robot.nv, slots, self._joint_weight, s.solver, s.solver_tolerance)
        return qp

    def _joint_bound_values(self, state: RobotState) -> list[tuple[int, bool, tuple[np.ndarray, np.ndarray]]]:
        """``(kind index, holds alone, (lo, hi))`` of each joint-bound barrier at ``state``."""
        return [(index, barrier.holds_alone, barrier.bounds(state))  # type: ignore[attr-defined]
                for index, barrier in self._joint_bounds]

    def joint_interval(self, state: RobotState, joint_bounds: list | None = None) -> tuple[np.ndarray, np.ndarray]:
        """(nv,) lower and upper bounds on qddot from the joint-bound barriers together
        (``joint_bounds``: their values at ``state``, when already computed).

        Where they conflict (the position barrier asks to brake harder than the speed row
        allows, or the reverse), the barriers that hold alone (speed, the hard limit) hold by
        themselves.
        """
        nv = self.robot.nv
        lo, hi = np.full(nv, -INFINITE_BOUND), np.full(nv, INFINITE_BOUND)
        alone_lo, alone_hi = lo.copy(), hi.copy()
        for _, holds_alone, (b_lo, b_hi) in joint_bounds if joint_bounds is not None else self._joint_bound_values(state):
            lo, hi = np.maximum(lo, b_lo), np.minimum(hi, b_hi)
            if holds_alone:
                alone_lo, alone_hi = np.maximum(alone_lo, b_lo), np.minimum(alone_hi, b_hi)
        conflict = lo > hi
        if conflict.any():
            lo, hi = np.where(conflict, alone_lo, lo), np.where(conflict, alone_hi, hi)
        return lo, hi

    def qp_problem(self) -> tuple[np.ndarray, ...]:
        """``(H, g, C, l, u, x, z)`` of the last solved QP, for KKT checks: ``H x + g + C^T z = 0``,
        ``z_i > 0`` only where row i is at ``u_i``, ``z_i < 0`` only where it is at ``l_i``."""
        if self._kernel_qp is not None and self._last is None:
            H, g, C, lower, upper, x, z, sizes = self._kernel_qp
            n, n_in = int(sizes[0]), int(sizes[1])
            return (H[:n, :n].copy(), g[:n].copy(), C[:n_in, :n].copy(), lower[:n_in].copy(), upper[:n_in].copy(),
                    x[:n].copy(), z[:n_in].copy())
        qp = self._last
        if qp is None or qp.x is None:
            raise CollidabilityError("no QP has been solved since the last reset")
        return qp.H.copy(), qp.g.copy(), qp.C.copy(), qp.l.copy(), qp.u.copy(), qp.x.copy(), qp.z.copy()


def point_bounds_rows(barriers: Sequence[tuple[int, PointBounds, float]], nv: int) -> _filter_kernel.UserRows:
    """The compiled step's ``user_rows`` bundle that computes the rows of ``barriers``
    (``(kind index, bound barrier, slack weight)``) itself: buffers for every bound, and its
    ``points``."""
    joints, local, masks, row_point, axes, signs, bounds, margins, weights, kinds = ([] for _ in range(10))
    for b, (index, barrier, weight) in enumerate(barriers):
        joint, point, mask, axis, sign, bound = barrier.kernel_rows()
        joints.append(joint)
        local.append(point)
        masks.append(mask)
        row_point += [b] * len(axis)
        axes += list(axis)
        signs += list(sign)
        bounds += list(bound)
        margins += [barrier.margin] * len(axis)
        weights += [weight] * len(axis)
        kinds += [index] * len(axis)
    B, R = len(joints), len(axes)
    points = _filter_kernel.PointBoundArrays(
        np.array(joints, dtype=np.int64), np.array(local, dtype=float).reshape(B, 3),
        np.ascontiguousarray(np.array(masks, dtype=float).reshape(B, nv)), np.array(row_point, dtype=np.int64),
        np.array(axes, dtype=np.int64), np.array(signs, dtype=float), np.array(bounds, dtype=float),
        np.array(margins, dtype=float), np.array(weights, dtype=float), np.array(kinds, dtype=np.int64),
        np.zeros((B, 3)), np.zeros((B, 3)), np.zeros((B, 3)), np.zeros((B, 3, nv)))
    return _filter_kernel.UserRows(np.zeros((R, nv)), np.zeros(R), np.zeros(R), np.zeros(R), np.zeros(R),
                                   np.zeros(R, np.int64), points)


def kernel_scene(obstacles: ObstacleSample) -> tuple:
    """The compiled step's scene bundle of a sample: ``(spheres, half_spaces, primitives)``, each
    a tuple of contiguous arrays (:func:`collidability.control._filter_kernel.filter_step`)."""
    spheres, planes, boxes = obstacles.spheres, obstacles.half_spaces, obstacles.primitives

    def packed(*arrays):
        return tuple(np.ascontiguousarray(a, dtype=float) for a in arrays)

    return (packed(spheres.positions, spheres.velocities, spheres.accelerations, spheres.radii),
            packed(planes.normals, planes.offsets, planes.velocities, planes.accelerations),
            (np.ascontiguousarray(boxes.kinds, dtype=np.int64),
             *packed(boxes.sizes, boxes.positions, boxes.frames, boxes.velocities, boxes.accelerations,
                     boxes.bounding, boxes.angular_velocities)))


def record_from_kernel(tau_nominal: np.ndarray, tau: np.ndarray, out: np.ndarray, active: np.ndarray) -> SafetyRecord:
    """The :class:`SafetyRecord` of the compiled step's outputs (its ``record``, whose slots are
    :data:`~collidability.control.safety_settings.RECORD_SLOTS`, and ``active_rows``)."""
    return SafetyRecord(tau.copy(), tau_nominal.copy(), active_rows=active.astype(int),
                        **{name: kind(out[slot]) for slot, (name, kind) in enumerate(RECORD_SLOT_TYPES.items())})
