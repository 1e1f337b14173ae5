"""A sweep's run store: one JSON file per (scene, variant) under ``runs/``, written atomically, with
a key of what determines the run, so a resume reuses only what still holds; the folder's owner check;
and the ``results.csv`` table."""

from __future__ import annotations

import copy
import csv
import hashlib
import json
import os
import tempfile
import time
from collections.abc import Callable
from pathlib import Path

from ..errors import CollidabilityError
from .config import ExperimentConfig
from .scene_families import FAMILIES, SceneDraw

TABLE_COLUMNS = [
    "family", "scene", "measure", "robot", "collided", "hit_link", "avoidable", "stuck", "diverged",
    "min_clearance_m", "min_clearance_ellipsoid_m",
    "peak_torque_inf_norm_nm", "mean_torque_inf_norm_nm", "nullspace_torque_integral", "max_tracking_error_m",
    "rms_tracking_error_m", "final_tracking_error_m", "torque_bound_violations", "saturated_steps",
    "infeasible_steps", "damped_steps", "penetration_steps", "speed_limited_steps", "max_joint_speed_over_limit",
    "min_self_clearance_m", "joint_limit_events", "safety_active_steps", "safety_infeasible_steps",
    "max_safety_slack", "mean_safety_intervention_nm", "speed_violation_steps", "mean_manipulability",
    "min_manipulability", "lookahead_backup_steps", "lookahead_switches", "lookahead_checks", "steps", "error",
]


BOOL_COLUMNS = ("collided", "avoidable", "stuck", "diverged")


# Bump when a change to the simulation or the metrics changes what a stored run would hold: a
# resume then runs every stored run again instead of mixing old and new results.
METRICS_VERSION = 4  # 4: families, stuck, diverged, manipulability, speed violation steps


# Bump when a change to the safety filter changes what it does: a resume then runs the filtered
# variants (``+safety``, ``+safety_task``, ``escape``) again and keeps the stored runs of the others.
FILTER_VERSION = 3  # 2: priority "safety" lexicographic where rows give way; 3: its QPs hardened


# Bump when a change to the look-ahead supervisor changes what it does: a resume then runs the
# ``+lookahead`` variants again.
LOOKAHEAD_VERSION = 1


def run_key(config: dict, measure: str) -> str:
    """What determines a run: the scene's full config, the variant, :data:`METRICS_VERSION`, for a
    variant with the safety filter :data:`FILTER_VERSION`, and for a ``+lookahead`` one
    :data:`LOOKAHEAD_VERSION` (a SHA-256 of their canonical JSON)."""
    from .variants import parse_variant

    what: dict = {"config": _without_later_defaults(config), "measure": measure,
                  "metrics_version": METRICS_VERSION}
    variant = parse_variant(measure)
    if variant.safety:
        what["filter_version"] = FILTER_VERSION
    if variant.lookahead and LOOKAHEAD_VERSION > 1:  # version 1, the first stored runs, adds nothing
        what["lookahead_version"] = LOOKAHEAD_VERSION
    text = json.dumps(what, sort_keys=True, separators=(",", ":"))
    return hashlib.sha256(text.encode()).hexdigest()


def _later_defaults() -> dict[tuple[str, ...], object]:
    """Config keys added after the first stored studies, each with its default (the whole
    look-ahead block first: a nested key of it that :func:`_since_base_keys` lists is gone with it)."""
    from .config import LookaheadConfig

    return {("controller", "safety", "lookahead"): LookaheadConfig().model_dump(),
            ("robot", "locked_q"): None, ("controller", "influence_distance"): None, **_since_base_keys()}


def _since_base_keys() -> dict[tuple[str, ...], object]:
    """Config keys added after sweep folders began to store their base config's key, each with its
    default. Add every new key here, so that a sweep folder keeps its owner (and its runs, their
    keys) across versions while the key is left at its default."""
    return {("controller", "safety", "lookahead", "concurrent"): False, ("controller", "safety", "workspace"): None}


