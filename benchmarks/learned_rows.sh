#!/usr/bin/env bash
# One learned row of the results tables: train a recipe with an experiment config, then score its
# checkpoint with the evaluation CLI on the tables' 100 episodes (seed 0), next to the planners.
#
#   bash benchmarks/learned_rows.sh RECIPE EXPERIMENT SEED [COMPARE] [-- extra recipe overrides]
#   bash benchmarks/learned_rows.sh distill distill_bearing_m4 0 checkpoint,random,greedy-local
#   bash benchmarks/learned_rows.sh distill distill_bearing_m4 1          # the actor alone
#   bash benchmarks/learned_rows.sh td3_multimodal default 0 checkpoint,random,greedy-local
#
# EXPERIMENT "default" trains the recipe as it is (no experiment config); its row is named after
# the recipe (docs/data/learned/td3_multimodal_s0.json). The training's wall-clock seconds go to
# the log's last line. OUT=DIR writes the evaluation there instead of docs/data/learned.
# The run goes to runs/learned/EXPERIMENT_sSEED; the evaluation JSON (every row) and its log to
# docs/data/learned/EXPERIMENT_sSEED.{json,log}. The recipe's own final evaluation is skipped
# (eval.final_episodes=0): the CLI's is the same harness, and the planners run once per cell.
# The experiment's env fields (sensor, m, grid, motion) are read back from the checkpoint;
# NUM_TARGETS=2,6,12 evaluates an image actor at other numbers of targets (Table III).
# CHECKPOINT=best scores <run>/checkpoints/best.pt (a run with checkpoint.keep_best=true) into
# EXPERIMENT_best_sSEED.{json,log}; with SKIP_TRAIN=1, of a run already trained.
# A run folder that holds a run already is refused by the recipe: SKIP_TRAIN=1 scores that run,
# `-- overwrite=true` trains it again from scratch.
set -euo pipefail
if (( $# < 3 )); then
    echo "usage: bash benchmarks/learned_rows.sh RECIPE EXPERIMENT SEED [COMPARE] [-- overrides]" >&2
    exit 2
fi
recipe=$1 exp=$2 seed=$3
shift 3
compare=checkpoint
if [[ $# -gt 0 && $1 != -- ]]; then
    compare=$1
    shift
fi
[[ ${1:-} == -- ]] && shift
if [[ $exp == default ]]; then
    experiment=() exp=$recipe
else
    experiment=("+experiment=$exp")
fi
run=runs/learned/${exp}_s${seed}
out=${OUT:-docs/data/learned}  # OUT=folder: the evaluation elsewhere (a row not for the tables)
mkdir -p "$out"
if [[ -z ${SKIP_TRAIN:-} ]]; then  # SKIP_TRAIN=1: only evaluate an existing run
    start=$SECONDS
    python "recipes/$recipe.py" "${experiment[@]}" "seed=$seed" "run_dir=$run" \
        eval.final_episodes=0 logger.progress_bar=false "$@"
    trained=$((SECONDS - start))
fi
ckpt=$run/checkpoints/${CHECKPOINT:-last}.pt
name=${exp}${CHECKPOINT:+_$CHECKPOINT}_s${seed}
read -r sensor m grid steps motion extra < <(python - "$ckpt" <<'PY'
import json, sys
from activeloc.checkpoint import load_checkpoint
env = load_checkpoint(sys.argv[1])["config"]["env"]
extra = " ".join(f"--env {k}={v}" for k, v in (env.get("extra") or {}).items())
print(env["sensor"], env["num_targets"], env["grid_size"], env["max_steps"], env["target_motion"], extra)
PY
)
python -m activeloc.evaluate --compare "$compare" --checkpoint "$ckpt" --sensor "$sensor" \
    --num-targets "${NUM_TARGETS:-$m}" --grid-size "$grid" --max-steps "$steps" --target-motion "$motion" $extra \
    --episodes 100 --seed 0 --threads 1 --json >"$out/$name.json" 2>"$out/$name.log"
[[ -n ${trained:-} ]] && echo "training wall-clock: ${trained} s" >>"$out/$name.log"
cat "$out/$name.log"
