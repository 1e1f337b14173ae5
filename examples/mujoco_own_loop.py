"""The controller in your own MuJoCo loop: the paper's scene, MuJoCo steps, our torques.

    python examples/mujoco_own_loop.py                 # 6 s of the bundled paper scene
    python examples/mujoco_own_loop.py --duration 1 --safety
    python examples/mujoco_own_loop.py --figure docs/examples/mujoco_own_loop.png   # the gallery's figure

Needs ``pip install "collidability[mujoco]"``. The MuJoCo model is built from the robot's
Pinocchio model (``collidability.engines.mujoco_engine.build_model``), with the scene's spheres as
mocap bodies; any MjModel whose joints are the arm's, in the same order, works the same way.
Each step reads (q, v) from MuJoCo, feeds the spheres' positions and velocities to the
controller as perception would, and applies its torque through ``qfrc_applied``.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import mujoco
import numpy as np

import collidability
from collidability.engines.mujoco_engine import build_model


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--duration", type=float, default=6.0)
    parser.add_argument("--safety", action="store_true", help="with the safety filter on")
    parser.add_argument("--figure", type=Path, default=None, help="also write ||tau||_inf over time (PNG) here")
    args = parser.parse_args()

    config = collidability.load_config()  # the bundled paper scene
    ctrl = collidability.load_controller(config, safety=args.safety or None)
    dt, obstacles = config.simulation.dt, ctrl.obstacles
    model = build_model(ctrl.robot, obstacles.radii, obstacles.sample(0.0).spheres.positions, dt)
    data = mujoco.MjData(model)
    data.qpos[:] = config.robot.initial_q

    contact_steps, peak_torque, torque_norms = 0, 0.0, []
    for k in range(int(round(args.duration / dt))):
        t = k * dt
        positions, velocities = obstacles.sample(t).spheres[:2]  # your perception goes here
        data.mocap_pos[:] = positions
        ctrl.set_obstacles(positions, velocities)
        tau = ctrl.compute(t, data.qpos.copy(), data.qvel.copy())
        data.qfrc_applied[:] = tau
        mujoco.mj_step(model, data)
        contact_steps += data.ncon > 0
        peak_torque = max(peak_torque, float(np.abs(tau).max()))
        torque_norms.append(float(np.abs(tau).max()))
    error = np.linalg.norm(ctrl.last_step.error)
    print(f"steps {k + 1}, contact steps {contact_steps}, peak |tau| {peak_torque:.1f} N m, "
          f"final tracking error {error:.2e} m")
    if args.figure is not None:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt

        fig, ax = plt.subplots(figsize=(7, 3.2))
        ax.plot(np.arange(len(torque_norms)) * dt, torque_norms)
        ax.set(xlabel="t [s]", ylabel="||tau||_inf [N m]", title="The paper's scene in MuJoCo: torque")
        fig.tight_layout()
        fig.savefig(args.figure, dpi=110)
        print(f"wrote {args.figure}")


if __name__ == "__main__":
    main()
