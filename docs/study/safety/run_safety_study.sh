#!/usr/bin/env bash
# Regenerates docs/study/safety/: the 200 scenes per arm of docs/study.md (seed 2026, the rim-blend
# base configs) under the escape check and the paper's law with the safety filter, in both priorities.
set -euo pipefail
cd "$(dirname "$0")/../../.."
for arm in choi_kim_4link panda_crossing xarm7_crossing; do
  collidability sweep "docs/study/study_${arm}_rim.yaml" --scenes 200 --seed 2026 \
    --measures escape,collidability+safety,collidability+safety_task --out "docs/study/safety/${arm}" -q
done
