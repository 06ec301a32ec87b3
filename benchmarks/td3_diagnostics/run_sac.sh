#!/bin/bash
# SAC reference on the diagnostic budget: 12k frames, 64 x 64, num_threads 1 (no exploration block).
export OMP_NUM_THREADS=1 PYTHONPATH=$PWD
echo "== sac_base $(date +%T) load $(cut -d' ' -f1 /proc/loadavg)"
/usr/bin/time -f "%e s wall" ${PYTHON:-python} recipes/sac_multimodal.py run_dir=runs/diag/sac_base collector.total_frames=12000 eval.every_frames=12000 eval.episodes=8 checkpoint.every_frames=12000 logger.backends=[csv] logger.progress_bar=false logger.episode_figures=false num_threads=1 eval.baselines=[] > runs/diag/sac_base.log 2>&1
tail -12 runs/diag/sac_base.log | grep -E "\| |wall"
