"""Load a written result folder back: the experiment it came from and its log."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import yaml

from ..errors import CollidabilityError
from ..simulation import SimulationLog


def load_result(result_dir: Path, config_from_dict):
    """``(experiment, log)`` from ``result_dir/config.yaml`` and ``trajectory.npz``."""
    from .run import build_experiment

    result_dir = Path(result_dir)
    cfg_path, npz_path = result_dir / "config.yaml", result_dir / "trajectory.npz"
    for p in (cfg_path, npz_path):
        if not p.is_file():
            raise CollidabilityError(f"{p} not found: give a folder written by 'collidability run'")
    cfg = config_from_dict(yaml.safe_load(cfg_path.read_text()), str(cfg_path))
    experiment = build_experiment(cfg)
    data = np.load(npz_path)
    n = len(data["t"])
    empty = SimulationLog.allocate(n, experiment.robot.nq, experiment.robot.nv, experiment.robot.task_dim,
                                   len(experiment.obstacles), [], float(cfg.simulation.dt))
    fields = {k: data[k] for k in SimulationLog.__dataclass_fields__ if k in data.files}
    for name, value in empty.__dict__.items():  # files from older versions lack some arrays
        if isinstance(value, np.ndarray):
            fields.setdefault(name, data["tau"] if name == "tau_nominal" else value)
    kinds = tuple(str(k) for k in data["safety_row_kinds"]) if "safety_row_kinds" in data.files else \
        experiment.simulator.reactive.row_kinds
    log = SimulationLog(**fields, steps=n, dt=float(cfg.simulation.dt), engine=cfg.simulation.engine, row_kinds=kinds)
    return experiment, log
