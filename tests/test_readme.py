"""The README's library code and the own-loop page's run in code work as written, and the figures
the page quotes are what it prints."""

import re
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
README = ROOT / "README.md"
OWN_LOOP_PAGE = ROOT / "docs" / "own-loop.md"


def _python_blocks(text: str) -> list[str]:
    return re.findall(r"```python\n(.*?)```", text, re.S)


def _readme_library_blocks() -> list[str]:
    text = README.read_text()
    return _python_blocks(text[text.index("## The library"):text.index("## What it does")])


def _whole_run_block() -> str:
    text = OWN_LOOP_PAGE.read_text()
    (block,) = _python_blocks(text[text.index("## A whole run in code"):text.index("## The controller in your loop")])
    return block


def _run(code: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-c", code], cwd=ROOT, capture_output=True, text=True, timeout=600)


def test_the_own_loop_page_includes_the_readmes_block():
    """The page shows the README's block through a snippet, so the two cannot differ."""
    assert '--8<-- "README.md:own_loop"' in OWN_LOOP_PAGE.read_text()
    text = README.read_text()
    start, end = text.index("[start:own_loop]"), text.index("[end:own_loop]")
    assert _readme_library_blocks() == _python_blocks(text[start:end])


@pytest.mark.slow
def test_readme_own_loop_block_runs():
    (block,) = _readme_library_blocks()
    result = _run(block)
    assert result.returncode == 0, result.stderr[-3000:]


@pytest.mark.slow
def test_own_loop_page_whole_run_prints_what_the_page_says():
    block = _whole_run_block()
    result = _run(block)
    assert result.returncode == 0, result.stderr[-3000:]
    assert "'collided': False" in result.stdout
    clearance = float(re.search(r"'min_clearance_m': ([-0-9.e]+)", result.stdout).group(1))
    tracking = float(re.search(r"'max_tracking_error_m': ([-0-9.e]+)", result.stdout).group(1))
    assert 0.02 <= clearance <= 0.03 and 0.1 <= tracking <= 0.2
    unfiltered = _run(block.replace("safety=safety)", "safety=None)"))
    assert "'collided': True" in unfiltered.stdout, unfiltered.stderr[-2000:]


def test_the_readmes_links_point_at_files_in_the_repository():
    """The front page is read on the forge too, where the site's generated pages do not exist."""
    targets = re.findall(r"\]\((?!https?://|#)([^)#]+)", README.read_text())
    assert targets
    missing = [t for t in targets if not (ROOT / t).exists()]
    assert not missing, missing
