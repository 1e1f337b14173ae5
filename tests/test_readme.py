"""The README's library code runs as written, and its figures are what it prints."""

import re
import subprocess
import sys
from pathlib import Path

import pytest

README = Path(__file__).resolve().parents[1] / "README.md"


def _library_blocks() -> list[str]:
    text = README.read_text()
    section = text[text.index("## The library"):text.index("## How the paper")]
    return re.findall(r"```python\n(.*?)```", section, re.S)


@pytest.mark.slow
@pytest.mark.parametrize("index", range(2))
def test_readme_library_blocks_run(index):
    blocks = _library_blocks()
    assert len(blocks) == 2
    result = subprocess.run([sys.executable, "-c", blocks[index]], cwd=README.parent, capture_output=True,
                            text=True, timeout=600)
    assert result.returncode == 0, result.stderr[-3000:]
    if index == 0:  # the figures the README quotes below the script
        assert "'collided': False" in result.stdout
        clearance = float(re.search(r"'min_clearance_m': ([-0-9.e]+)", result.stdout).group(1))
        tracking = float(re.search(r"'max_tracking_error_m': ([-0-9.e]+)", result.stdout).group(1))
        assert 0.02 <= clearance <= 0.03 and 0.1 <= tracking <= 0.2
        unfiltered = subprocess.run([sys.executable, "-c", blocks[0].replace("safety=safety)", "safety=None)")],
                                    cwd=README.parent, capture_output=True, text=True, timeout=600)
        assert "'collided': True" in unfiltered.stdout, unfiltered.stderr[-2000:]
