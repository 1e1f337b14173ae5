"""What a run writes: every field of ``metrics.json`` and every array of ``trajectory.npz``,
each with its unit and meaning, declared once.

The documentation's metrics reference is generated from :data:`METRICS` and
:data:`TRAJECTORY_ARRAYS`, and a test holds both to what a run really writes, so neither can
drift from the code. The log's per-step arrays and the metrics that reduce one of them are
declared on their :class:`~collidability.simulation_log.SimulationLog` field (unit, meaning,
reductions); both tuples take them from there.
"""

from __future__ import annotations

import re
from dataclasses import dataclass, fields

from ..simulation_log import SimulationLog


@dataclass(frozen=True)
class Output:
    """One field of a run's output.

    Attributes:
        name: the key in ``metrics.json`` or ``trajectory.npz``; ``measure_<name>`` stands for one
            array per measure that ran.
        unit: SI unit, or ``""`` for counts, flags and names.
        meaning: what it is, in one or two sentences.
        when: ``""`` when every run writes it; otherwise the condition under which it is written.
        shape: for arrays, the shape in terms of ``T`` (logged steps), ``nq``, ``nv``, ``m`` (task
            rows), ``K`` (obstacles), ``S`` (clearance samples) and ``R`` (row kinds).
    """

    name: str
    unit: str
    meaning: str
    when: str = ""
    shape: str = ""


#: A per-step array's shape in the tables, from its declared axes (``SimulationLog``).
_SHAPES = {"": "T", "nq": "T x nq", "nv": "T x nv", "m": "T x m", "3": "T x 3", "k3": "T x K x 3",
           "k4": "T x K x 4", "kinds": "T x R"}


def _log_arrays() -> tuple[Output, ...]:
    """The log's per-step arrays as their ``SimulationLog`` fields declare them."""
    return tuple(Output(f.name, f.metadata["unit"], f.metadata["meaning"], shape=_SHAPES[f.metadata["axes"]])
                 for f in fields(SimulationLog) if "axes" in f.metadata)


def _declared_metrics() -> tuple[Output, ...]:
    """The metrics that reduce one per-step array, as ``SimulationLog`` declares them."""
    return tuple(Output(metric.name, unit, metric.meaning) for metric, _, unit in SimulationLog.declared_metrics())


#: Every field of ``metrics.json`` (:func:`collidability.experiment.metrics.compute_metrics` and
#: :func:`collidability.experiment.run.run_experiment`).
METRICS: tuple[Output, ...] = (
    Output("collided", "", "Whether any link's real collision geometry touched an obstacle (coal "
           "distance <= 0 at some clearance sample); null when every sample failed."),
    Output("hit_link", "", "The first link that collided, or null."),
    Output("hit_obstacle", "", "The obstacle it collided with, or null."),
    Output("stuck", "", "No collision, yet the position error stays above 1 cm for over 0.5 s after "
           "the path ends; null when the run stopped before the path ended."),
    Output("diverged", "", "The run stopped because the state diverged (NaN, or ||dq|| above 1e3 rad/s)."),
    Output("min_clearance_m", "m", "The smallest distance between a link's real collision geometry and "
           "an obstacle over the run (coal; negative: penetration)."),
    Output("min_clearance_ellipsoid_m", "m", "The same, between the link ellipsoids and the obstacles."),
    Output("clearance_samples_failed", "", "Clearance samples where coal failed; left out of the minima."),
    Output("max_abs_torque_nm", "N m", "Per joint, the largest applied |tau_i|."),
    Output("torque_limit_nm", "N m", "Per joint, the torque bound the controller kept."),
    Output("torque_bound_violations", "", "Steps where some |tau_i| passed its bound (by more than 1e-9 relative)."),
    Output("peak_torque_inf_norm_nm", "N m", "The largest ||tau||_inf over the run."),
    Output("mean_torque_inf_norm_nm", "N m", "The mean of ||tau||_inf over the run (the paper's Fig. 5 quantity)."),
    Output("nullspace_torque_integral", "N m s", "The integral of the norm of the applied null-space torque, "
           "int ||tau_N|| dt."),
    Output("max_tracking_error_m", "m", "The largest end-effector position error."),
    Output("rms_tracking_error_m", "m", "The root mean square of the position error."),
    Output("final_tracking_error_m", "m", "The position error at the last step."),
    *_declared_metrics(),
    Output("max_joint_speed_over_limit", "", "The largest |dq_i| over its URDF velocity limit; null when the "
           "URDF gives none."),
    Output("speed_violation_steps", "", "Steps with some joint over its URDF velocity limit."),
    Output("steps", "", "Logged control steps."),
    Output("joint_limit_events", "", "Times a joint crossed one of its URDF position limits."),
    Output("dt", "s", "The control period."),
    Output("simulated_time_s", "s", "The simulated time covered."),
    Output("wall_time_s", "s", "The wall-clock time of the simulation loop."),
    Output("real_time_factor", "", "simulated_time_s / wall_time_s."),
    Output("min_self_clearance_m", "m", "The smallest link-link ellipsoid distance over the pairs the filter "
           "checks; null with no pair."),
    Output("mean_safety_intervention_nm", "N m", "The mean of ||tau - tau_nominal|| over the run."),
    Output("qp_solve_time_us_median", "us", "The median time of the filter's QP solves; null when none ran."),
    Output("lookahead_switches", "", "Times the look-ahead handed the arm to the backup."),
    Output("lookahead_checks", "", "Look-ahead predictions made."),
    Output("lookahead_time_s", "s", "Wall-clock time spent in look-ahead predictions."),
    Output("engine", "", "The physics engine: pinocchio or mujoco."),
    Output("contact_steps", "", "Steps with a link-obstacle contact in MuJoCo; null with Pinocchio."),
    Output("max_penetration_m", "m", "The deepest link-obstacle contact in MuJoCo; null with Pinocchio."),
    Output("measure", "", "The avoidance measure that ran: collidability, min_distance or none."),
    Output("safety", "", "Whether the safety filter ran."),
    Output("safety_priority", "", "The filter's priority (safety or task); null without the filter."),
    Output("escape_check", "", "Whether this run is the escape check (hold still, filter on)."),
    Output("robot", "", "The robot's name."),
    Output("config", "", "The config's name."),
    Output("error", "", "Why the run stopped early; null when it finished. Everything up to then is still written."),
    Output("warnings", "", "What the run changed or doubted in its inputs (start pose moved, links given "
           "geometry, gravity the bounds cannot hold, ...).", when="the run has warnings"),
    Output("variant", "", "The variant name, such as collidability+safety+lookahead.",
           when="run by compare or sweep"),
)

