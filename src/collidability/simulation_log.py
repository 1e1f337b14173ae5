"""The recorder: :class:`SimulationLog`, every step's data in preallocated arrays.

The last stage of a step's data flow (state, proximity, measures, controller, filter, engine,
recorder). The simulator's loops and :func:`collidability.experiment.run.save_log` read it;
``trajectory.npz`` is its arrays (declared in :mod:`collidability.experiment.outputs`).
"""

from __future__ import annotations

from dataclasses import dataclass, field, fields
from typing import Any

import numpy as np

from .control.redundancy import StepRecord
from .control.safety_settings import ROW_KINDS, SafetyRecord
from .errors import CollidabilityError
from .state import RobotState

#: The largest log a run may allocate [bytes]: it is allocated whole before the first step (every
#: row in memory for the metrics, plots and playback), so a run is refused up front rather than
#: running the machine out of memory. 2 GiB is about 45 min of a 7-joint arm at 1 kHz.
MAX_LOG_BYTES = 2 * 2**30

# Fields of StepRecord copied row by row into the log under the same name.
_STEP_FIELDS = ("tau_R", "tau_N", "tau_N_applied", "error", "edot_N", "g", "gdot", "alpha_tau", "scale",
                "manipulability", "saturated", "infeasible", "damped", "penetration", "speed_limited")


def _per_step(axes: str = "", dtype: type = float) -> Any:
    """A per-step array of :class:`SimulationLog`: ``axes`` names its trailing shape (``nq``, ``nv``,
    ``m`` task rows, ``3``, ``k3`` obstacles x 3, ``k4`` obstacles x 4, ``kinds`` safety row kinds;
    empty: one value)."""
    return field(metadata={"axes": axes, "dtype": dtype})


