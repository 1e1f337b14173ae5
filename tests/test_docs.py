"""The documentation site's promises: every public name documented and in the API reference, every
config key with a meaning, the metrics declaration true to what a run writes, and an example page for
every script. ``.ci/run`` builds the site itself with ``mkdocs build --strict``."""

from __future__ import annotations

import inspect
import json
import re
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import yaml

import collidability
from collidability.errors import CollidabilityError
from collidability.experiment.config import ExperimentConfig, load_config
from collidability.experiment.config_reference import config_keys, config_reference
from collidability.experiment.outputs import METRICS, TRAJECTORY_ARRAYS, declared

ROOT = Path(__file__).resolve().parents[1]
DOCS = ROOT / "docs"


def _api_directives() -> set[str]:
    return {m for page in (DOCS / "api").glob("*.md") for m in re.findall(r"^::: ([\w.]+)", page.read_text(), re.M)}


@pytest.mark.parametrize("name", [n for n in collidability.__all__ if n != "__version__"])
def test_every_public_name_has_a_docstring_and_a_reference_entry(name):
    obj = getattr(collidability, name)
    doc = inspect.getdoc(obj)
    assert doc, f"collidability.{name} has no docstring"
    assert not doc.startswith(f"{name}("), f"collidability.{name} has only the dataclass's generated signature"
    where = {f"collidability.{name}", f"{obj.__module__}.{obj.__qualname__}"}
    assert where & _api_directives(), f"collidability.{name} is on no page of docs/api/ (add '::: collidability.{name}')"


def test_every_config_key_has_a_meaning():
    missing = [k.path for k in config_keys() if not k.meaning.strip()]
    assert not missing, f"schema keys without a docstring: {missing}"


def _dumped_paths(value, prefix: str = "") -> set[str]:
    """Key paths of a dumped config, in the reference's notation without the ``{type: x}`` tags."""
    if isinstance(value, dict):
        out = set()
        for key, item in value.items():
            path = f"{prefix}.{key}" if prefix else key
            out |= {path} | _dumped_paths(item, path)
        return out
    if isinstance(value, list) and value and isinstance(value[0], dict):
        return set().union(*(_dumped_paths(item, prefix + "[]") for item in value))
    return set()


@pytest.mark.parametrize("config", sorted(p.name for p in (ROOT / "configs").glob("*.yaml")))
def test_the_config_reference_lists_every_key_a_bundled_config_holds(config):
    """Every key of a bundled config, defaults filled in, is a row of the reference (so a key added to
    the schema cannot be missed by the generator)."""
    dumped = load_config(ROOT / "configs" / config).model_dump(exclude={"source"})
    overrides = dumped["ellipsoids"].pop("overrides", {})  # a mapping: its keys are link names
    listed = {re.sub(r"\{type: \w+\}", "", k.path) for k in config_keys()}
    paths = _dumped_paths(dumped) | {f"ellipsoids.overrides.<name>.{k}" for o in overrides.values() for k in o}
    assert paths - listed == set()
    assert "controller.safety.lookahead.spread_steps" in listed and "obstacles[].motion.velocity" in listed


def test_config_reference_rows_name_types_and_defaults():
    text = config_reference()
    assert "| `simulation.dt` | float | `0.001` |" in text
    assert "| `robot.gravity` | [x, y, z] | `[0.0, 0.0, -9.81]` |" in text
    assert "| `simulation.duration` | float | required |" in text
    # every model field, walked independently from the JSON schema's property names
    properties = set()

    def walk(schema, defs):
        for name, sub in schema.get("properties", {}).items():
            properties.add(name)
            for ref in re.findall(r'"\$ref": "#/\$defs/(\w+)"', json.dumps(sub)):
                if ref not in seen:
                    seen.add(ref)
                    walk(defs[ref], defs)

    seen: set[str] = set()
    schema = ExperimentConfig.model_json_schema()
    walk(schema, schema["$defs"])
    leaves = {k.path.rsplit(".", 1)[-1].split("{")[0] for k in config_keys()}
    assert properties - {"source"} <= leaves


