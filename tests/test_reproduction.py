"""The paper's Section 4 claims on the bundled scenes, as `collidability compare` runs them.

These are the checks of docs/reproduction.md. They run the three bundled paper-arm configs
unchanged (1 ms RK4, 6 s) and read the page's own result tables, so a change to the
controller, the measures or a config that moves a quoted figure, or breaks a claim, fails here.
A figure is pinned to the precision the page prints it with (half a unit of its last digit).
"""

import re
from decimal import Decimal
from pathlib import Path

import numpy as np
import pytest

from collidability.experiment.config import default_config_path, load_config
from collidability.experiment.run import run_experiment

PAGE = Path(__file__).resolve().parents[1] / "docs" / "reproduction.md"
MEASURES = ("collidability", "min_distance", "none")
SCENES = ("choi_kim_4link", "choi_kim_4link_head_on", "choi_kim_4link_near_miss")
ROWS = {"collided": "collided", "min clearance": "min_clearance_m", "peak ‖τ‖∞": "peak_torque_inf_norm_nm",
        "mean ‖τ‖∞": "mean_torque_inf_norm_nm", "∫‖τ_N‖ dt": "nullspace_torque_integral",
        "max tracking error": "max_tracking_error_m", "final tracking error": "final_tracking_error_m",
        "torque bound violations": "torque_bound_violations", "saturated steps": "saturated_steps",
        "infeasible steps": "infeasible_steps"}
TORQUE_KEYS = ("peak_torque_inf_norm_nm", "mean_torque_inf_norm_nm", "nullspace_torque_integral")
#: "Less torque" must be a real improvement: at least this much below the conventional measure.
CLEAR_MARGIN = 0.10


def page_table(scene: str) -> dict[str, dict[str, str]]:
    """The page's result table of ``configs/<scene>.yaml``: {metrics key: {measure: printed}}."""
    text = PAGE.read_text()
    section = text.split("## Results: the ")[1:]
    body = next(s for s in section if s.split("\n", 1)[0].endswith(f"(`configs/{scene}.yaml`)"))
    table: dict[str, dict[str, str]] = {}
    for line in body.splitlines():
        cells = [c.strip().strip("*") for c in line.strip().strip("|").split("|")]
        label = next((key for row, key in ROWS.items() if cells[0].startswith(row)), None)
        if label and len(cells) == 4:
            table[label] = dict(zip(MEASURES, cells[1:]))
    assert set(table) == set(ROWS.values()), f"{scene}: the page's table lacks {set(ROWS.values()) - set(table)}"
    return table


def half_unit(printed: str) -> float:
    """Half a unit of the printed figure's last digit: 0.05 for '15.39' -> 0.005, 5e-7 for '7.2e-05'."""
    return 0.5 * 10.0 ** Decimal(printed).as_tuple().exponent


@pytest.fixture(scope="module")
def runs():
    configs = {s: load_config(default_config_path().parent / f"{s}.yaml") for s in SCENES}
    return {s: {m: run_experiment(c, None, measure=m, plots=False, playback=False) for m in MEASURES}
            for s, c in configs.items()}


def test_the_bundled_default_is_the_first_scene():
    assert default_config_path().stem == SCENES[0]


@pytest.mark.parametrize("scene", SCENES)
def test_every_figure_the_page_quotes_is_reproduced(runs, scene):
    wrong = []
    for key, row in page_table(scene).items():
        for measure, printed in row.items():
            value = runs[scene][measure].metrics[key]
            if key == "collided":
                ok = str(bool(value)) == printed
            else:
                ok = abs(float(value) - float(printed)) <= half_unit(printed) * (1 + 1e-9)
            if not ok:
                wrong.append(f"{key} {measure}: page {printed}, run {value!r}")
    assert not wrong, f"{scene}: " + "; ".join(wrong)


def test_avoidance_is_needed_and_both_measures_avoid(runs):
    paper = runs["choi_kim_4link"]
    assert paper["none"].metrics["collided"], "without avoidance the arm must collide in the paper's scene"
    for measure in ("collidability", "min_distance"):
        m = paper[measure].metrics
        assert m["error"] is None
        assert not m["collided"] and m["min_clearance_m"] > 0.0, measure


@pytest.mark.parametrize("scene", SCENES)
@pytest.mark.parametrize("measure", MEASURES)
def test_torque_stays_within_the_bound(runs, scene, measure):
    result = runs[scene][measure]
    assert result.metrics["torque_bound_violations"] == 0
    assert np.abs(result.log.tau).max() <= 300.0 + 1e-9


@pytest.mark.parametrize("scene", SCENES)
@pytest.mark.parametrize("measure", MEASURES)
def test_tracking_error_converges(runs, scene, measure):
    """The page: "the final tracking error is below 1e-7 m in every bundled case"."""
    log = runs[scene][measure].log
    error = np.linalg.norm(log.error, axis=1)
    assert error[-1] < 1e-7
    last_second = log.t >= log.t[-1] - 1.0
    assert error[last_second].max() < 1e-6 and error[last_second].max() < 0.01 * error.max()


@pytest.mark.parametrize("key", TORQUE_KEYS)
def test_collidability_needs_clearly_less_torque_than_the_conventional_measure(runs, key):
    ours, conventional = (runs["choi_kim_4link"][m].metrics[key] for m in ("collidability", "min_distance"))
    assert ours <= (1 - CLEAR_MARGIN) * conventional, \
        f"{key}: collidability {ours:.6g} is not {CLEAR_MARGIN:.0%} below min_distance {conventional:.6g}"


def test_the_near_miss_scene_shows_the_mechanism(runs):
    """No collision course: collidability spends clearly less on all three torque figures."""
    near = runs["choi_kim_4link_near_miss"]
    for key in TORQUE_KEYS:
        assert near["collidability"].metrics[key] <= (1 - CLEAR_MARGIN) * near["min_distance"].metrics[key], key


def test_the_page_says_what_the_tables_show():
    text = PAGE.read_text()
    first = page_table("choi_kim_4link")
    # the summary's rounded figures come from the table
    assert re.search(r"peak ‖τ‖∞ is 170 against 300 N m, its mean ‖τ‖∞ 15.4 against 28.7 N m", text)
    assert float(first["peak_torque_inf_norm_nm"]["collidability"]) == pytest.approx(170, abs=0.5)
    assert float(first["mean_torque_inf_norm_nm"]["min_distance"]) == pytest.approx(28.7, abs=0.05)


def test_the_manipulability_table_is_reproduced(runs):
    """The page's table of the paper's second claim: mean and min H per scene and measure."""
    text = PAGE.read_text().split("## The paper's second claim")[1].split("\n## ")[0]
    scenes = {"bundled": "choi_kim_4link", "head-on": "choi_kim_4link_head_on", "near miss": "choi_kim_4link_near_miss"}
    found = 0
    for line in text.splitlines():
        cells = [c.strip() for c in line.strip().strip("|").split("|")]
        if cells[0] not in scenes:
            continue
        for key, cell in zip(("mean_manipulability", "min_manipulability"), cells[1:]):
            for measure, printed in zip(MEASURES, (v.strip().strip("*") for v in cell.split("/"))):
                value = runs[scenes[cells[0]]][measure].metrics[key]
                assert abs(value - float(printed)) <= half_unit(printed) * (1 + 1e-9), (cells[0], key, measure)
                found += 1
    assert found == 18
