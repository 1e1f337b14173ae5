"""The paper's comparison through the experiment API (what `collidability compare` does).

    python examples/choi_kim_4link_compare.py                 # full 6 s scene
    python examples/choi_kim_4link_compare.py --headless --duration 0.3
"""

from __future__ import annotations

import argparse
from pathlib import Path

from collidability.experiment.compare import compare_measures
from collidability.experiment.config import load_config


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--duration", type=float, default=None)
    parser.add_argument("--headless", action="store_true", help="skip the playback files")
    parser.add_argument("--out", type=Path, default=Path("results/choi_kim_4link_example"))
    args = parser.parse_args()

    config = load_config()  # the bundled configs/choi_kim_4link.yaml
    table = compare_measures(config, args.out, ["collidability", "min_distance", "none"], args.duration,
                             playback=False if args.headless else None)
    for measure, metrics in table.items():
        print(f"{measure:14s} collided={metrics['collided']!s:5s} "
              f"mean ||tau||inf={metrics['mean_torque_inf_norm_nm']:7.2f} N m  "
              f"int ||tau_N|| dt={metrics['nullspace_torque_integral']:7.2f}")
    print((args.out / "comparison.md").read_text())


if __name__ == "__main__":
    main()
