"""The Panda crossing scene under a ceiling: the hand's path rises 10 cm, a workspace box
(``controller.safety.workspace``) holds it 3.7 cm above its start. Prints, with and without the
box: the hand's highest point, the final tracking error, the least clearance, the filter's
binding workspace rows and its infeasible steps, the speed and position limits, the torque
bound violations, and the wall time.

Run: python docs/safety/workspace_ceiling.py
"""

from __future__ import annotations

from collidability.experiment.config import WorkspaceConfig, load_config
from collidability.experiment.run import run_experiment
from collidability.robot_registry import bundled_data_dir

CEILING = 0.45  # [m], world z; the hand starts at 0.4126 m
MARGIN = 0.005  # [m]


def main() -> None:
    config = load_config(bundled_data_dir("configs") / "panda_crossing.yaml")
    config.controller.safety.enabled = True
    boxed = config.model_copy(deep=True)
    boxed.controller.safety.workspace = WorkspaceConfig(upper=[None, None, CEILING], margin=MARGIN)
    print(f"ceiling z = {CEILING} m, margin {MARGIN} m")
    print("| run | highest hand z [m] | final error [m] | least clearance [m] | workspace rows binding | "
          "infeasible steps | speed violations | joint-limit events | torque violations | wall time [s] |")
    print("|---|---|---|---|---|---|---|---|---|---|")
    for name, cfg in (("filter", config), ("filter and workspace box", boxed)):
        result = run_experiment(cfg)
        log, metrics = result.log, result.metrics
        n = log.steps
        kinds = list(log.row_kinds)
        binding = int((log.safety_active_rows[:n, kinds.index("workspace")] > 0).sum()) if "workspace" in kinds \
            else 0
        print(f"| {name} | {log.x_e[:n, 2].max():.5f} | {metrics['final_tracking_error_m']:.3g} | "
              f"{metrics['min_clearance_m']:.4f} | {binding} steps | {metrics['safety_infeasible_steps']} | "
              f"{metrics['speed_violation_steps']} | {metrics['joint_limit_events']} | "
              f"{metrics['torque_bound_violations']} | {metrics['wall_time_s']:.2f} |")


if __name__ == "__main__":
    main()