#: Every array of ``trajectory.npz`` (:func:`collidability.experiment.run.save_log`).
TRAJECTORY_ARRAYS: tuple[Output, ...] = (
    *_log_arrays(),
    Output("H", "", "The same as manipulability (the paper's name).", shape="T"),
    Output("obstacle_radii", "m", "Obstacle radii (NaN: not a sphere).", shape="K"),
    Output("torque_limits", "N m or N", "The per-joint torque bounds.", shape="nv"),
    Output("safety_row_kinds", "", "The filter's row kinds, the columns of safety_active_rows.", shape="R"),
    Output("C", "", "The value of the avoidance measure that ran (zeros with none).", shape="T"),
    Output("C_measure", "", "The name of that measure.", shape="scalar string"),
    Output("clearance_t", "s", "The times of the clearance samples.", shape="S"),
    Output("clearance_m", "m", "Real-geometry clearance at each sample (coal; NaN where it failed).", shape="S"),
    Output("clearance_ellipsoid_m", "m", "Ellipsoid clearance at each sample.", shape="S"),
    Output("measure_<name>", "", "Each measure's value at every step, named by the measure "
           "(measure_collidability, measure_manipulability, ...).", shape="T"),
)


_ROLE = re.compile(r":(?:class|func|meth|attr|data|mod|exc|obj):`(~?)([^`]+)`")


def markdown(text: str) -> str:
    """Docstring text as Markdown: reST roles become code spans of the name (its last dotted part
    under ``~``), and double backticks single ones (the docs' generated pages and API reference)."""
    text = _ROLE.sub(lambda m: f"`{m.group(2).rsplit('.', 1)[-1] if m.group(1) else m.group(2)}`", text)
    return text.replace("``", "`")


def table_cell(text: str) -> str:
    """:func:`markdown` of ``text`` with its pipes escaped, for a Markdown table cell."""
    return markdown(text).replace("|", "\\|")


def declared(outputs: tuple[Output, ...], name: str) -> bool:
    """Whether ``name`` is one of ``outputs``, a ``measure_<name>`` entry standing for every
    ``measure_...`` key."""
    return any(o.name == name or (o.name.endswith("<name>") and name.startswith(o.name[:-6])) for o in outputs)


def markdown_table(outputs: tuple[Output, ...]) -> str:
    """``outputs`` as a Markdown table (name, unit, shape for arrays, meaning, when written)."""
    arrays = any(o.shape for o in outputs)
    head = "| name | unit |" + (" shape |" if arrays else "") + " meaning |"
    lines = [head, "|" + "---|" * (head.count("|") - 1)]
    for o in outputs:
        meaning = table_cell(o.meaning + (f" Written when {o.when}." if o.when else ""))
        lines.append(f"| `{o.name}` | {o.unit or '-'} |" + (f" {o.shape} |" if arrays else "") + f" {meaning} |")
    return "\n".join(lines) + "\n"
