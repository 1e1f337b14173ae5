"""The paper's comparison: one scene under several measures, side by side."""

from __future__ import annotations

import json
from pathlib import Path

from ..errors import CollidabilityError
from .config import ExperimentConfig
from .run import run_variant
from .variants import SAFETY_SUFFIX, parse_variant

TABLE_KEYS = [
    ("collided", "collided"),
    ("min_clearance_m", "min clearance [m]"),
    ("peak_torque_inf_norm_nm", "peak ||tau||inf [N m]"),
    ("mean_torque_inf_norm_nm", "mean ||tau||inf [N m]"),
    ("nullspace_torque_integral", "int ||tau_N|| dt [N m s]"),
    ("max_tracking_error_m", "max tracking error [m]"),
    ("final_tracking_error_m", "final tracking error [m]"),
    ("torque_bound_violations", "torque bound violations"),
    ("saturated_steps", "saturated steps"),
    ("infeasible_steps", "infeasible steps"),
    ("max_joint_speed_over_limit", "max joint speed / URDF velocity limit"),
    ("joint_limit_events", "joint position limit crossings"),
    ("mean_manipulability", "mean manipulability H"),
    ("min_manipulability", "min manipulability H"),
    ("min_self_clearance_m", "min self-clearance (ellipsoids) [m]"),
    ("safety_active_steps", "safety filter: steps it changed the torque"),
    ("safety_infeasible_steps", "safety filter: steps a row gave way"),
    ("max_safety_slack", "safety filter: max slack"),
    ("mean_safety_intervention_nm", "safety filter: mean ||tau - tau_nom|| [N m]"),
    ("qp_solve_time_us_median", "safety filter: median QP time [us]"),
    ("lookahead_backup_steps", "look-ahead: steps the backup held the arm"),
    ("lookahead_switches", "look-ahead: hand-overs to the backup"),
    ("lookahead_checks", "look-ahead: predictions"),
]


def default_variants(config: ExperimentConfig) -> list[str]:
    """The paper's three columns and the config's measure with the safety filter on."""
    measure = config.controller.measure if config.controller.measure != "none" else "collidability"
    return ["collidability", "min_distance", "none", measure + SAFETY_SUFFIX]


def _fmt(v) -> str:
    if isinstance(v, bool) or v is None:
        return str(v)
    if isinstance(v, float):
        return f"{v:.4g}"
    return str(v)


def compare_measures(config: ExperimentConfig, out_dir: Path, measures: list[str], duration: float | None = None,
                     progress: bool = False, playback: bool | None = None,
                     safety: bool | None = None) -> dict[str, dict]:
    """Run ``config`` under each measure into ``out_dir/<measure>``; write the tables and Fig. 5.

    A name with ``+safety`` (``collidability+safety``) runs with the safety filter on, with
    ``+safety_task`` under ``priority: task``, and ``escape`` is the escape check (see
    :class:`collidability.experiment.variants.Variant`); a plain name runs the paper's law alone,
    whatever the config's ``controller.safety.enabled`` says, so the columns compare like with
    like. ``safety=True`` turns the filter on for every column, ``safety=False`` leaves out the
    columns with the filter.
    """
    from ..viz.plots import plot_clearance, plot_torque_norms

    if not measures:
        raise CollidabilityError("compare: no measures given; name at least one (collidability, min_distance, none, "
                                 "each optionally with +safety)")
    for name in measures:
        parse_variant(name)  # an unknown name fails before any run
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    if safety is False:
        measures = [name for name in measures if not parse_variant(name).safety]
    table: dict[str, dict] = {}
    logs, clearances = {}, {}
    for name in measures:
        variant = name if safety is not True or parse_variant(name).safety else name + SAFETY_SUFFIX
        result = run_variant(config, variant, out_dir / name, duration=duration, progress=progress,
                             playback=playback)
        table[name] = result.metrics
        logs[name] = result.log
        clearances[name] = result.clearance
    (out_dir / "comparison.json").write_text(json.dumps(table, indent=2))
    lines = [f"# {config.name}: comparison", "", "| metric | " + " | ".join(measures) + " |",
             "|---|" + "---|" * len(measures)]
    for key, label in TABLE_KEYS:
        lines.append(f"| {label} | " + " | ".join(_fmt(table[m].get(key)) for m in measures) + " |")
    (out_dir / "comparison.md").write_text("\n".join(lines) + "\n")
    plot_torque_norms(out_dir / "torque_norm_comparison.png", logs, f"{config.name}: ||tau||_inf (Fig. 5)")
    plot_clearance(out_dir / "clearance_comparison.png", clearances, f"{config.name}: clearance")
    return table
