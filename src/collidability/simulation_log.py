"""The recorder: :class:`SimulationLog`, every step's data in preallocated arrays.

The last stage of a step's data flow (state, proximity, measures, controller, filter, engine,
recorder). The simulator's loops and :func:`collidability.experiment.run.save_log` read it;
``trajectory.npz`` is its arrays. Each per-step array is declared once: its shape, unit,
meaning and the ``metrics.json`` fields that reduce it (:mod:`collidability.log_schema`), here
or, for the filter's ``safety_<name>`` arrays, on :class:`SafetyRecord`'s fields;
:mod:`collidability.experiment.outputs` and the compiled step's log bundle read the declarations.
"""

from __future__ import annotations

from dataclasses import dataclass, field, fields
from typing import TYPE_CHECKING, Any

import numpy as np

from .control.redundancy import StepRecord
from .control.safety_settings import ROW_KINDS, SafetyRecord
from .errors import CollidabilityError
from .log_schema import REDUCTIONS, RunMetric, per_step
from .state import RobotState

#: The largest log a run may allocate [bytes]: it is allocated whole before the first step (every
#: row in memory for the metrics, plots and playback), so a run is refused up front rather than
#: running the machine out of memory. 2 GiB is about 45 min of a 7-joint arm at 1 kHz.
MAX_LOG_BYTES = 2 * 2**30

def _with_filter_arrays(cls: type) -> type:
    """Insert the filter's per-step arrays into ``cls``'s declarations after ``speed_limited``:
    ``safety_<name>`` for each :class:`SafetyRecord` field declared with
    :func:`~collidability.log_schema.logged`, with its declaration (run before ``@dataclass``)."""
    annotations: dict[str, Any] = {}
    for name, annotation in cls.__dict__["__annotations__"].items():
        annotations[name] = annotation
        if name == "speed_limited":
            for record_field in fields(SafetyRecord):
                if "log" in record_field.metadata:
                    annotations["safety_" + record_field.name] = "np.ndarray"
                    setattr(cls, "safety_" + record_field.name, field(metadata=record_field.metadata["log"]))
    cls.__annotations__ = annotations
    return cls


