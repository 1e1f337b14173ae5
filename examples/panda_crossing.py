"""The library API on the Panda: fit ellipsoids, build the paper's controller, simulate.

    python examples/panda_crossing.py            # 3 s, writes panda_playback.html and opens it
    python examples/panda_crossing.py --headless --duration 0.5   # what CI runs
    python examples/panda_crossing.py --headless --figure docs/examples/panda_crossing.png   # the gallery's figure
"""

from __future__ import annotations

import argparse
import webbrowser
from pathlib import Path

import numpy as np

from collidability.control import MinimumJerkLine, RedundancyController, Subtask
from collidability.experiment.metrics import clearance_series
from collidability.geometry import fit_link_ellipsoids
from collidability.measures import CollidabilityMeasure, ManipulabilityMeasure
from collidability.obstacles import Scene, SphereObstacle, UniformMotion
from collidability.robot import Robot
from collidability.simulation import Simulator
from collidability.state import RobotState
from collidability.viz.playback import write_playback
from collidability.viz.plots import plot_clearance


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--duration", type=float, default=3.0)
    parser.add_argument("--headless", action="store_true", help="do not open a browser")
    parser.add_argument("--out", type=Path, default=Path("panda_playback.html"))
    parser.add_argument("--figure", type=Path, default=None, help="also write the clearance plot (PNG) here")
    args = parser.parse_args()

    robot = Robot.load("panda")  # fingers locked, end-effector panda_hand_tcp
    ellipsoids = fit_link_ellipsoids(robot)
    q0 = np.array([0.0, -0.3, 0.0, -2.2, 0.0, 2.0, 0.8])
    start = RobotState(robot).update(q0, np.zeros(robot.nv)).ee_position.copy()

    path = MinimumJerkLine(start, displacement=[0.0, 0.25, 0.1], duration=2.0)
    obstacles = Scene([
        SphereObstacle(0.06, UniformMotion(np.array([-0.015, 0.3, 0.709]), np.array([0.0, -0.3, 0.0])), "a"),
    ])
    controller = RedundancyController(
        robot,
        [Subtask(CollidabilityMeasure(robot, ellipsoids), gain=-0.05),  # descend C
         Subtask(ManipulabilityMeasure(), gain=0.1)],                   # ascend H
        gdot_filter_time=0.02,
    )
    log = Simulator(robot, controller, path, obstacles, dt=1e-3).run(q0, None, args.duration)

    clearance = clearance_series(robot, ellipsoids, obstacles.radii, log)
    print(f"steps {log.steps}, max |tau| {np.abs(log.tau).max():.1f} N m, "
          f"min clearance {clearance['collision'].min():.4f} m, "
          f"final tracking error {np.linalg.norm(log.error[-1]):.2e} m")
    if args.figure is not None:
        plot_clearance(args.figure, {"collidability": clearance}, "Panda crossing: clearance to the sphere")
        print(f"wrote {args.figure}")
    write_playback(args.out, robot, ellipsoids, log, obstacles.radii)
    print(f"wrote {args.out}")
    if not args.headless:
        webbrowser.open(args.out.resolve().as_uri())


if __name__ == "__main__":
    main()
