#!/usr/bin/env bash
# Study 2 (docs/study2.md): five scene families x eight controllers on three arms, 100 scenes per
# family and arm, seed 2026, dt = 2 ms. Resumable: run it again to finish what is missing.
# About 2 hours on 2 cores (runs per minute are printed per arm); or add --dask-scheduler ADDR.
set -euo pipefail
cd "$(dirname "$0")/../.."
for arm in panda_crossing xarm7_crossing choi_kim_4link; do
  collidability sweep "docs/study/study_${arm}_rim.yaml" --scenes "${SCENES:-100}" --seed 2026 \
    --family collision_course --family near_miss --family crossing --family static_clutter --family hand \
    --controllers none,collidability,min_distance,collidability+safety,min_distance+safety,collidability+safety+lookahead,min_distance+safety+lookahead,escape \
    --out "docs/study2/${arm}" -q "$@"
done
python docs/study2/study2_tables.py --into docs/study2.md > docs/study2/tables.md
