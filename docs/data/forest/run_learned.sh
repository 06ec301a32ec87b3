#!/usr/bin/env bash
# The learned rows of the forest table (docs/results.md), seed 0; the planners' rows are
# run_planners.sh's. Each line trains one experiment and scores it on the table's 100 episodes.
# (The rows scored before the centroid estimate of tied maxima, and their commands, are in
# first_cell_estimate/ and in git history.)
set -euo pipefail
cd "$(dirname "$0")/../../.."
run() { OUT=docs/data/forest bash benchmarks/learned_rows.sh "$@"; }
run distill forest_dense_bearing_m2 0                      # DAgger from Lookahead, 48k frames
run distill forest_dense_bearing_m2 1
run distill forest_dense_bearing_m2 2
run distill forest_dense_range_m2 0                        # the same in the dense range m = 2 cell
run distill forest_dense_range_m2 1
run distill forest_dense_range_m2 2
run td3_multimodal finetune_forest_dense_bearing_m2 0      # TD3 from the first one, 48k frames
run td3_multimodal finetune_forest_dense_bearing_m2 1 -- \
    init_from=runs/learned/forest_dense_bearing_m2_s1/checkpoints/last.pt
run td3_multimodal finetune_forest_dense_bearing_m2 2 -- \
    init_from=runs/learned/forest_dense_bearing_m2_s2/checkpoints/last.pt
run td3_multimodal finetune_forest_dense_range_m2 0        # TD3 from forest_dense_range_m2 seed 0
run td3_multimodal finetune_forest_dense_range_m2 1 -- \
    init_from=runs/learned/forest_dense_range_m2_s1/checkpoints/last.pt
run td3_multimodal finetune_forest_dense_range_m2 2 -- \
    init_from=runs/learned/forest_dense_range_m2_s2/checkpoints/last.pt
