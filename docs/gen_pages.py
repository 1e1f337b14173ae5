"""Pages generated from the code at build time (mkdocs-gen-files), so that they cannot drift.

- ``reference/config.md``: every config key, from the pydantic schema
  (:mod:`collidability.experiment.config`), with its type, default and meaning.
- ``reference/metrics.md``: every field of ``metrics.json`` and array of ``trajectory.npz``, from
  :mod:`collidability.experiment.outputs`.

``python docs/gen_pages.py OUT`` writes the same pages into the folder OUT (the tests do).
"""

from __future__ import annotations

import sys
from pathlib import Path

from collidability.experiment.config_reference import config_reference
from collidability.experiment.outputs import METRICS, TRAJECTORY_ARRAYS, markdown_table

METRICS_PAGE = f"""# Metrics reference

Generated from `collidability.experiment.outputs`, the one declaration that a test holds to what a run
writes.

## metrics.json

One JSON object per run. Null where a metric does not apply (the column says when).

{markdown_table(METRICS)}
## trajectory.npz

Read it with `numpy.load("trajectory.npz")`. `T` is the number of logged steps, `K` the obstacles, `S` the
clearance samples (at most 4000, evenly spread), and `R` the filter's six row kinds. Torques are in N m for
revolute joints and N for prismatic ones.

{markdown_table(TRAJECTORY_ARRAYS)}"""


def pages() -> dict[str, str]:
    """The generated pages, by path under ``docs/``."""
    return {"reference/config.md": config_reference(), "reference/metrics.md": METRICS_PAGE}


def write_into(folder: Path) -> None:
    for name, text in pages().items():
        path = folder / name
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(text)


if __name__ == "__main__":  # a plain script: python docs/gen_pages.py OUT
    write_into(Path(sys.argv[1]))
else:  # mkdocs-gen-files runs it with runpy.run_path, under another name
    import mkdocs_gen_files

    for name, text in pages().items():
        with mkdocs_gen_files.open(name, "w") as page:
            page.write(text)
