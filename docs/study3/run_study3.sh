#!/usr/bin/env bash
# Study 3 (docs/study3.md): the three shape families x seven controllers on the Panda and the
# xArm7, seed 2026, dt = 2 ms (the study 2 base configs). Resumable: run it again to finish what is
# missing. SCENES (default 8) scenes per family and arm; or add --dask-scheduler ADDR.
set -euo pipefail
cd "$(dirname "$0")/../.."
for arm in panda_crossing xarm7_crossing; do
  collidability sweep "docs/study/study_${arm}_rim.yaml" --scenes "${SCENES:-8}" --seed 2026 \
    --family table_clutter --family shelf --family moving_shapes \
    --controllers none,collidability,min_distance,collidability+safety,min_distance+safety,collidability+safety+lookahead,escape \
    --out "docs/study3/${arm}" -q "$@"
done
python docs/study2/study2_tables.py docs/study3/panda_crossing docs/study3/xarm7_crossing > docs/study3/tables.md
