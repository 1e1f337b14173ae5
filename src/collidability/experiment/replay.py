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
    fields = {k: data[k] for k in SimulationLog.__dataclass_fields__ if k in data.files}
    n = len(data["t"])
    for name in ("penetration", "saturated", "infeasible", "damped", "speed_limited"):  # files from older versions
        fields.setdefault(name, np.zeros(n, bool))
    log = SimulationLog(**fields, steps=len(data["t"]), dt=float(cfg.simulation.dt))
    return experiment, log
