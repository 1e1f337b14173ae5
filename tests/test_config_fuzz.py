"""A fuzz test of the config schema: every key of the bundled configs, mutated, through the CLI.

Each generated config must either run (a short duration) or fail with the project's own error,
exit code 2 and no traceback; it must never allocate past a stated bound nor write outside its
folder. The budget is small here; for a longer local run:

    COLLIDABILITY_FUZZ_EXAMPLES=2000 pytest tests/test_config_fuzz.py
"""

import math
import os
import tracemalloc
from pathlib import Path

import yaml
from hypothesis import HealthCheck, event, given, settings
from hypothesis import strategies as st
from typer.testing import CliRunner

from collidability.cli import app
from collidability.experiment.config import bundled_configs

EXAMPLES = int(os.environ.get("COLLIDABILITY_FUZZ_EXAMPLES", "40"))
PEAK_BYTES = 512 * 2**20  # what one fuzzed run may allocate (tracemalloc's peak, numpy's arrays included)
SHORT = 0.02  # [s] simulated, unless the mutation is of the duration itself
FAST_CONFIGS = ("choi_kim_4link", "choi_kim_4link_head_on", "panda_crossing")

runner = CliRunner()


def leaves(node, path=()):
    """Every key path of a nested config, mappings and list items included."""
    yield path
    if isinstance(node, dict):
        for key, value in node.items():
            yield from leaves(value, (*path, key))
    elif isinstance(node, list):
        for i, value in enumerate(node):
            yield from leaves(value, (*path, i))


def set_path(node, path, value):
    for key in path[:-1]:
        node = node[key]
    node[path[-1]] = value


BAD_VALUES = st.sampled_from([
    "text", "", [], [1.0, 2.0], {}, {"x": 1}, None, True, math.nan, math.inf, -math.inf, -1.0, 0.0, -1e12,
    1e12, 1e-12, 3, 10**30, "../../outside", "<script>alert(1)</script>",
])


def configs():
    bases = {p.stem: yaml.safe_load(p.read_text()) for p in bundled_configs() if p.stem in FAST_CONFIGS}

    @st.composite
    def mutated(draw):
        name = draw(st.sampled_from(sorted(bases)))
        data = yaml.safe_load(yaml.safe_dump(bases[name]))
        paths = [p for p in leaves(data) if p and p != ("outputs", "dir")]  # that key names the output folder
        path = draw(st.sampled_from(paths))
        kind = draw(st.sampled_from(["value", "value", "unknown_key"]))
        if kind == "unknown_key":
            parent = path[:-1]
            node = data
            for key in parent:
                node = node[key]
            if isinstance(node, dict):
                node["not_a_key"] = draw(BAD_VALUES)
            else:
                set_path(data, path, draw(BAD_VALUES))
        else:
            set_path(data, path, draw(BAD_VALUES))
        if path[:2] != ("simulation", "duration") and isinstance(data.get("simulation"), dict):
            data["simulation"]["duration"] = SHORT
        return name, path, data

    return mutated()


@settings(max_examples=EXAMPLES, deadline=None, derandomize=True,
          suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.too_slow])
@given(configs())
def test_a_mutated_config_runs_or_fails_with_a_named_error(tmp_path_factory, case):
    name, path, data = case
    root = tmp_path_factory.mktemp("fuzz")
    config = root / "configs" / f"{name}.yaml"
    config.parent.mkdir()
    source = Path(bundled_configs()[0]).parent
    text = yaml.safe_dump(data, sort_keys=False)
    config.write_text(text)
    for sibling in source.glob("*.yaml"):  # relative files the bundled configs name (ellipsoid files)
        if sibling.name != config.name:
            (config.parent / sibling.name).write_text(sibling.read_text())
    cwd = os.getcwd()
    os.chdir(root)
    tracemalloc.start()
    try:
        result = runner.invoke(app, ["run", str(config), "-q", "--no-playback", "--no-plots"])
        _, peak = tracemalloc.get_traced_memory()
    finally:
        tracemalloc.stop()
        os.chdir(cwd)
    where = f"{name}: {'.'.join(map(str, path))} -> {data}"
    event(f"exit code {result.exit_code}")
    assert result.exception is None or isinstance(result.exception, SystemExit), \
        f"{where}\n{result.output}\n{result.exception!r}"
    assert result.exit_code in (0, 1, 2), where
    assert "Traceback" not in result.output, where
    if result.exit_code == 2:
        assert result.output.startswith("error: "), where
    assert peak < PEAK_BYTES, f"{where}: allocated {peak / 2**20:.0f} MiB"
    written = {p.relative_to(root).parts[0] for p in root.rglob("*") if p.is_file()}
    assert written <= {"configs", "results"}, f"{where}: wrote {written}"
    results = root / "results"
    if results.exists():
        assert all(p.resolve().is_relative_to(results.resolve()) for p in results.rglob("*")), where