def _without_later_defaults(config: dict, later: dict[tuple[str, ...], object] | None = None) -> dict:
    """``config`` without the keys of ``later`` (default :func:`_later_defaults`) that hold their
    defaults: a config that leaves them alone keeps the keys it had before they existed."""
    out = config
    for path, default in (_later_defaults() if later is None else later).items():
        node = out  # (a key an earlier entry removed is gone here too)
        for key in path[:-1]:
            node = node.get(key, {}) if isinstance(node, dict) else {}
        if not isinstance(node, dict) or path[-1] not in node or node[path[-1]] != default:
            continue
        if out is config:
            out = copy.deepcopy(config)
        parent = out
        for key in path[:-1]:
            parent = parent[key]
        del parent[path[-1]]
    return out


def run_path(runs_dir: Path, index: int, measure: str, family: str = "collision_course") -> Path:
    """``runs/scene0003_<measure>.json`` for the collision-course family (as before families
    existed), ``runs/<family>0003_<measure>.json`` for the others."""
    stem = "scene" if family == "collision_course" else family
    return runs_dir / f"{stem}{index:04d}_{measure}.json"


def write_json_atomically(path: Path, data: dict) -> None:
    """Write to a temporary file beside ``path``, then rename: a crash leaves the old file or
    the new one, never half of one."""
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=path.name + ".", suffix=".tmp")
    try:
        with os.fdopen(fd, "w") as f:
            json.dump(data, f, indent=1)
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise


def _stale_with_key(path: Path, key: str) -> Path | None:
    """The newest run in ``runs/stale/`` that was stored at ``path`` with ``key``, if any."""
    stale = path.parent / "stale"
    if not stale.is_dir():
        return None
    for candidate in sorted(stale.glob(f"{path.name}.*"), reverse=True):
        try:
            if json.loads(candidate.read_text()).get("key") == key:
                return candidate
        except (ValueError, UnicodeDecodeError, AttributeError, OSError):
            continue
    return None


def stored_run(path: Path, key: str, log: Callable[[str], None],
               warn: Callable[[str], None] | None = None) -> dict | None:
    """The run stored at ``path`` if it is whole and has ``key``; otherwise ``None`` (run it again).

    A file that does not parse is moved aside to ``runs/corrupt/`` and named in ``warn``
    (default: ``log``); one stored for another scene config, variant or metrics version is moved to
    ``runs/stale/``, named in ``log`` and run again. A stale run whose key matches again (a
    sweep back at an earlier config) is moved back and reused.
    """
    warn = warn or log
    if not path.is_file():
        earlier = _stale_with_key(path, key)
        if earlier is None:
            return None
        os.replace(earlier, path)
        log(f"{path}: reused from {earlier} (stored with this run's key)")
    try:
        row = json.loads(path.read_text())
        if not isinstance(row, dict):
            raise ValueError("not a JSON object")
    except (ValueError, UnicodeDecodeError) as exc:
        corrupt = path.parent / "corrupt"
        corrupt.mkdir(exist_ok=True)
        target = corrupt / f"{path.name}.{int(time.time() * 1000)}"
        os.replace(path, target)
        warn(f"{path}: unreadable ({type(exc).__name__}: {exc}); moved to {target}, running it again")
        return None
    if row.get("key") != key:
        stale = path.parent / "stale"
        stale.mkdir(exist_ok=True)
        target = stale / f"{path.name}.{int(time.time() * 1000)}"
        os.replace(path, target)
        earlier = _stale_with_key(path, key)
        if earlier is not None:
            os.replace(earlier, path)
            log(f"{path}: stored for another scene config, variant or metrics version (moved to {target}); "
                f"reused {earlier}, stored with this run's key")
            return json.loads(path.read_text())
        log(f"{path}: stored for another scene config, variant or metrics version (moved to {target}); "
            "running it again")
        return None
    return row


def base_config_key(base: ExperimentConfig) -> str:
    """A SHA-256 of the base config's content (its file's path aside; the keys of
    :func:`_since_base_keys`, and an obstacle motion's ``angular_velocity``, left out where they
    hold their defaults: added later, they leave a folder's key as it was)."""
    content = _without_later_defaults(base.model_dump(mode="json"), _since_base_keys())
    for obstacle in content.get("obstacles") or []:  # turning shapes came later: a still one's spin is left out
        motion = obstacle.get("motion") if isinstance(obstacle, dict) else None
        if isinstance(motion, dict) and motion.get("angular_velocity") == [0.0, 0.0, 0.0]:
            del motion["angular_velocity"]
    text = json.dumps(content, sort_keys=True, separators=(",", ":"))
    return hashlib.sha256(text.encode()).hexdigest()


