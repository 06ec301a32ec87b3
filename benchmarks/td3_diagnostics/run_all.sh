#!/bin/bash
# Diagnostic TD3 runs of docs/learning.md, one at a time: 12k frames, 64 x 64, num_threads 1.
# Run from the repository root. (As first run the heading was set with +model.heading=...; the
# configs now hold the field, so the overrides below name it without the +.)
export OMP_NUM_THREADS=1 PYTHONPATH=$PWD
COMMON="collector.total_frames=12000 exploration.annealing_frames=10000 eval.every_frames=12000 eval.episodes=8 checkpoint.every_frames=12000 logger.backends=[csv] logger.progress_bar=false logger.episode_figures=false num_threads=1"
# the recipe as these runs found it: the error reward and the paper's vector (the defaults changed since)
COMMON="$COMMON env.reward=error model.time_feature=false model.belief_stats=false"
run() { name=$1; shift; echo "== $name $(date +%T) load $(cut -d' ' -f1 /proc/loadavg)"; /usr/bin/time -f "%e s wall" ${PYTHON:-python} recipes/$1 run_dir=runs/diag/$name $COMMON "${@:2}" > runs/diag/$name.log 2>&1; tail -12 runs/diag/$name.log | grep -E "\| |wall"; }
run td3_base td3_multimodal.py model.heading=tanh eval.baselines=[random,greedy-local]
run td3_delay1 td3_multimodal.py model.heading=tanh optim.policy_update_delay=1 eval.baselines=[]
run td3_atan2 td3_multimodal.py model.heading=atan2 eval.baselines=[]
