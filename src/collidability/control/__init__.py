"""Trajectories, torque saturation and the paper's redundancy controller."""

from .redundancy import ControllerGains, RedundancyController, StepRecord, Subtask
from .saturation import SaturationResult, saturate_nullspace_torque
from .trajectories import (
    BangBangLine,
    MinimumJerkLine,
    PoseTrajectory,
    TaskSample,
    Trajectory,
    WaypointPath,
)

__all__ = [
    "BangBangLine",
    "ControllerGains",
    "MinimumJerkLine",
    "PoseTrajectory",
    "RedundancyController",
    "SaturationResult",
    "StepRecord",
    "Subtask",
    "TaskSample",
    "Trajectory",
    "WaypointPath",
    "saturate_nullspace_torque",
]