def check_owner(out_dir: Path, base: ExperimentConfig, seed: int) -> None:
    """Refuse to run into a sweep folder that belongs to another sweep (another seed or base
    config), naming the difference: its ``results.csv``, ``report.md`` and ``scenes.json``
    would be replaced. More scenes or other families with the same seed and base are the same
    sweep, grown."""
    path = out_dir / "scenes.json"
    if not path.is_file():
        return
    try:
        stored = json.loads(path.read_text())
    except (ValueError, UnicodeDecodeError, OSError):
        return  # unreadable: nothing to protect; it is written anew
    if not isinstance(stored, dict):
        return
    differences = []
    if stored.get("seed") != seed:
        differences.append(f"seed {stored.get('seed')} there, {seed} here")
    if stored.get("base_key") is not None and stored["base_key"] != base_config_key(base):
        differences.append(f"another base config (there: {stored.get('base')}, here: {base.source})")
    elif stored.get("base_key") is None and stored.get("base") != base.source:
        differences.append(f"base config {stored.get('base')} there, {base.source} here")
    if differences:
        raise CollidabilityError(f"{out_dir} holds another sweep ({'; '.join(differences)}); its results would be "
                                 "replaced. Give --out a new folder, or remove that one")


def collect_rows(runs_dir: Path, scenes: list[SceneDraw], measures: list[str]) -> list[dict]:
    """The stored rows of ``scenes`` x ``measures``, each with ``family`` and, where the scene's
    escape check ran, ``avoidable`` (the escape check did not collide)."""
    rows = []
    for scene in scenes:
        mine = []
        for measure in measures:
            path = run_path(runs_dir, scene.index, measure, scene.family)
            if path.is_file():
                row = json.loads(path.read_text())
                row.setdefault("family", scene.family)
                mine.append(row)
        escape = next((r for r in mine if r["measure"] == "escape" and not r.get("error")), None)
        for row in mine:
            row["avoidable"] = None if escape is None or escape.get("collided") is None else not escape["collided"]
        rows += mine
    return rows


def write_table(path: Path, rows: list[dict]) -> None:
    with open(path, "w", newline="") as f:
        writer = csv.DictWriter(f, fieldnames=TABLE_COLUMNS, extrasaction="ignore")
        writer.writeheader()
        order = {f: i for i, f in enumerate(FAMILIES)}
        for row in sorted(rows, key=lambda r: (order.get(r.get("family") or "", -1), r["scene"], r["measure"])):
            writer.writerow({k: row.get(k) for k in TABLE_COLUMNS})


def read_table(path: Path) -> list[dict]:
    """The rows of a ``results.csv`` written by :func:`write_table`, with their types back."""
    if not path.is_file():
        raise CollidabilityError(f"no results table at {path}; run the sweep first")
    text_columns = {"family", "measure", "robot", "hit_link", "error"}
    rows = []
    with path.open(newline="") as f:
        for line, raw in enumerate(csv.DictReader(f), start=2):
            row: dict = {}
            for key, value in raw.items():
                try:
                    if key in text_columns:
                        row[key] = value or None
                    elif key in BOOL_COLUMNS:
                        if value not in ("", None, "True", "False"):
                            raise ValueError(value)
                        row[key] = None if value in ("", None) else value == "True"
                    elif key in ("scene", "steps"):
                        row[key] = int(value) if value else None
                    else:
                        row[key] = float(value) if value not in ("", None) else None
                except (TypeError, ValueError):
                    kind = "True or False" if key in BOOL_COLUMNS else \
                        ("an integer" if key in ("scene", "steps") else "a number")
                    raise CollidabilityError(f"{path}, line {line}, column {key!r}: {value!r} is not {kind} (or "
                                             "empty); mend the cell, or rerun the sweep without --report-only") from None
            rows.append(row)
    return rows
