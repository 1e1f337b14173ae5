#!/usr/bin/env bash
# The rim blend where users meet it (docs/rim_blend.md): study 2's near_miss and crossing families,
# 60 scenes each (seed 2026), collidability and min-distance, once with Eq. 18 as printed
# (rim_smoothing: 0, docs/study/study_<arm>.yaml) and once with the blend (rim_smoothing: 1, the
# default, docs/study/study_<arm>_rim.yaml), on three arms. Resumable. About 40 min on 2 cores.
set -euo pipefail
cd "$(dirname "$0")/../.."
for arm in choi_kim_4link panda_crossing xarm7_crossing; do
  for variant in "eq18:" "blend:_rim"; do
    collidability sweep "docs/study/study_${arm}${variant#*:}.yaml" --scenes "${SCENES:-60}" --seed 2026 \
      --family near_miss --family crossing --controllers collidability,min_distance \
      --out "docs/rim_blend/${arm}_${variant%%:*}" -q "$@"
  done
done
python docs/rim_blend/rim_blend_tables.py > docs/rim_blend/tables.md
