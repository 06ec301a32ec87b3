#!/usr/bin/env bash
# The planner rows of the obstacle-world table (docs/results.md), one file per forest density.
set -euo pipefail
cd "$(dirname "$0")/../../.."
for density in none sparse dense; do
    python -m activeloc.evaluate --compare random,fisher-estimate,greedy-local \
        --sensor bearing,range --num-targets 2,4 --grid-size 64 --episodes 100 --seed 0 \
        --threads 1 --belief-kernel torch --forest "$density" --env max_range=8 --env line_of_sight=true \
        --json >"docs/data/forest/planners_$density.json" 2>"docs/data/forest/planners_$density.log"
done
