"""Measures: value and gradient of a scalar of the configuration, read from a RobotState."""

from .base import Measure, MeasureResult, SceneSample, soft_inverse
from .collidability import (
    BRANCH_NAMES,
    CollidabilityMeasure,
    CollidabilityResult,
    pair_collidability,
)
from .manipulability import ManipulabilityMeasure
from .min_distance import MinDistanceMeasure

__all__ = [
    "BRANCH_NAMES",
    "CollidabilityMeasure",
    "CollidabilityResult",
    "ManipulabilityMeasure",
    "Measure",
    "MeasureResult",
    "MinDistanceMeasure",
    "SceneSample",
    "pair_collidability",
    "soft_inverse",
]
