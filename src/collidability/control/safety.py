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
``p_b`` from coal's GJK, normal ``n`` from a to b): ``hdot = n . (v_b(p_b) - v_a(p_a))`` is exact,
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
the QP is not solved and ``tau = tau_nom`` exactly. Otherwise quadprog solves it (or
proxsuite's dense solver, warm-started from the previous solution). The filter never raises on an infeasible problem: the
slacks absorb it, and the step is flagged.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from typing import Any, Literal

import numpy as np
import numpy.typing as npt
import pinocchio as pin

from ..errors import CollidabilityError
from ..geometry.distance import NEWTON_ITERATIONS
from ..geometry.ellipsoid import Ellipsoid
from ..measures.base import SceneSample
from ..robot import Robot
from ..state import RobotState
from ._safety_kernel import obstacle_barrier_rows, pair_rates, point_kinematics
from .self_collision import SelfCollisionPairs

ROW_KINDS = ("obstacle", "self", "position", "velocity", "torque", "task")
SELF_DRIFT_STEP = 1e-3  # [s] the central difference of link-link hdot
SLACK_CURVATURE = 1.0  # the slacks' small quadratic cost (their weight is linear)
# The speed rows close at most this share of the gap to the limit per control step: with 1 (reach
# the limit in one step), RK4 at dt = 2 ms overshot a Panda joint by 8e-4 of its limit.
SPEED_GAP_PER_STEP = 0.5
_INF = 1e20  # proxsuite's infinite bound
_ACTIVE_TOL = 1e-7
SLACK_TOLERANCE = 1e-6  # a safety slack above this [row units] flags the step infeasible
PRIORITY_STEP = 100.0  # each priority level's slack weight over the one below (module docstring)
# quadprog's margin on the lexicographic solve's slack caps [row units]: with caps exactly at the
# least slack it found them "inconsistent" on some steps; proxsuite takes them exactly
CAP_MARGIN = 1e-9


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
        solver: ``quadprog`` (Goldfarb-Idnani dual active set: exact, and on the filter's own
            problems as fast as warm-started proxsuite, ``benchmarks/bench_safety_qp.py``) or
            ``proxsuite`` (dense, warm-started from the previous step; it can run out of
            iterations on the problems' LP-like slack terms, and such a step is flagged).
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
    solver: Literal["quadprog", "proxsuite"] = "quadprog"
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
        if self.solver not in ("quadprog", "proxsuite"):
            raise CollidabilityError(f"safety.solver must be 'quadprog' or 'proxsuite', got {self.solver!r}")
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
    """

    tau: np.ndarray
    tau_nominal: np.ndarray
    intervened: bool = False
    active_rows: np.ndarray = field(default_factory=lambda: np.zeros(len(ROW_KINDS), dtype=int))
    max_slack: float = 0.0
    task_slack: float = 0.0
    infeasible: bool = False
    solver_failed: bool = False
    solve_time_us: float = 0.0
    pair_rows: int = 0
    dropped_rows: int = 0
    min_obstacle_distance: float = np.inf
    min_self_distance: float = np.inf


@dataclass
class BarrierRows:
    """Clearance rows ``jacobian qddot >= lower``, with their barrier values (world frame).

    Attributes:
        jacobian: (P, nv); lower: (P,); h, hdot: (P,) [m], [m/s]; drift: (P,) ``hddot`` at
        ``qddot = 0`` [m/s^2]; kind: (P,) 0 link-obstacle, 1 link-link; pairs: (P, 2) indices
        (link, obstacle) or (pair index, -1).
    """

    jacobian: np.ndarray
    lower: np.ndarray
    h: np.ndarray
    hdot: np.ndarray
    drift: np.ndarray
    kind: np.ndarray
    pairs: np.ndarray


class SafetyFilter:
    """The least, dynamically consistent change of a nominal torque that keeps the arm safe.

    Build it once per robot and control period ``dt`` [s]; call :meth:`filter` every step with
    the :class:`RobotState` (updated at the step's q, v), the obstacle sample and the nominal
    torque. State kept between calls: the QP's last solution (its warm start), cleared by
    :meth:`reset`. See the module docstring for the QP.

    Args:
        robot: the arm.
        ellipsoids: one ellipsoid per link, in link frames (:func:`fit_link_ellipsoids`).
        settings: :class:`SafetySettings`.
        dt: control period [s] (the joint-speed rows' gain is ``1 / (2 dt)``).
        reference_qs: poses at which overlapping link pairs are excluded from self-collision,
            besides the neutral pose (give the start pose).
        torque_limits: (nv,) [N m]; the robot's by default.
        backend: ``numba`` (compiled link-obstacle rows) or ``numpy`` (their reference).
    """

    def __init__(self, robot: Robot, ellipsoids: dict[str, Ellipsoid], settings: SafetySettings | None = None,
                 dt: float = 1e-3, reference_qs: tuple = (), torque_limits: npt.ArrayLike | None = None,
                 backend: str = "numba") -> None:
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
        self._row_buffers: tuple | None = None
        if backend not in ("numba", "numpy"):
            raise CollidabilityError(f"safety filter: backend must be 'numba' or 'numpy', got {backend!r}")
        self.backend = backend
        self._shift_data = robot.model.createData()

        model = robot.model
        lower, upper = np.asarray(model.lowerPositionLimit, float), np.asarray(model.upperPositionLimit, float)
        self._position_limited = np.zeros(nv, bool)
        self._q_min = np.full(nv, -np.inf)
        self._q_max = np.full(nv, np.inf)
        speed = np.asarray(model.velocityLimit, float)
        self._v_max = np.where(np.isfinite(speed) & (speed > 0), speed * settings.speed_limit_scale, np.inf)
        if settings.joint_limits:
            for jid in range(1, model.njoints):
                joint = model.joints[jid]
                if joint.nq != 1:  # continuous joints (cos, sin): no position limit
                    continue
                lo, hi = lower[joint.idx_q], upper[joint.idx_q]
                if np.isfinite(lo) and np.isfinite(hi) and hi > lo:
                    self._position_limited[joint.idx_v] = True
                    self._q_min[joint.idx_v] = lo + settings.joint_limit_margin
                    self._q_max[joint.idx_v] = hi - settings.joint_limit_margin
        else:
            self._v_max[:] = np.inf
        self._idx_q = np.zeros(nv, dtype=int)
        for jid in range(1, model.njoints):
            joint = model.joints[jid]
            self._idx_q[joint.idx_v] = joint.idx_q

        self.n_rows = settings.max_pair_rows
        # linear (exact-penalty) weights of the clearance and joint slacks; the task's is quadratic
        self._task_weight, self._pair_weight, self._joint_weight = priority_weights(settings)
        self._qps: dict[int, _SlotQP] = {}  # one warm-started QP per number of pair slots
        self._strict_qps: dict[int, _SlotQP] = {}  # and one for the lexicographic solve's stages
        self._last: _SlotQP | None = None
        self._min_obstacle_distance = self._min_self_distance = np.inf

    @property
    def excluded_self_pairs(self):
        """The link pairs left out of self-collision, with the reason (:class:`ExcludedPair`)."""
        return self.self_pairs.excluded

    def reset(self) -> None:
        """Forget the warm start (new QP objects at the next solve)."""
        self._qps.clear()
        self._strict_qps.clear()
        self._last = None

    # ---- rows -------------------------------------------------------------------------------

    def _point_kinematics(self, state: RobotState, link_index: np.ndarray, points: np.ndarray):
        """For links (P,) and world points (P, 3) fixed to them: velocity (P, 3), drift
        acceleration at ``qddot = 0`` (P, 3), Jacobian (P, 3, nv), angular velocity (P, 3).
        Compiled (:func:`collidability.control._safety_kernel.point_kinematics`), or with
        ``backend="numpy"`` :func:`collidability.reference.safety.point_kinematics`."""
        if self.backend == "numpy":
            from ..reference.safety import point_kinematics as reference_point_kinematics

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
        """Barrier rows of the link-obstacle pairs that enter (all moving pairs with ``select=False``).

        The compiled kernel (:func:`collidability.control._safety_kernel.obstacle_barrier_rows`);
        :func:`collidability.reference.safety.obstacle_rows` is the numpy version it is tested
        against, and what ``backend="numpy"`` runs.
        """
        if self.backend == "numpy":
            from ..reference.safety import obstacle_rows as reference_obstacle_rows

            return reference_obstacle_rows(self, state, scene, select, update_links)
        s = self.settings
        links, moving = self.links, self._moving
        K, Lm, nv = len(scene.obstacle_radii), len(self._moving), self.robot.nv
        if update_links:  # ``filter`` places the links once per step for both kinds of rows
            links.update(state)
        self._min_obstacle_distance = np.inf
        if K == 0 or Lm == 0:
            return _empty_rows(nv)
        buffers = self._row_buffers
        if buffers is None or buffers[1].shape != (Lm, K):
            P = Lm * K
            buffers = self._row_buffers = (
                np.zeros((Lm, K), dtype=np.bool_), np.zeros((Lm, K)), np.zeros((Lm, K, 3)), np.zeros((Lm, K, 3)),
                np.zeros((P, nv)), np.zeros(P), np.zeros(P), np.zeros(P), np.zeros(P),
                np.zeros(P, dtype=np.int64), np.zeros(P, dtype=np.int64))
        accelerations = scene.obstacle_accelerations
        if accelerations is None:
            accelerations = np.zeros((K, 3))
        params = np.array([s.clearance_margin, s.barrier_gain, s.activation_distance, s.horizon, float(select)])
        count = obstacle_barrier_rows(
            state.joint_jacobians, state.joint_jacobians_dot, state.v, self._moving_support,
            np.ascontiguousarray(links.centers[moving]), np.ascontiguousarray(links.rotations[moving]),
            self._moving_radii, np.ascontiguousarray(scene.obstacle_positions, dtype=float),
            np.ascontiguousarray(scene.obstacle_velocities, dtype=float),
            np.ascontiguousarray(accelerations, dtype=float), np.ascontiguousarray(scene.obstacle_radii, dtype=float),
            params, NEWTON_ITERATIONS, *buffers)
        self._min_obstacle_distance = float(buffers[1].min())
        jac, lower, h, hdot, drift, li, ki = (b[:count] for b in buffers[4:])
        return BarrierRows(jac.copy(), lower.copy(), h.copy(), hdot.copy(), drift.copy(), np.zeros(count, dtype=int),
                           np.stack([li, ki], axis=1))


    def self_rows(self, state: RobotState, select: bool = True, update_links: bool = True) -> BarrierRows:
        """Barrier rows of the link-link pairs that enter (every checked pair with ``select=False``).

        ``hddot``'s part at ``qddot = 0`` (every curvature and witness-sliding term included) is
        the central difference of ``hdot`` along the current joint velocity,
        ``(hdot(q + v delta, v) - hdot(q - v delta, v)) / (2 delta)`` with ``delta = 1 ms``:
        an O(delta^2) approximation that costs two forward-kinematics passes per step with link-link rows.
        """
        s = self.settings
        pairs = self.self_pairs
        nv = self.robot.nv
        self._min_self_distance = np.inf
        if not len(pairs):
            return _empty_rows(nv)
        if update_links:
            self.links.update(state)
        near = pairs.near_pairs(s.self_activation_distance) if select else np.arange(len(pairs))
        if len(near) == 0:
            return _empty_rows(nv)
        a_idx, b_idx = pairs.first[near], pairs.second[near]
        d, pa, pb, n = pairs.witnesses(near)
        self._min_self_distance = float(d.min())
        _, _, ja, _ = self._point_kinematics(state, a_idx, pa)
        _, _, jb, _ = self._point_kinematics(state, b_idx, pb)
        jacobian = np.einsum("pi,pik->pk", n, jb - ja)
        hdot = jacobian @ state.v
        rates = []
        involved = pairs.links_of(near)
        rate = np.empty(len(near))
        for sign in (1.0, -1.0):  # hdot at q +- v delta, same v
            q_shift = pin.integrate(self.robot.model, state.q, sign * SELF_DRIFT_STEP * state.v)
            pin.forwardKinematics(self.robot.model, self._shift_data, q_shift, state.v)
            centers, rotations = self.links.placed(self._shift_data.oMi, involved)
            _, qa, qb, m_ = pairs.witnesses(near, centers, rotations)
            pair_rates(self._world_twists(involved), a_idx, b_idx, qa, qb, m_, rate)
            rates.append(rate.copy())
        hddot0 = (rates[0] - rates[1]) / (2.0 * SELF_DRIFT_STEP)
        h = d - s.self_clearance_margin
        k = s.barrier_gain
        lower = -hddot0 - 2.0 * k * hdot - k * k * h
        return BarrierRows(jacobian, lower, h, hdot, hddot0, np.ones(len(near), dtype=int),
                           np.stack([near, np.full(len(near), -1)], axis=1))

    def _world_twists(self, link_index: list[int]) -> np.ndarray:
        """(L, 6) WORLD-frame spatial velocities (linear at the origin, angular) of the joints of
        the links ``link_index`` from ``self._shift_data`` (after ``forwardKinematics(q, v)``);
        the other rows are zero."""
        model, data = self.robot.model, self._shift_data
        out = np.zeros((len(self.links), 6))
        for li in link_index:
            jid = int(self.links.joint_ids[li])
            if jid:
                out[li] = pin.getVelocity(model, data, jid, pin.WORLD).vector
        return out

    def joint_bounds(self, state: RobotState) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """``(speed_lo, speed_hi, position_lo, position_hi)`` (nv each) on qddot [rad/s^2 or m/s^2]."""
        v = state.v
        with np.errstate(invalid="ignore"):
            gain = SPEED_GAP_PER_STEP / self.dt
            speed_lo = np.where(np.isfinite(self._v_max), (-self._v_max - v) * gain, -_INF)
            speed_hi = np.where(np.isfinite(self._v_max), (self._v_max - v) * gain, _INF)
        k = self.settings.joint_limit_gain
        q = state.q[self._idx_q]
        lim = self._position_limited
        pos_lo = np.where(lim, -k * k * (q - self._q_min) - 2.0 * k * v, -_INF)
        pos_hi = np.where(lim, k * k * (self._q_max - q) - 2.0 * k * v, _INF)
        return speed_lo, speed_hi, pos_lo, pos_hi

    # ---- the filter -------------------------------------------------------------------------

    def filter(self, state: RobotState, scene: SceneSample, tau_nominal: npt.ArrayLike,
               keep_task: bool = True) -> SafetyRecord:
        """The filtered torque for the state's (q, v), the obstacles of ``scene`` and ``tau_nominal``.

        ``keep_task=False`` drops the task rows (a nominal torque with no task, such as holding
        still): then only safety and the least change of the nominal count.
        """
        s = self.settings
        nv = self.robot.nv
        tau_nom = np.asarray(tau_nominal, dtype=float)
        M, N = state.M, state.N
        a_nom = np.linalg.solve(M, tau_nom - N)
        self.links.update(state)
        obstacle = self.obstacle_rows(state, scene, update_links=False)
        own = self.self_rows(state, update_links=False)
        bounds = self.joint_bounds(state)
        joint_lo, joint_hi = self.joint_interval(state, bounds)
        record = SafetyRecord(tau_nom.copy(), tau_nom.copy(), min_obstacle_distance=self._min_obstacle_distance,
                              min_self_distance=self._min_self_distance)

        jac = np.concatenate([obstacle.jacobian, own.jacobian])
        lower = np.concatenate([obstacle.lower, own.lower])
        kinds = np.concatenate([obstacle.kind, own.kind])
        if len(lower) > self.n_rows:  # the most urgent first
            urgency = np.concatenate([obstacle.h + np.minimum(obstacle.hdot, 0) * s.horizon,
                                      own.h + np.minimum(own.hdot, 0) * s.horizon])
            keep = np.argsort(urgency, kind="stable")[: self.n_rows]
            record.dropped_rows = len(lower) - self.n_rows
            jac, lower, kinds = jac[keep], lower[keep], kinds[keep]
        P = len(lower)
        record.pair_rows = P
        tol = 1e-12
        limit = self.torque_limits
        if (np.all(np.abs(tau_nom) <= limit * (1 + tol)) and np.all(a_nom >= joint_lo - tol)
                and np.all(a_nom <= joint_hi + tol) and (P == 0 or np.all(jac @ a_nom >= lower - tol))):
            return record  # transparent: the nominal keeps every row
        record.intervened = True
        start = time.perf_counter()
        # proxsuite warm-starts, so it keeps one QP per slot count; quadprog solves from scratch, so its
        # QP has exactly the rows that entered
        slots = P if s.solver == "quadprog" else next(size for size in _slot_sizes(self.n_rows) if size >= P)
        qp = self._slot_qp(self._qps, slots)
        task_jacobian = self.robot.task.jacobian(state) if keep_task else None
        weights = np.where(kinds == 1, self._joint_weight, self._pair_weight)  # link-link rows rank with the limits
        problem = (M, N, tau_nom, a_nom, task_jacobian, self._task_weight, limit, joint_lo, joint_hi, jac, lower,
                   weights)
        x, failed = qp.solve(*problem)
        if (task_jacobian is not None and s.priority == "safety" and not failed
                and np.abs(x[nv: 2 * nv + P]).max(initial=0.0) > SLACK_TOLERANCE):
            strict_qp = self._slot_qp(self._strict_qps, slots)  # its own warm start: its problems differ
            x, failed, strict = self._strict_safety(strict_qp, problem, x)
            if strict:
                qp = strict_qp  # the QP that solved x (row values and qp_problem read it)
        self._last = qp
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
        pair_binding = pair_binding[:P]
        counts = record.active_rows
        counts[0] = int(np.sum(pair_binding & (kinds == 0)))
        counts[1] = int(np.sum(pair_binding & (kinds == 1)))
        at_speed = np.isclose(qddot, self._speed_bound_hit(bounds, qddot), rtol=0.0, atol=1e-9)
        counts[2] = int(np.sum(joint_binding & ~at_speed))
        counts[3] = int(np.sum(joint_binding & at_speed))
        counts[4] = int(np.sum(torque_binding))
        counts[5] = int(record.task_slack > SLACK_TOLERANCE)
        return record

    def _slot_qp(self, qps: dict[int, _SlotQP], slots: int) -> _SlotQP:
        """The QP of ``qps`` with ``slots`` pair rows, made on first use."""
        qp = qps.get(slots)
        if qp is None:
            s = self.settings
            qp = qps[slots] = _SlotQP(self.robot.nv, slots, self._joint_weight, s.solver, s.solver_tolerance)
        return qp

    @staticmethod
    def _strict_safety(qp: _SlotQP, problem: tuple[Any, ...], x: np.ndarray) -> tuple[np.ndarray, bool, bool]:
        """The lexicographic solve of a step whose rows gave way (module docstring): the least
        slack without the task, then the task's cost with every slack capped at it.

        Returns ``(x, failed, strict)``: ``strict`` when ``x`` comes from ``qp`` (else it is the
        first solution, whose rows gave way only as far as they had to); ``failed`` when the solver
        could not solve the capped problem (then ``x`` is the least-slack solution)."""
        M, N, tau_nom, a_nom, task_jacobian, task_weight, limit, joint_lo, joint_hi, jac, lower, weights = problem
        nv, P = qp.nv, len(lower)

        def solve(jacobian, caps=None):
            return qp.solve(M, N, tau_nom, a_nom, jacobian, task_weight, limit, joint_lo, joint_hi, jac, lower,
                            weights, slack_caps=caps)

        least, failed = solve(None)
        if failed:
            return x, False, False  # keep the first solution, which solved
        used = slice(nv, 2 * nv + P)
        if np.all(x[used] <= least[used] + SLACK_TOLERANCE):
            return x, False, False
        caps = np.full(len(x) - nv, _INF)
        caps[: nv + P] = np.maximum(least[used], 0.0) + (CAP_MARGIN if qp.solver == "quadprog" else 0.0)
        strict, failed = solve(task_jacobian, caps)
        if failed:  # the capped problem unsolved: the least-slack solution, solved again, and flagged
            return solve(None)[0], True, True
        return strict, False, True

    @staticmethod
    def _speed_bound_hit(bounds: tuple[np.ndarray, ...], qddot: np.ndarray) -> np.ndarray:
        """The joint-speed bound on qddot nearest to ``qddot`` (to tell speed from position rows),
        from :meth:`joint_bounds`' output."""
        lo, hi = bounds[0], bounds[1]
        return np.where(np.abs(qddot - lo) < np.abs(qddot - hi), lo, hi)

    def joint_interval(self, state: RobotState, bounds: tuple[np.ndarray, ...] | None = None
                       ) -> tuple[np.ndarray, np.ndarray]:
        """(nv,) lower and upper bounds on qddot from the speed and position rows together
        (``bounds``: :meth:`joint_bounds` at ``state``, when already computed).

        Where the two conflict (the position barrier asks to brake harder than the speed row
        allows, or the reverse), the speed row alone holds: speed is the hard limit.
        """
        speed_lo, speed_hi, pos_lo, pos_hi = bounds if bounds is not None else self.joint_bounds(state)
        lo, hi = np.maximum(speed_lo, pos_lo), np.minimum(speed_hi, pos_hi)
        conflict = lo > hi
        if conflict.any():
            lo, hi = np.where(conflict, speed_lo, lo), np.where(conflict, speed_hi, hi)
        return lo, hi

    def qp_problem(self) -> tuple[np.ndarray, ...]:
        """``(H, g, C, l, u, x, z)`` of the last solved QP, for KKT checks: ``H x + g + C^T z = 0``,
        ``z_i > 0`` only where row i is at ``u_i``, ``z_i < 0`` only where it is at ``l_i``."""
        qp = self._last
        if qp is None or qp.x is None:
            raise CollidabilityError("no QP has been solved since the last reset")
        return qp.H.copy(), qp.g.copy(), qp.C.copy(), qp.l.copy(), qp.u.copy(), qp.x.copy(), qp.z.copy()


def priority_weights(settings: SafetySettings) -> tuple[float, float, float]:
    """``(task, clearance, joint)`` weights: the task's quadratic, the slacks' linear (module docstring)."""
    w, step = settings.slack_weight, PRIORITY_STEP
    if settings.priority == "task":
        return w, w / step, w * step
    return w / step, w, w * step


def _slot_sizes(max_rows: int) -> list[int]:
    """Pair-slot counts of the QPs kept: 4, 8, 16, ... up to ``max_rows``."""
    sizes = [4]
    while sizes[-1] < max_rows:
        sizes.append(min(2 * sizes[-1], max_rows))
    return sizes


class _SlotQP:
    """The filter's QP with ``slots`` pair rows, its arrays preallocated.

    Variables ``x = [qddot (nv), s_joint (nv), s_pair (slots)]``, slacks ``>= 0``. Rows, in order:
    torque ``M qddot`` (nv); joint upper ``qddot - s_joint <= hi`` (nv); joint lower
    ``qddot + s_joint >= lo`` (nv); pairs ``jacobian qddot + s_pair >= lower`` (slots; unused
    ones free); slacks ``>= 0`` (nv + slots). Cost:
    ``1/2 (qddot - a_nom)^T (M + w_t J^T J) (qddot - a_nom) + w_j sum s_joint + w_p sum s_pair
    + SLACK_CURVATURE / 2 |s|^2``, constants dropped: the task term is ``w_t |J (qddot - a_nom)|^2``
    (the task's deviation from the nominal's task acceleration). The slacks' cost is linear, an
    exact penalty: a slack stays exactly 0 whenever its row can be kept at a marginal cost below
    its weight, so slack means a row truly gave way. The small quadratic term keeps the Hessian
    positive definite.
    """

    def __init__(self, nv: int, slots: int, joint_weight: float, solver: str, tolerance: float) -> None:
        n, n_in = 2 * nv + slots, 4 * nv + 2 * slots
        self.nv, self.slots = nv, slots
        self.H = np.zeros((n, n))
        self.H[np.arange(nv, n), np.arange(nv, n)] = SLACK_CURVATURE
        self.g = np.zeros(n)
        self.g[nv:] = joint_weight  # pair slots get their weights per solve
        self.A, self.b = np.zeros((0, n)), np.zeros(0)
        self.C = np.zeros((n_in, n))
        eye = np.arange(nv)
        self.C[nv + eye, eye] = 1.0
        self.C[nv + eye, nv + eye] = -1.0
        self.C[2 * nv + eye, eye] = 1.0
        self.C[2 * nv + eye, nv + eye] = 1.0
        self.C[3 * nv + np.arange(slots), 2 * nv + np.arange(slots)] = 1.0
        self.C[3 * nv + slots + np.arange(nv + slots), nv + np.arange(nv + slots)] = 1.0
        self.l, self.u = np.full(n_in, -_INF), np.full(n_in, _INF)
        self.l[3 * nv + slots:] = 0.0
        self.solver, self.tolerance = solver, tolerance
        self.qp: Any = None  # a proxsuite dense QP, once proxsuite has solved one
        self.x: np.ndarray | None = None
        self.z = np.zeros(n_in)

    def solve(self, M, N, tau_nom, a_nom, J, task_weight, limit, joint_lo, joint_hi, jac, lower, pair_weights,
              slack_caps=None):
        """Fill the arrays and solve; returns ``(x, failed)``. ``slack_caps``: (nv + slots,) upper
        bounds on the slacks (none by default)."""
        nv, H, g, C, slots = self.nv, self.H, self.g, self.C, self.slots
        P = len(lower)
        g[2 * nv: 2 * nv + P] = pair_weights
        H[:nv, :nv] = M
        if J is not None:
            H[:nv, :nv] += task_weight * (J.T @ J)
        g[:nv] = -(H[:nv, :nv] @ a_nom)
        C[:nv, :nv] = M
        self.l[:nv], self.u[:nv] = -limit - N, limit - N
        self.u[nv: 2 * nv] = joint_hi
        self.l[2 * nv: 3 * nv] = joint_lo
        rows = slice(3 * nv, 3 * nv + slots)
        C[rows, :nv] = 0.0
        C[3 * nv: 3 * nv + P, :nv] = jac
        self.l[rows] = -_INF
        self.l[3 * nv: 3 * nv + P] = lower
        self.u[3 * nv + slots:] = _INF if slack_caps is None else slack_caps
        x, failed = self._quadprog() if self.solver == "quadprog" else self._proxsuite()
        if failed and not np.all(np.isfinite(x)):
            x = np.concatenate([a_nom, np.zeros(len(g) - nv)])
        self.x = x
        return x, failed

    def row_values(self, x: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``(torque rows, joint rows, pair rows)`` binding at ``x`` (boolean, nv, nv, slots)."""
        values = self.C @ x
        lo, up = self.l, self.u
        binding = (values - lo <= _ACTIVE_TOL * (1 + np.abs(lo))) | (up - values <= _ACTIVE_TOL * (1 + np.abs(up)))
        nv = self.nv
        return binding[:nv], binding[nv: 2 * nv] | binding[2 * nv: 3 * nv], binding[3 * nv: 3 * nv + self.slots]

    def _quadprog(self) -> tuple[np.ndarray, bool]:
        """quadprog on ``C x >= l`` and ``-C x >= -u`` (finite bounds only)."""
        import quadprog

        lo, hi = self.l > -_INF / 2, self.u < _INF / 2
        rows = np.concatenate([self.C[lo], -self.C[hi]])
        bounds = np.concatenate([self.l[lo], -self.u[hi]])
        try:
            x, _, _, _, multipliers, _ = quadprog.solve_qp(self.H, -self.g, rows.T, bounds, 0)
        except ValueError:  # "constraints are inconsistent": cannot happen with the slacks, but never raise
            return np.full(len(self.g), np.nan), True
        self.z[:] = 0.0
        self.z[lo] -= multipliers[: lo.sum()]
        self.z[hi] += multipliers[lo.sum():]
        return x, False

    def _proxsuite(self) -> tuple[np.ndarray, bool]:
        from proxsuite import proxqp

        H, g, C = self.H, self.g, self.C
        if self.qp is None:
            qp = proxqp.dense.QP(len(g), 0, len(self.l))
            qp.settings.eps_abs = self.tolerance
            qp.settings.eps_rel = 0.0
            qp.settings.max_iter = 1000
            qp.init(H, g, self.A, self.b, C, self.l, self.u)
            qp.solve()
            # warm-start from the last solution from now on (set only after a first solve:
            # proxsuite 0.8 crashes when this is set before any result exists)
            qp.settings.initial_guess = proxqp.WARM_START_WITH_PREVIOUS_RESULT
            self.qp = qp
        else:
            self.qp.update(H, g, self.A, self.b, C, self.l, self.u)
            self.qp.solve()
        results = self.qp.results
        x = results.x.copy()
        self.z[:] = results.z
        failed = results.info.status != proxqp.PROXQP_SOLVED or not np.all(np.isfinite(x))
        if failed:
            self.qp = None  # start afresh next time
        return x, failed


def _empty_rows(nv: int) -> BarrierRows:
    z = np.zeros(0)
    return BarrierRows(np.zeros((0, nv)), z, z, z, z, np.zeros(0, dtype=int), np.zeros((0, 2), dtype=int))