@pytest.fixture(scope="module")
def short_run(tmp_path_factory):
    """The paper's scene for a few steps, with the filter and its look-ahead on."""
    from collidability.experiment.run import run_experiment

    out = tmp_path_factory.mktemp("run")
    config = load_config()
    config.simulation.duration = 0.02
    config.controller.safety.enabled = True
    config.controller.safety.lookahead.enabled = True
    config.outputs.plots = config.outputs.playback = False
    run_experiment(config, out)
    return json.loads((out / "metrics.json").read_text()), dict(np.load(out / "trajectory.npz"))


def test_metrics_declaration_is_what_a_run_writes(short_run):
    metrics, _ = short_run
    undeclared = [k for k in metrics if not declared(METRICS, k)]
    assert not undeclared, f"metrics.json fields missing from collidability.experiment.outputs.METRICS: {undeclared}"
    unwritten = [o.name for o in METRICS if not o.when and o.name not in metrics]
    assert not unwritten, f"declared as always written, but not in metrics.json: {unwritten}"


def test_trajectory_declaration_is_what_a_run_writes(short_run):
    _, arrays = short_run
    undeclared = [k for k in arrays if not declared(TRAJECTORY_ARRAYS, k)]
    assert not undeclared, f"trajectory.npz arrays missing from TRAJECTORY_ARRAYS: {undeclared}"
    unwritten = [o.name for o in TRAJECTORY_ARRAYS if not o.when and "<" not in o.name and o.name not in arrays]
    assert not unwritten, f"declared, but not in trajectory.npz: {unwritten}"
    assert any(k.startswith("measure_") for k in arrays)
    assert not declared(TRAJECTORY_ARRAYS, "not_an_array")


def test_a_log_array_declares_its_metric_once():
    """A per-step array's declared reductions reach metrics.json's values and METRICS, and a bad
    reduction is refused by name."""
    from dataclasses import fields

    from collidability.control.redundancy import StepRecord
    from collidability.control.safety_settings import SafetyRecord
    from collidability.simulation_log import (
        REDUCTIONS,
        SAFETY_RECORD_FIELDS,
        STEP_RECORD_FIELDS,
        RunMetric,
        SimulationLog,
    )

    log = SimulationLog.allocate(5, 1, 1, 3, 0, [], 0.01)
    assert log.run_metrics()["saturated_steps"] == 0
    log.steps = 0
    assert {m.name: log.run_metrics()[m.name] for m, _, _ in SimulationLog.declared_metrics()} == \
        {m.name: REDUCTIONS[m.reduce] for m, _, _ in SimulationLog.declared_metrics()}
    log.steps = 4
    log.saturated[:5] = [True, False, True, True, True]  # the fifth row is not filled
    log.manipulability[:4] = [0.3, 0.1, 0.5, 0.3]
    log.safety_task_slack[:4] = [0.0, 2.0, 1.0, 0.0]
    values = log.run_metrics()
    assert values["saturated_steps"] == 3
    assert values["mean_manipulability"] == pytest.approx(0.3) and values["min_manipulability"] == 0.1
    assert values["max_task_slack"] == 2.0 and values["infeasible_steps"] == 0
    declared_here = {m.name for m, _, _ in SimulationLog.declared_metrics()}
    assert declared_here <= {o.name for o in METRICS}
    units = {o.name: o.unit for o in METRICS}
    assert all(units[m.name] == unit for m, _, unit in SimulationLog.declared_metrics())
    # every record field but the time, the torque and the measures is logged under its own name
    assert set(STEP_RECORD_FIELDS) == {f.name for f in fields(StepRecord)} - {"time", "tau", "measure_values"}
    assert set(SAFETY_RECORD_FIELDS) == {f.name for f in fields(SafetyRecord)} - {
        "tau", "tau_nominal", "dropped_rows", "min_obstacle_distance"}
    with pytest.raises(CollidabilityError, match=r"reduce 'median' is not one of \['max', 'mean', 'min', 'steps'\]"):
        RunMetric("median_speed", "median", "The median speed.")


