"""Any URDF of example-robot-data: nine arms that no bundled config uses, each from a config that
names only the URDF, the end-effector and ``locked_joints: off_chain``, with a sphere crossing in
front of the end-effector, run with the safety filter: no collision and every limit kept.

What each arm needed once, and what the loader now does about it: visual-only links (SO-100's
gripper and jaw, PR2's wrist roll, Baxter's hand camera) get their visual shapes as collision
geometry; Centauro's 2 484-vertex pelvis hull is built with polygon faces; SO-100's ``gripper``
joint, named like a link, locks; mimic joints keep their relation when locked; a neutral pose
that is singular or outside the limits is moved and said; PR2's effort limits, below gravity at
the start, are named (its arms are spring-counterbalanced: with gravity off it keeps them).
"""

import numpy as np
import pytest

from collidability.experiment.config import config_from_dict
from collidability.experiment.run import build_experiment, run_experiment
from collidability.robot_registry import example_robot_data_share

SHARE = example_robot_data_share()
ARMS = {
    "ur3": ("ur_description/urdf/ur3_robot.urdf", "tool0"),
    "ur10": ("ur_description/urdf/ur10_robot.urdf", "tool0"),
    "so100": ("so_arm_description/urdf/so100.urdf", "gripper"),
    "so101": ("so_arm_description/urdf/so101.urdf", "gripper_frame_link"),
    "baxter_left": ("baxter_description/urdf/baxter.urdf", "left_gripper"),
    "tiago_arm": ("tiago_description/robots/tiago.urdf", "arm_tool_link"),
    "pr2_left": ("pr2_description/urdf/pr2.urdf", "l_gripper_tool_frame"),
    "romeo_left": ("romeo_description/urdf/romeo.urdf", "l_wrist"),
    "centauro_arm": ("centauro_description/urdf/centauro.urdf", "arm1_8"),
}
DURATION = 0.6


def arm_config(name: str, **robot) -> dict:
    urdf, end_effector = ARMS[name]
    return {"name": name,
            "robot": {"urdf": str(SHARE / "example-robot-data" / "robots" / urdf), "end_effector": end_effector,
                      "locked_joints": "off_chain", **robot},
            "task": {"trajectory": {"type": "minimum_jerk", "duration": 1.0, "displacement": [0.0, 0.0, 0.03]}},
            "simulation": {"duration": DURATION}}


def with_crossing_sphere(data: dict) -> dict:
    """``data`` with a sphere that crosses downwards just outside the end-effector's start, away
    from the body: its size and speed scale with the arm's reach."""
    experiment = build_experiment(config_from_dict(data))
    state = experiment.simulator.state
    ee = state.ee_position.copy()
    shoulder = state.joint_placement(1).translation
    outward = np.array([*(ee - shoulder)[:2], 0.0])
    outward /= np.linalg.norm(outward)
    size = float(np.clip(0.5 * np.linalg.norm(ee - shoulder), 0.1, 0.3))
    radius = 0.25 * size
    start = ee + outward * (radius + 0.3 * size) + np.array([0.0, 0.0, 1.5 * size])
    return {**data, "obstacles": [{"name": "ball", "radius": radius,
                                   "motion": {"type": "uniform", "start": start.tolist(),
                                              "velocity": [0.0, 0.0, -2.5 * size / DURATION]}}]}


def assert_safe(metrics: dict) -> None:
    assert metrics["error"] is None
    assert metrics["collided"] is False, metrics["hit_link"]
    assert metrics["joint_limit_events"] == 0
    assert metrics["max_joint_speed_over_limit"] <= 1.0 + 1e-9
    assert metrics["torque_bound_violations"] == 0


@pytest.mark.parametrize("name", [n for n in ARMS if n != "pr2_left"])
def test_an_example_robot_data_arm_runs_with_the_filter_from_its_urdf_end_effector_and_locks(name):
    data = with_crossing_sphere(arm_config(name))
    result = run_experiment(config_from_dict(data), None, safety=True)
    assert_safe(result.metrics)
    assert result.metrics["min_clearance_m"] < 0.3  # the sphere came near: the filter had work to do


def test_pr2s_torque_limits_below_gravity_are_named_and_its_counterbalanced_arm_keeps_every_limit():
    experiment = build_experiment(config_from_dict(arm_config("pr2_left")))
    assert any("cannot hold the start pose against gravity (l_shoulder_lift_joint needs" in w
               for w in experiment.warnings)
    data = with_crossing_sphere(arm_config("pr2_left", gravity=[0.0, 0.0, 0.0]))
    result = run_experiment(config_from_dict(data), None, safety=True)
    assert_safe(result.metrics)
    assert not any("gravity" in w for w in result.metrics.get("warnings", []))


def test_what_the_loader_did_is_said():
    so100 = build_experiment(config_from_dict(arm_config("so100")))
    assert {"gripper", "jaw"} <= set(so100.robot.link_names)  # visual-only: now bodies
    assert any("visual geometry only" in w and "jaw" in w for w in so100.warnings)
    assert "gripper (joint)" not in so100.robot.joint_names  # the joint named like the link is locked
    centauro = build_experiment(config_from_dict(arm_config("centauro_arm")))
    assert any("neutral pose is at or outside the position limits" in w for w in centauro.warnings)
