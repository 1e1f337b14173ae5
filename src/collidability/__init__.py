"""collidability: obstacle avoidance for redundant arms with the collidability measure.

Choi & Kim, "Obstacle Avoidance Control for Redundant Manipulators Using Collidability
Measure": the measure (Section 2), the dynamic redundancy controller with torque
saturation (Section 3) and the paper's comparison with the inverse minimum distance; and, beyond
the paper, a torque-level safety filter around the law.

The experiment layer (``load_config``, ``load_controller``, ``run_experiment``, ``compute_metrics``,
``clearance_series``) loads on first use, so importing the controller stays light.
"""

from ._kernel_cache import refresh_stale_caches
from .control.barriers import BarrierRows, PointBounds, RowBarrier
from .control.hold import HoldController
from .control.lookahead import LookaheadSupervisor
from .control.lookahead_settings import LookaheadSettings
from .control.reactive import ReactiveController
from .control.redundancy import ControllerGains, RedundancyController, StepRecord, Subtask
from .control.safety import SafetyFilter, SafetyRecord, SafetySettings
from .control.trajectories import BangBangLine, MinimumJerkLine, PoseTrajectory, TaskSample, Trajectory, WaypointPath
from .errors import CollidabilityError, CollidabilityWarning
from .geometry import Ellipsoid, fit_link_ellipsoids
from .measures import CollidabilityMeasure, ManipulabilityMeasure, MinDistanceMeasure, SceneSample
from .measures.collidability import pair_collidability
from .obstacles import (
    Box,
    Capsule,
    Cylinder,
    HalfSpace,
    Obstacle,
    ObstacleSet,
    Scene,
    SolidEllipsoid,
    Sphere,
    SphereObstacle,
    StaticMotion,
    UniformMotion,
    WaypointMotion,
)
from .robot import Robot
from .simulation import SimulationLog, Simulator
from .state import RobotState
from .tasks import PlanarPositionTask, PoseTask, PositionTask, Task

__version__ = "0.1.0"

refresh_stale_caches()  # before any kernel runs (importing runs none): numba's cache misses cross-module edits

_LAZY = {
    "load_config": ("experiment.config", "load_config"),
    "run_experiment": ("experiment.run", "run_experiment"),
    "load_controller": ("experiment.run", "load_controller"),
    "compute_metrics": ("experiment.metrics", "compute_metrics"),
    "clearance_series": ("experiment.metrics", "clearance_series"),
}


def __getattr__(name: str):
    if name in _LAZY:
        import importlib

        module, attribute = _LAZY[name]
        return getattr(importlib.import_module(f".{module}", __name__), attribute)
    raise AttributeError(f"module 'collidability' has no attribute {name!r}")


__all__ = [
    "BangBangLine", "BarrierRows", "Box", "Capsule", "CollidabilityError", "CollidabilityWarning", "Cylinder", "CollidabilityMeasure", "ControllerGains", "Ellipsoid", "HalfSpace", "HoldController",
    "LookaheadSettings", "LookaheadSupervisor", "ManipulabilityMeasure", "MinDistanceMeasure", "MinimumJerkLine", "Obstacle", "ObstacleSet",
    "PlanarPositionTask", "PointBounds",
    "PoseTask", "PoseTrajectory", "PositionTask", "ReactiveController", "RedundancyController", "Robot", "RowBarrier",
    "RobotState", "SafetyFilter", "SafetyRecord", "SafetySettings", "Scene", "SceneSample", "SimulationLog", "Simulator",
    "SolidEllipsoid", "Sphere", "SphereObstacle", "StaticMotion", "StepRecord", "Subtask", "Task", "TaskSample", "Trajectory",
    "UniformMotion", "WaypointMotion", "WaypointPath", "__version__", "clearance_series", "compute_metrics",
    "fit_link_ellipsoids", "load_config", "load_controller", "pair_collidability", "run_experiment",
]
