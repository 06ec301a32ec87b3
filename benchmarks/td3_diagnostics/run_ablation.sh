#!/bin/bash
# The learning-signal ablation of docs/learning.md: the TD3 multimodal recipe as it was before
# the ablation (atan2 heading, the error reward, the paper's vector: BEFORE pins the fields
# whose defaults the ablation and later runs changed) on the diagnostic budget (12k frames,
# 64 x 64, num_threads 1, one seed), with one option changed per run, then all the observation
# options together. Run from the repository root; each run's final evaluation is the 100
# episodes of seed 0 (the actor alone).
export OMP_NUM_THREADS=1 PYTHONPATH=$PWD
mkdir -p runs/ablation
COMMON="collector.total_frames=12000 exploration.annealing_frames=10000 eval.every_frames=12000 eval.episodes=8 checkpoint.every_frames=12000 logger.backends=[csv] logger.progress_bar=false logger.episode_figures=false num_threads=1 eval.baselines=[]"
BEFORE="env.reward=error model.time_feature=false model.belief_stats=false"
COMMON="$COMMON $BEFORE"
run() { name=$1; shift; echo "== $name $(date +%T) load $(cut -d' ' -f1 /proc/loadavg)"; /usr/bin/time -f "%e s wall" ${PYTHON:-python} recipes/td3_multimodal.py run_dir=runs/ablation/$name $COMMON "$@" > runs/ablation/$name.log 2>&1; tail -12 runs/ablation/$name.log | grep -E "\| |wall"; }
run base
run belief_stats model.belief_stats=true
run time_feature model.time_feature=true
run info_gain env.reward=info_gain
run n_steps3 replay_buffer.n_steps=3
run stats_time model.belief_stats=true model.time_feature=true
# combinations of the options that helped alone
run info_gain_time env.reward=info_gain model.time_feature=true
run info_gain_stats_time env.reward=info_gain model.belief_stats=true model.time_feature=true
