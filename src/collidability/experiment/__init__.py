"""Experiments: YAML configs, building and running them, metrics."""

from .config import ExperimentConfig, default_config_path, load_config
from .run import Experiment, RunResult, build_experiment, run_experiment

__all__ = [
    "Experiment",
    "ExperimentConfig",
    "RunResult",
    "build_experiment",
    "default_config_path",
    "load_config",
    "run_experiment",
]
