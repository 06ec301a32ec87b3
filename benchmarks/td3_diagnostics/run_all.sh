#!/bin/bash
# Diagnostic TD3 runs, one at a time: 12k frames, 64 x 64, num_threads 1.
cd /work/wt-upd
export OMP_NUM_THREADS=1 PYTHONPATH=/work/wt-upd
COMMON="collector.total_frames=12000 exploration.annealing_frames=10000 eval.every_frames=12000 eval.episodes=8 checkpoint.every_frames=12000 logger.backends=[csv] logger.progress_bar=false logger.episode_figures=false num_threads=1"
run() { name=$1; shift; echo "== $name $(date +%T) load $(cut -d' ' -f1 /proc/loadavg)"; /usr/bin/time -f "%e s wall" /work/main/.venv/bin/python recipes/$1 run_dir=runs/diag/$name $COMMON "${@:2}" > runs/diag/$name.log 2>&1; tail -12 runs/diag/$name.log | grep -E "\| |wall"; }
run td3_base td3_multimodal.py eval.baselines=[random,greedy-local]
run td3_delay1 td3_multimodal.py optim.policy_update_delay=1 eval.baselines=[]
run td3_atan2 td3_multimodal.py +model.heading=atan2 eval.baselines=[]
run sac_base sac_multimodal.py eval.baselines=[]
