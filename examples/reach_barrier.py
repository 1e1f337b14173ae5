"""A barrier of your own: keep the hand within a ball around a work spot, under the safety filter.

    python examples/reach_barrier.py
    python examples/reach_barrier.py --figure docs/examples/reach_barrier.png   # the gallery's figure

The Panda crossing scene's path takes the hand 27 cm from its start. ``WithinReach`` is a
:class:`collidability.RowBarrier` written here, in a few lines: ``h = R - |p - c|`` for the hand
position ``p``, with its rate and its second derivative in the joint accelerations (the hand's
Jacobian and drift, which the state computes for the task). The filter stacks its row with its
own, so the hand stops at the ball's edge while the obstacles are still avoided, and the record
counts its binding rows under its kind, ``reach``.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

import collidability
from collidability.robot_registry import bundled_data_dir


class WithinReach(collidability.RowBarrier):
    """The hand stays within ``radius`` [m] of ``center`` (world frame, [m])."""

    kind = "reach"
    level = "limit"  # ranks with the joint limits, above the task

    def __init__(self, center, radius: float, gain: float = 10.0) -> None:
        self.center, self.radius, self.gain = np.asarray(center, dtype=float), float(radius), gain

    def rows(self, state, scene):
        J, drift = state.J, state.task_drift  # the hand's Jacobian (3, nv) and Jdot v (3,): a position task
        offset = state.ee_position - self.center
        r = np.linalg.norm(offset)
        if r < 0.5 * self.radius:  # far inside: no row (and none to divide by at the centre)
            return self.exponential_rows(np.zeros((0, len(state.v))), [], [], [], self.gain)
        u = offset / r
        v = J @ state.v
        h = self.radius - r
        hdot = -u @ v
        hddot0 = -u @ drift - (v @ v - (u @ v) ** 2) / r  # d/dt (-u . v) at qddot = 0
        return self.exponential_rows((-u @ J)[None, :], [h], [hdot], [hddot0], self.gain)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--radius", type=float, default=0.15, help="the ball's radius [m]")
    parser.add_argument("--figure", type=Path, default=None, help="also write the hand's distance over time (PNG)")
    args = parser.parse_args()

    config = collidability.load_config(bundled_data_dir("configs") / "panda_crossing.yaml")
    start = collidability.load_controller(config, safety=True).state.update(
        np.asarray(config.robot.initial_q), np.zeros(7)).ee_position.copy()
    runs = {}
    for name, barriers in (("filter", []), ("filter and WithinReach", [WithinReach(start, args.radius)])):
        result = collidability.run_experiment(config, safety=True, barriers=barriers)
        log, metrics = result.log, result.metrics
        if metrics.get("error"):
            raise SystemExit(f"{name}: the run stopped: {metrics['error']}")
        distance = np.linalg.norm(log.x_e[: log.steps] - start, axis=1)
        kinds = list(log.row_kinds)
        binding = int((log.safety_active_rows[: log.steps, kinds.index("reach")] > 0).sum()) if "reach" in kinds \
            else 0
        runs[name] = (log.t[: log.steps], distance)
        print(f"{name}: farthest from the start {distance.max():.4f} m (ball radius {args.radius} m), "
              f"least clearance {metrics['min_clearance_m']:.4f} m, collided {metrics['collided']}, "
              f"reach rows binding at {binding} steps, infeasible steps {metrics['safety_infeasible_steps']}")
    if args.figure is not None:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt

        fig, ax = plt.subplots(figsize=(7, 3.2))
        for name, (t, distance) in runs.items():
            ax.plot(t, distance, label=name)
        ax.axhline(args.radius, color="k", lw=0.8, ls="--", label="the ball's radius")
        ax.set(xlabel="t [s]", ylabel="|p - c| [m]", title="The hand's distance from its start")
        ax.legend()
        fig.tight_layout()
        fig.savefig(args.figure, dpi=110)
        print(f"wrote {args.figure}")


if __name__ == "__main__":
    main()
