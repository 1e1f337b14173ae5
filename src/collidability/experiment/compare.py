"""The paper's comparison: one scene under several measures, side by side."""

from __future__ import annotations

import json
from pathlib import Path

from .config import ExperimentConfig
from .run import run_experiment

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
]


def _fmt(v) -> str:
    if isinstance(v, bool) or v is None:
        return str(v)
    if isinstance(v, float):
        return f"{v:.4g}"
    return str(v)


def compare_measures(config: ExperimentConfig, out_dir: Path, measures: list[str], duration: float | None = None,
                     progress: bool = False, playback: bool | None = None) -> dict[str, dict]:
    """Run ``config`` under each measure into ``out_dir/<measure>``; write the tables and Fig. 5."""
    from ..viz.plots import plot_clearance, plot_torque_norms

    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    table: dict[str, dict] = {}
    logs, clearances = {}, {}
    for measure in measures:
        result = run_experiment(config, out_dir / measure, measure, duration, progress=progress, playback=playback)
        table[measure] = result.metrics
        logs[measure] = result.log
        clearances[measure] = result.clearance
    (out_dir / "comparison.json").write_text(json.dumps(table, indent=2))
    lines = [f"# {config.name}: comparison", "", "| metric | " + " | ".join(measures) + " |",
             "|---|" + "---|" * len(measures)]
    for key, label in TABLE_KEYS:
        lines.append(f"| {label} | " + " | ".join(_fmt(table[m].get(key)) for m in measures) + " |")
    (out_dir / "comparison.md").write_text("\n".join(lines) + "\n")
    plot_torque_norms(out_dir / "torque_norm_comparison.png", logs, f"{config.name}: ||tau||_inf (Fig. 5)")
    plot_clearance(out_dir / "clearance_comparison.png", clearances, f"{config.name}: clearance")
    return table
