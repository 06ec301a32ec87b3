#!/usr/bin/env bash
# The planner rows of the obstacle-world table (docs/results.md), one file per forest density
# and one per Lookahead cell: bash docs/data/forest/run_planners.sh [DENSITY ...] (default: all).
set -euo pipefail
cd "$(dirname "$0")/../../.."
densities=("$@")
(( ${#densities[@]} )) || densities=(dense sparse none)
for density in "${densities[@]}"; do
    python -m activeloc.evaluate --compare random,fisher-estimate,greedy-local \
        --sensor bearing,range --num-targets 2,4 --grid-size 64 --episodes 100 --seed 0 \
        --threads 1 --belief-kernel torch --forest "$density" --env max_range=8 --env line_of_sight=true \
        --json >"docs/data/forest/planners_$density.json" 2>"docs/data/forest/planners_$density.log"
    # Lookahead (36 x 8 plans of 2 segments x 4 steps): 38-80 ms per env-step in the dense forest.
    for cell in "bearing 2" "range 2" "bearing 4" "range 4"; do
        set -- $cell
        python -m activeloc.evaluate --policy lookahead --sensor "$1" --num-targets "$2" --grid-size 64 \
            --episodes 100 --seed 0 --threads 1 --belief-kernel torch --forest "$density" --env max_range=8 \
            --env line_of_sight=true --json >"docs/data/forest/lookahead_${density}_$1_m$2.json" \
            2>"docs/data/forest/lookahead_${density}_$1_m$2.log"
    done
done