def test_a_filter_record_field_declared_logged_is_the_logs_array_with_that_declaration():
    """The filter's ``safety_<name>`` arrays are made from ``SafetyRecord``'s ``logged``
    declarations (declared once, there): the same metadata, at their place after
    ``speed_limited``, filled with the declared value; a bad ``axes`` is refused by name."""
    from dataclasses import fields

    from collidability.control.safety_settings import SafetyRecord
    from collidability.log_schema import logged
    from collidability.simulation_log import SimulationLog

    declared = {f.name: f.metadata["log"] for f in fields(SafetyRecord) if "log" in f.metadata}
    log_fields = {f.name: f for f in fields(SimulationLog)}
    assert declared and all(log_fields["safety_" + name].metadata == meta for name, meta in declared.items())
    order = SimulationLog.per_step_fields()
    start = order.index("speed_limited") + 1
    assert order[start: start + len(declared)] == ["safety_" + name for name in declared]
    log = SimulationLog.allocate(3, 2, 2, 3, 1, [], 0.01)
    assert np.all(log.safety_min_self_distance == np.inf) and not log.safety_intervened.any()
    assert log.safety_active_rows.shape == (3, len(log.row_kinds)) and log.safety_active_rows.dtype == int
    with pytest.raises(CollidabilityError, match=r"axes 'k5' is not one of"):
        logged(0.0, axes="k5")


def test_every_output_has_a_unit_column_and_a_meaning():
    for output in METRICS + TRAJECTORY_ARRAYS:
        assert output.meaning.strip().endswith((".", ")")), output.name
    assert all(o.shape for o in TRAJECTORY_ARRAYS)
    assert len({o.name for o in METRICS}) == len(METRICS)
    assert len({o.name for o in TRAJECTORY_ARRAYS}) == len(TRAJECTORY_ARRAYS)


def test_generated_pages_script_writes_both_references(tmp_path):
    result = subprocess.run([sys.executable, str(DOCS / "gen_pages.py"), str(tmp_path)], capture_output=True, text=True)
    assert result.returncode == 0, result.stderr[-2000:]
    metrics = (tmp_path / "reference" / "metrics.md").read_text()
    assert "`nullspace_torque_integral` | N m s |" in metrics
    assert "`obstacle_centers` | m | T x K x 3 |" in metrics
    assert (tmp_path / "reference" / "config.md").read_text() == config_reference()


def test_every_example_has_a_gallery_page_with_its_figure_and_is_in_the_nav():
    nav = yaml.safe_load((ROOT / "mkdocs.yml").read_text().replace("!!python", "#"))["nav"]
    flat = json.dumps(nav)
    for script in sorted((ROOT / "examples").glob("*.py")):
        page = DOCS / "examples" / f"{script.stem}.md"
        assert page.exists(), f"{script.name} has no page in docs/examples/"
        text = page.read_text()
        assert f'--8<-- "examples/{script.name}"' in text  # the page shows the tested script itself
        figures = re.findall(r"!\[[^\]]*\]\(([^)]+\.png)\)", text)
        assert figures and all((page.parent / f).exists() for f in figures), script.name
        assert f"examples/{script.stem}.md" in flat


@pytest.mark.parametrize("name", [n for n in collidability.__all__ if inspect.isclass(getattr(collidability, n))])
def test_every_public_class_documents_its_arguments_and_public_members(name):
    """Each constructor argument is named in the class's (or ``__init__``'s) docstring, and each
    public method and property has a docstring of its own, so the API reference shows them."""
    cls = getattr(collidability, name)
    if issubclass(cls, BaseException):
        return
    text = (inspect.getdoc(cls) or "") + (inspect.getdoc(cls.__init__) if "__init__" in cls.__dict__ else "")
    parameters = [p for p in inspect.signature(cls).parameters if p not in ("self", "args", "kwargs")]
    if cls is collidability.SimulationLog:  # its arrays are trajectory.npz's, declared with their units
        assert all(declared(TRAJECTORY_ARRAYS, p) for p in cls.per_step_fields())
        parameters = [p for p in parameters if p not in cls.per_step_fields()]
    undocumented = [p for p in parameters if not re.search(rf"(^|[\s`,(]){p}(:|`|,)", text, re.M)]
    assert not undocumented, f"{name}'s docstring does not name its arguments {undocumented}"
    members = [m for m, value in vars(cls).items() if not m.startswith("_")
               and (inspect.isfunction(value) or isinstance(value, (property, classmethod, staticmethod)))]
    bare = [m for m in members if not inspect.getdoc(getattr(cls, m))]
    assert not bare, f"{name}'s public members without a docstring: {bare}"
