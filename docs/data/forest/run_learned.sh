#!/usr/bin/env bash
# The learned rows of the dense-forest cells (docs/results.md), seed 0; the planners' rows are
# run_planners.sh's. Each line trains one experiment and scores it on the table's 100 episodes.
set -euo pipefail
cd "$(dirname "$0")/../../.."
run() { OUT=docs/data/forest bash benchmarks/learned_rows.sh "$@"; }
# (the first two trained with the torch belief step, before the C++ one served worlds)
run distill distill_forest_bearing_m2 0 -- env.belief_kernel=torch         # image actor, 16k frames
run distill distill_forest_vector_bearing_m2 0 -- env.belief_kernel=torch  # multimodal, 48k frames
run distill distill_forest_vector_range_m2 0
run distill distill_forest_vector_bearing_m4 0
run distill distill_forest_vector_range_m4 0
run distill distill_forest_lookahead_bearing_m2 0          # DAgger from Lookahead, 32k frames
run distill distill_forest_vector_none_bearing_m2 0
run distill distill_forest_vector_none_range_m2 0
run distill distill_forest_vector_sparse_bearing_m2 0
run distill distill_forest_vector_sparse_range_m2 0
run distill distill_forest_vector_none_bearing_m4 0
run distill distill_forest_vector_none_range_m4 0
run distill distill_forest_vector_sparse_bearing_m4 0
run distill distill_forest_vector_sparse_range_m4 0
