"""The paper's figures (Figs. 3-5) and clearance, as PNG files."""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import TYPE_CHECKING

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np
import pinocchio as pin

from ..obstacles import as_scene
from .regions import region_faces

if TYPE_CHECKING:
    from ..simulation import SimulationLog


def _finish(fig, ax, path: Path, ylabel: str, title: str, **legend) -> Path:
    """Label a time plot, save it as PNG and close it."""
    ax.set_xlabel("t [s]")
    ax.set_ylabel(ylabel)
    ax.set_title(title)
    ax.legend(**legend)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def link_tip_paths(robot, q: np.ndarray, max_samples: int = 400) -> tuple[np.ndarray, list[str]]:
    """(S, J, 3) world origins of every joint along the run (the arm's links), sub-sampled."""
    idx = np.unique(np.linspace(0, len(q) - 1, min(len(q), max_samples)).astype(int))
    data = robot.model.createData()
    out = np.zeros((len(idx), robot.model.njoints - 1, 3))
    for n, k in enumerate(idx):
        pin.forwardKinematics(robot.model, data, q[k])
        for j in range(1, robot.model.njoints):
            out[n, j - 1] = data.oMi[j].translation
    return out, robot.joint_names


def plot_paths(path: Path, robot, log, obstacles, title: str,
               regions: Sequence[tuple[np.ndarray, np.ndarray]] = ()) -> Path:
    """End-effector and link paths with the obstacles (Figs. 3a, 4a): 3-D view and top view.
    ``regions``: the filter's workspace boxes (:meth:`SafetyFilter.regions`), their finite faces
    outlined in red (in the top view, the faces across x and y)."""
    joints, _ = link_tip_paths(robot, log.q)
    fig = plt.figure(figsize=(12, 5.5))
    ax3 = fig.add_subplot(1, 2, 1, projection="3d")
    ax2 = fig.add_subplot(1, 2, 2)
    n_snap = 6
    snaps = np.linspace(0, len(joints) - 1, n_snap).astype(int)
    data = robot.model.createData()
    q_idx = np.linspace(0, log.steps - 1, n_snap).astype(int)
    for i, (s, k) in enumerate(zip(snaps, q_idx)):
        pin.forwardKinematics(robot.model, data, log.q[k])
        pin.updateFramePlacement(robot.model, data, robot.end_effector_id)
        chain = np.vstack([np.zeros(3), joints[s], data.oMf[robot.end_effector_id].translation])
        shade = 0.25 + 0.6 * i / max(n_snap - 1, 1)
        ax3.plot(*chain.T, "-o", color=(0.2, 0.3, shade), ms=2, lw=1.5, alpha=0.8)
        ax2.plot(chain[:, 0], chain[:, 1], "-o", color=(0.2, 0.3, shade), ms=2, lw=1.5, alpha=0.8)
    ax3.plot(*log.x_d.T, "k--", lw=1, label="desired")
    ax3.plot(*log.x_e.T, "r-", lw=1.5, label="end-effector")
    ax2.plot(log.x_d[:, 0], log.x_d[:, 1], "k--", lw=1)
    ax2.plot(log.x_e[:, 0], log.x_e[:, 1], "r-", lw=1.5)
    u, v = np.mgrid[0 : 2 * np.pi : 16j, 0 : np.pi : 8j]
    scene = as_scene(obstacles)  # the spheres are drawn (a half-space has no centre to draw)
    for k, r in zip(scene.sphere_indices, scene.radii):
        centres = log.obstacle_centers[:, k]
        ax3.plot(*centres.T, ":", color="tab:green", lw=1)
        ax2.plot(centres[:, 0], centres[:, 1], ":", color="tab:green", lw=1)
        for s in (0, len(centres) // 2, len(centres) - 1):
            c = centres[s]
            ax3.plot_wireframe(c[0] + r * np.cos(u) * np.sin(v), c[1] + r * np.sin(u) * np.sin(v),
                               c[2] + r * np.cos(v), color="tab:green", lw=0.3, alpha=0.5)
            ax2.add_patch(plt.Circle(c[:2], r, color="tab:green", alpha=0.15 + 0.2 * (s > 0)))
    labelled = False
    for lower, upper in regions:
        for axis, _, low, high in region_faces(lower, upper, log.x_e[: log.steps]):
            a, b = [i for i in range(3) if i != axis]
            corners = np.array([low, low, high, high, low])
            corners[1, a], corners[3, a] = high[a], low[a]
            ax3.plot(*corners.T, "-", color="tab:red", lw=1, alpha=0.7, label=None if labelled else "workspace")
            labelled = True
            if axis < 2:
                ax2.plot(corners[:, 0], corners[:, 1], "-", color="tab:red", lw=1, alpha=0.7)
    ax3.set_xlabel("x [m]")
    ax3.set_ylabel("y [m]")
    ax3.set_zlabel("z [m]")
    ax3.legend(loc="upper left", fontsize=8)
    ax2.set_aspect("equal")
    ax2.set_xlabel("x [m]")
    ax2.set_ylabel("y [m]")
    ax2.set_title("top view (arm snapshots, dark to light in time)", fontsize=9)
    fig.suptitle(title)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def plot_torques(path: Path, log, torque_limits, joint_names, title: str) -> Path:
    """Joint torques over time with their bounds (Figs. 3b, 4b)."""
    fig, ax = plt.subplots(figsize=(9, 4.5))
    for j in range(log.tau.shape[1]):
        ax.plot(log.t, log.tau[:, j], lw=1.2, label=joint_names[j])
    for lim in np.unique(torque_limits):
        ax.axhline(lim, color="grey", ls="--", lw=0.8)
        ax.axhline(-lim, color="grey", ls="--", lw=0.8)
    return _finish(fig, ax, path, "tau [N m]", title, fontsize=8, ncol=2)


def plot_joint_velocities(path: Path, log, velocity_limits, joint_names, title: str) -> Path:
    """Joint velocities over time with their URDF limits (the paper's captions of Figs. 3b and 4b
    say "joint velocities"; its text says torques: both are drawn)."""
    fig, ax = plt.subplots(figsize=(9, 4.5))
    for j in range(log.dq.shape[1]):
        ax.plot(log.t, log.dq[:, j], lw=1.2, label=joint_names[j])
    limits = np.asarray(velocity_limits, dtype=float)
    for lim in np.unique(limits[np.isfinite(limits) & (limits > 0)]):
        ax.axhline(lim, color="grey", ls="--", lw=0.8)
        ax.axhline(-lim, color="grey", ls="--", lw=0.8)
    return _finish(fig, ax, path, "dtheta/dt [rad/s]", title, fontsize=8, ncol=2)


def plot_torque_norms(path: Path, runs: Mapping[str, SimulationLog], title: str = "||tau||_inf (Fig. 5)") -> Path:
    """``||tau||_inf`` over time for several runs (the paper's Fig. 5)."""
    fig, ax = plt.subplots(figsize=(9, 4.5))
    for label, log in runs.items():
        ax.plot(log.t, np.max(np.abs(log.tau), axis=1), lw=1.2, label=label)
    return _finish(fig, ax, path, "||tau||_inf [N m]", title)


def plot_clearance(path: Path, clearances: dict[str, dict], title: str = "clearance") -> Path:
    """Minimum signed distance between the arm and the obstacles over time (coal)."""
    fig, ax = plt.subplots(figsize=(9, 4.5))
    for label, c in clearances.items():
        ax.plot(c["t"], c["collision"], lw=1.3, label=f"{label}: collision geometry")
        ax.plot(c["t"], c["ellipsoid"], lw=0.9, ls="--", label=f"{label}: ellipsoids")
    ax.axhline(0.0, color="red", lw=0.8)
    return _finish(fig, ax, path, "min distance [m]", title, fontsize=8)


def plot_run(out: Path, experiment, result) -> list[Path]:
    """All per-run figures into ``out``."""
    log, robot = result.log, experiment.robot
    label = f"{experiment.config.name}: {experiment.measure}"
    return [
        plot_paths(out / "paths.png", robot, log, experiment.obstacles, f"{label}: paths",
                   experiment.regions()),
        plot_torques(out / "torques.png", log, experiment.controller.torque_limits, robot.joint_names,
                     f"{label}: joint torques"),
        plot_joint_velocities(out / "joint_velocities.png", log, robot.model.velocityLimit, robot.joint_names,
                              f"{label}: joint velocities"),
        plot_torque_norms(out / "torque_norm.png", {experiment.measure: log}),
        plot_clearance(out / "clearance.png", {experiment.measure: result.clearance}, f"{label}: clearance"),
    ]