@dataclass
@_with_filter_arrays
class SimulationLog:
    """Every step's data in preallocated arrays; ``steps`` rows are filled.

    Row k holds the state at ``t[k]`` and the torque applied over ``[t[k], t[k] + dt)``: ``tau``
    is the applied torque, ``tau_nominal`` the controller's (they differ only where the safety
    filter changed it). The ``safety_*`` arrays are :class:`SafetyRecord` fields per step, declared
    there (:func:`~collidability.log_schema.logged`)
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

    The per-step arrays are those of ``trajectory.npz``, each with its unit and meaning declared
    on its field (:data:`collidability.experiment.outputs.TRAJECTORY_ARRAYS` lists them). Besides them:

    Attributes:
        measure_values: each subtask measure's name -> its value per step.
        joint_limit_events: the crossings of the URDF position limits (time, joint, value, limits).
        dt: the control period [s]; ``wall_time_s`` the loop's wall time [s].
        error_message: why the run stopped early, or ``None``.
        engine: ``pinocchio`` or ``mujoco``.
    """

    t: np.ndarray = per_step("", unit="s", meaning="The time of each logged step.")
    q: np.ndarray = per_step("nq", unit="rad or m", meaning="Joint positions.")
    dq: np.ndarray = per_step("nv", unit="rad/s or m/s", meaning="Joint velocities.")
    tau: np.ndarray = per_step("nv", unit="N m or N", meaning="The applied torque (after the safety filter).")
    tau_nominal: np.ndarray = per_step(
        "nv", unit="N m or N",
        meaning="The paper's law's torque, before the filter; equal to tau where the filter did not act.")
    tau_R: np.ndarray = per_step("nv", unit="N m or N", meaning="The primary task's torque (Eq. 41's tau_R).")
    tau_N: np.ndarray = per_step("nv", unit="N m or N", meaning="The null-space torque before saturation.")
    tau_N_applied: np.ndarray = per_step(
        "nv", unit="N m or N", meaning="The null-space torque after saturation (alpha_tau tau_N).")
    x_e: np.ndarray = per_step("3", unit="m", meaning="The end-effector position, world frame.")
    x_d: np.ndarray = per_step("3", unit="m", meaning="The desired end-effector position, world frame.")
    error: np.ndarray = per_step(
        "m", unit="m (and rad for a pose task)", meaning="The task error x_d - x_e (world frame).")
    edot_N: np.ndarray = per_step("nv", unit="rad/s", meaning="The null-space velocity error P g - P dq (Eq. 42).")
    g: np.ndarray = per_step(
        "nv", unit="rad/s", meaning="The subtask's reference joint velocity (the weighted measure gradients).")
    gdot: np.ndarray = per_step("nv", unit="rad/s^2", meaning="Its time derivative.")
    alpha_tau: np.ndarray = per_step("", meaning="The saturation scale of the null-space torque (Eq. 41), in [0, 1].")
    scale: np.ndarray = per_step("", meaning="The subtask speed-limit scale of g (1 when unlimited).")
    manipulability: np.ndarray = per_step(
        "", meaning="The manipulability H.",
        metrics=(RunMetric("mean_manipulability", "mean", "The mean of the manipulability H over the run."),
                 RunMetric("min_manipulability", "min", "The smallest H over the run."),))
    obstacle_centers: np.ndarray = per_step(
        "k3", unit="m", meaning="Obstacle frame origins (sphere centres), world frame.")
    obstacle_quaternions: np.ndarray = per_step(
        "k4", meaning="Obstacle orientations as unit quaternions [qx, qy, qz, qw], world frame.")
    saturated: np.ndarray = per_step(
        "", bool, meaning="Saturation scaled tau_N at this step.",
        metrics=(RunMetric("saturated_steps", "steps", "Steps where the torque saturation of "
                                                       "Eq. 41 scaled the null-space torque."),))
    infeasible: np.ndarray = per_step(
        "", bool, meaning="The primary task alone broke a bound at this step.",
        metrics=(RunMetric("infeasible_steps", "steps", "Steps where the primary task alone broke "
                                                        "a torque bound, so torques were clipped."),))
    damped: np.ndarray = per_step(
        "", bool, meaning="The damped pseudo-inverse acted at this step.",
        metrics=(RunMetric("damped_steps", "steps", "Steps where the damped pseudo-inverse "
                                                    "acted (manipulability below its threshold)."),))
    penetration: np.ndarray = per_step(
        "", bool, meaning="The measure saw a link inside an obstacle at this step.",
        metrics=(RunMetric("penetration_steps", "steps", "Steps where the avoidance measure saw "
                                                         "a link ellipsoid inside an obstacle."),))
    speed_limited: np.ndarray = per_step(
        "", bool, meaning="subtask_speed_limit scaled g at this step.",
        metrics=(RunMetric("speed_limited_steps", "steps", "Steps where controller.subtask_speed_limit scaled "
                                                           "the subtask velocity g."),))
    engine_contacts: np.ndarray = per_step("", int, meaning="Link-obstacle contacts in MuJoCo (0 with Pinocchio).")
    engine_penetration_m: np.ndarray = per_step(
        "", unit="m", meaning="The deepest contact in MuJoCo (0 with Pinocchio).")
    lookahead_backup: np.ndarray = per_step(
        "", bool, meaning="The look-ahead's backup drove the arm at this step.",
        metrics=(RunMetric("lookahead_backup_steps", "steps", "Steps where the look-ahead's "
                                                              "hold-still backup drove the arm."),))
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

    if TYPE_CHECKING:  # the safety_<name> arrays, inserted from SafetyRecord's declarations
        def __getattr__(self, name: str) -> np.ndarray: ...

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
        arrays: dict[str, Any] = {f.name: np.full((n, *axes[f.metadata["axes"]]), f.metadata["fill"],
                                                  dtype=f.metadata["dtype"])
                                  for f in fields(cls) if "axes" in f.metadata}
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
        for name in STEP_RECORD_FIELDS:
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
        """Row k's applied torque and ``safety_*`` fields from the filter's record."""
        self.tau[k] = safety.tau
        for name in SAFETY_RECORD_FIELDS:
            getattr(self, "safety_" + name)[k] = getattr(safety, name)

    @classmethod
    def declared_metrics(cls) -> list[tuple[RunMetric, str, str]]:
        """Every :class:`RunMetric` of the per-step arrays, with its array's name and the metric's
        unit (none for a step count)."""
        return [(metric, f.name, "" if metric.reduce == "steps" else f.metadata["unit"])
                for f in fields(cls) if "axes" in f.metadata for metric in f.metadata["metrics"]]

    def run_metrics(self) -> dict[str, Any]:
        """The :meth:`declared_metrics` of the filled rows, as ``metrics.json`` writes them."""
        n = self.steps
        values: dict[str, Any] = {}
        for metric, name, _ in self.declared_metrics():
            rows = getattr(self, name)[:n]
            if n == 0:
                values[metric.name] = REDUCTIONS[metric.reduce]
            elif metric.reduce == "steps":
                values[metric.name] = int(np.count_nonzero(rows))
            else:
                values[metric.name] = float(getattr(np, metric.reduce)(rows))
        return values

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


_LOGGED = set(SimulationLog.per_step_fields())
#: The :class:`StepRecord` fields copied into the log row by row under their own names.
STEP_RECORD_FIELDS = tuple(f.name for f in fields(StepRecord) if f.name in _LOGGED and f.name != "tau")
#: The :class:`SafetyRecord` fields the log keeps as ``safety_<name>``.
SAFETY_RECORD_FIELDS = tuple(f.name for f in fields(SafetyRecord) if "safety_" + f.name in _LOGGED)
