"""Every bundled scene under the paper's law alone and with the safety filter, in both priorities.

Prints the markdown table of docs/safety.md. Run from the repository root:
    python docs/safety/bundled_scenes.py > docs/safety/bundled_scenes.md
"""

from __future__ import annotations

from collidability.experiment.config import bundled_configs, load_config
from collidability.experiment.run import run_variant


def _fmt(value, digits=3):
    if value is None:
        return "-"
    if isinstance(value, bool):
        return "yes" if value else "no"
    if isinstance(value, float):
        return f"{value:.{digits}g}"
    return str(value)


def main() -> None:
    print("| scene | controller | collided | min clearance [m] | min self-clearance [m] | max joint speed / limit "
          "| max tracking error [m] | peak torque inf-norm [N m] | filter active steps | rows gave way (steps) |")
    print("|---|---|---|---|---|---|---|---|---|---|")
    for path in bundled_configs():
        config = load_config(path)
        measure = config.controller.measure
        for variant in (measure, f"{measure}+safety", f"{measure}+safety_task"):
            m = run_variant(config, variant).metrics
            print(f"| {config.name} | {variant} | {_fmt(m['collided'])} | {_fmt(m['min_clearance_m'])} | "
                  f"{_fmt(m['min_self_clearance_m'])} | {_fmt(m['max_joint_speed_over_limit'])} | "
                  f"{_fmt(m['max_tracking_error_m'])} | {_fmt(m['peak_torque_inf_norm_nm'], 4)} | "
                  f"{m['safety_active_steps']} | {m['safety_infeasible_steps']} |", flush=True)


if __name__ == "__main__":
    main()
