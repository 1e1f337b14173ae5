"""Experiments: YAML configs, building and running them, metrics."""

from .config import ExperimentConfig, load_config, default_config_path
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