@dataclass
class SimulationLog:
    """Every step's data in preallocated arrays; ``steps`` rows are filled.

    Row k holds the state at ``t[k]`` and the torque applied over ``[t[k], t[k] + dt)``: ``tau``
    is the applied torque, ``tau_nominal`` the controller's (they differ only where the safety
    filter changed it). The ``safety_*`` arrays are :class:`SafetyRecord` fields per step
    (``safety_active_rows`` (n, R): binding rows per kind in ``row_kinds`` order, the filter's
    :attr:`~collidability.control.safety.SafetyFilter.row_kinds`); all zero
    without a filter. ``engine_contacts`` and ``engine_penetration_m`` are the link-obstacle
    contacts the physics engine resolved over the step and their deepest penetration (always 0
    with the Pinocchio engine, which has no contact). :meth:`per_step_fields` lists the per-step
    arrays, from these declarations. ``loop`` says which loop ran (``compiled`` or ``python``,
    :class:`Simulator`; ``compiled_step``: the per-step loop on ``ReactiveController.compute``'s
    compiled step, as with MuJoCo), and ``python_steps`` at how many steps the compiled loop called Python
    (the safety filter where it acts or needs link-link rows, or a whole step).
    ``lookahead_backup`` marks the steps where the look-ahead supervisor ran the backup policy
    instead of the nominal law (:mod:`collidability.control.lookahead`); ``lookahead_checks`` and
    ``lookahead_time_s`` count its predictions and their wall time.

    The per-step arrays are those of ``trajectory.npz``: :data:`collidability.experiment.outputs.TRAJECTORY_ARRAYS`
    gives each one's shape, unit and meaning (a test holds the two together). Besides them:

    Attributes:
        measure_values: each subtask measure's name -> its value per step.
        joint_limit_events: the crossings of the URDF position limits (time, joint, value, limits).
        dt: the control period [s]; ``wall_time_s`` the loop's wall time [s].
        error_message: why the run stopped early, or ``None``.
        engine: ``pinocchio`` or ``mujoco``.
    """

    t: np.ndarray = _per_step()
    q: np.ndarray = _per_step("nq")
    dq: np.ndarray = _per_step("nv")
    tau: np.ndarray = _per_step("nv")
    tau_nominal: np.ndarray = _per_step("nv")
    tau_R: np.ndarray = _per_step("nv")
    tau_N: np.ndarray = _per_step("nv")
    tau_N_applied: np.ndarray = _per_step("nv")
    x_e: np.ndarray = _per_step("3")
    x_d: np.ndarray = _per_step("3")
    error: np.ndarray = _per_step("m")
    edot_N: np.ndarray = _per_step("nv")
    g: np.ndarray = _per_step("nv")
    gdot: np.ndarray = _per_step("nv")
    alpha_tau: np.ndarray = _per_step()
    scale: np.ndarray = _per_step()
    manipulability: np.ndarray = _per_step()
    obstacle_centers: np.ndarray = _per_step("k3")
    obstacle_quaternions: np.ndarray = _per_step("k4")
    saturated: np.ndarray = _per_step("", bool)
    infeasible: np.ndarray = _per_step("", bool)
    damped: np.ndarray = _per_step("", bool)
    penetration: np.ndarray = _per_step("", bool)
    speed_limited: np.ndarray = _per_step("", bool)
    safety_intervened: np.ndarray = _per_step("", bool)
    safety_infeasible: np.ndarray = _per_step("", bool)
    safety_solver_failed: np.ndarray = _per_step("", bool)
    safety_max_slack: np.ndarray = _per_step()
    safety_task_slack: np.ndarray = _per_step()
    safety_active_rows: np.ndarray = _per_step("kinds", int)
    safety_pair_rows: np.ndarray = _per_step("", int)
    safety_solve_time_us: np.ndarray = _per_step()
    safety_min_self_distance: np.ndarray = _per_step()
    engine_contacts: np.ndarray = _per_step("", int)
    engine_penetration_m: np.ndarray = _per_step()
    lookahead_backup: np.ndarray = _per_step("", bool)
    measure_values: dict[str, np.ndarray] = field(default_factory=dict)
    joint_limit_events: list[dict] = field(default_factory=list)
    steps: int = 0
    dt: float = 0.0
    wall_time_s: float = 0.0
    error_message: str | None = None
    engine: str = "pinocchio"
    loop: str = "python"
    python_steps: int = 0
    lookahead_checks: int = 0
    lookahead_time_s: float = 0.0
    row_kinds: tuple[str, ...] = ROW_KINDS

    @classmethod
    def per_step_fields(cls) -> list[str]:
        """The names of the per-step arrays, in declaration order."""
        return [f.name for f in fields(cls) if "axes" in f.metadata]

    @classmethod
    def nbytes_for(cls, n: int, nq: int, nv: int, m: int, k: int, n_measures: int, kinds: int = len(ROW_KINDS)) -> int:
        """The bytes :meth:`allocate` takes for ``n`` rows (its arrays, before any is filled)."""
        axes = {"": 1, "nq": nq, "nv": nv, "m": m, "3": 3, "k3": 3 * k, "k4": 4 * k, "kinds": kinds}
        row = sum(axes[f.metadata["axes"]] * np.dtype(f.metadata["dtype"]).itemsize
                  for f in fields(cls) if "axes" in f.metadata)
        return n * (row + 8 * n_measures)

    @classmethod
    def check_size(cls, n: int, nq: int, nv: int, m: int, k: int, n_measures: int, dt: float,
                   kinds: int = len(ROW_KINDS)) -> None:
        """Refuse a log of ``n`` rows that would take more than :data:`MAX_LOG_BYTES`, naming both."""
        size = cls.nbytes_for(n, nq, nv, m, k, n_measures, kinds)
        if size > MAX_LOG_BYTES:
            longest = MAX_LOG_BYTES // max(cls.nbytes_for(1, nq, nv, m, k, n_measures, kinds), 1)
            raise CollidabilityError(
                f"the run's log would take {size / 2**30:.3g} GiB ({n:,} steps of dt = {dt:g} s), more than the bound of "
                f"{MAX_LOG_BYTES / 2**30:g} GiB (collidability.simulation.MAX_LOG_BYTES); at this dt at most "
                f"{longest:,} steps ({longest * dt:.4g} s) fit: shorten simulation.duration or raise simulation.dt")

    @classmethod
    def allocate(cls, n: int, nq: int, nv: int, m: int, k: int, measure_names: list[str], dt: float,
                 row_kinds: tuple[str, ...] = ROW_KINDS) -> SimulationLog:
        """A log of ``n`` zeroed rows for an arm of ``nq``, ``nv``, ``m`` task rows and ``k`` obstacles,
        with one value array per measure name and a binding-row count per filter row kind
        (``row_kinds``: the filter's, :attr:`SafetyFilter.row_kinds`); refused past :data:`MAX_LOG_BYTES`."""
        cls.check_size(n, nq, nv, m, k, len(measure_names), dt, len(row_kinds))
        axes = {"": (), "nq": (nq,), "nv": (nv,), "m": (m,), "3": (3,), "k3": (k, 3), "k4": (k, 4),
                "kinds": (len(row_kinds),)}
        arrays: dict[str, Any] = {f.name: np.zeros((n, *axes[f.metadata["axes"]]), dtype=f.metadata["dtype"])
                                  for f in fields(cls) if "axes" in f.metadata}
        arrays["safety_min_self_distance"][:] = np.inf
        arrays["obstacle_quaternions"][..., 3] = 1.0
        return cls(**arrays, measure_values={name: np.zeros(n) for name in measure_names}, dt=dt,
                   row_kinds=tuple(row_kinds))

    def record(self, k: int, state: RobotState, rec: StepRecord, x_d: np.ndarray, obstacle_poses: np.ndarray,
               safety: SafetyRecord | None = None) -> None:
        """Row ``k`` from the step's state, the controller's record, the desired position, the
        obstacle poses (K, 7) ``[x, y, z, qx, qy, qz, qw]`` and the filter's record (``None``: the
        law's torque is applied)."""
        self.t[k] = rec.time
        self.q[k] = state.q
        self.dq[k] = state.v
        self.x_e[k] = state.ee_position
        self.x_d[k] = x_d
        self.record_obstacles(k, obstacle_poses)
        for name in _STEP_FIELDS:
            getattr(self, name)[k] = getattr(rec, name)
        self.tau_nominal[k] = rec.tau
        if safety is None:
            self.tau[k] = rec.tau
        else:
            self.record_safety(k, safety)
        for name, value in rec.measure_values.items():
            self.measure_values[name][k] = value
        self.steps = k + 1

    def record_obstacles(self, rows: int | slice, poses: np.ndarray) -> None:
        """``obstacle_centers`` and ``obstacle_quaternions`` at ``rows`` from the poses (..., K, 7)."""
        self.obstacle_centers[rows] = poses[..., :3]
        self.obstacle_quaternions[rows] = poses[..., 3:]

    def record_safety(self, k: int, safety: SafetyRecord) -> None:
        """Row k's applied torque and filter fields from the filter's record."""
        self.tau[k] = safety.tau
        self.safety_intervened[k] = safety.intervened
        self.safety_infeasible[k] = safety.infeasible
        self.safety_solver_failed[k] = safety.solver_failed
        self.safety_max_slack[k] = safety.max_slack
        self.safety_task_slack[k] = safety.task_slack
        self.safety_active_rows[k] = safety.active_rows
        self.safety_pair_rows[k] = safety.pair_rows
        self.safety_solve_time_us[k] = safety.solve_time_us
        self.safety_min_self_distance[k] = safety.min_self_distance

    def truncated(self) -> SimulationLog:
        """A copy holding only the filled rows."""
        return self.truncated_to(self.steps)

    def truncated_to(self, n: int) -> SimulationLog:
        """A copy holding the first ``n`` rows (at most the filled ones), and the joint-limit
        events before row ``n``."""
        n = min(n, self.steps)
        out: dict = {f.name: getattr(self, f.name) for f in fields(self)}
        for name in self.per_step_fields():
            out[name] = out[name][:n].copy()
        out["measure_values"] = {k: v[:n].copy() for k, v in self.measure_values.items()}
        end = self.t[n - 1] if n else -np.inf
        out["joint_limit_events"] = [e for e in self.joint_limit_events if e["time"] <= end]
        out["steps"] = n
        return SimulationLog(**out)
