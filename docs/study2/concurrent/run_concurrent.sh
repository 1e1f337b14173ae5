#!/usr/bin/env bash
# Study 2's five families on the Panda and the xArm7 with the look-ahead's predictions concurrent
# (docs/safety.md): the two +lookahead variants and the escape check, 100 scenes per family, seed
# 2026. About 15 min per arm on 2 cores. Then: python docs/study2/concurrent/compare.py
set -euo pipefail
cd "$(dirname "$0")/../../.."
for arm in panda_crossing xarm7_crossing; do
  collidability sweep "docs/study2/concurrent/study_${arm}_concurrent.yaml" --scenes "${SCENES:-100}" --seed 2026 \
    --family collision_course --family near_miss --family crossing --family static_clutter --family hand \
    --controllers collidability+safety+lookahead,min_distance+safety+lookahead,escape \
    --out "docs/study2/concurrent/${arm}" -q "$@"
done
