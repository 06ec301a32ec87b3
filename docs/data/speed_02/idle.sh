#!/usr/bin/env bash
# The idle-machine comparison of the new default against 0.1 (b353fa6, worktree /tmp/head):
# frames/s of the recipe loop (each tree's own train_throughput.py, in turn), then the default
# multimodal run's wall-clock, one run alone at a time. Nothing else may run beside it.
set -u
cd /work/main; . .venv/bin/activate
out=runs/speed; log=$out/idle.log
echo "== $(date -u +%FT%TZ) start; $(uptime)" | tee -a $log
for round in 1 2; do
  echo "-- round $round: new (eager, compile)" | tee -a $log
  python benchmarks/train_throughput.py --obs multimodal --impl eager compile novmap --batches 8 --warmup 8 2>&1 | grep -v INFO | tee -a $log
  echo "-- round $round: 0.1 (ours = its default update)" | tee -a $log
  (cd /tmp/head && PYTHONPATH=/tmp/head python benchmarks/train_throughput.py --obs multimodal --impl ours --batches 8 --warmup 8 2>&1 | grep -v INFO | tee -a /work/main/$log)
done
for tree in new old; do
  rm -rf /tmp/wall_$tree
  start=$(date +%s.%N)
  if [ $tree = new ]; then
    python recipes/td3_multimodal.py seed=0 run_dir=/tmp/wall_new eval.final_episodes=0 logger.progress_bar=false > $out/wall_new.log 2>&1
  else
    (cd /tmp/head && PYTHONPATH=/tmp/head python recipes/td3_multimodal.py seed=0 run_dir=/tmp/wall_old eval.final_episodes=0 logger.progress_bar=false > /work/main/$out/wall_old.log 2>&1)
  fi
  end=$(date +%s.%N)
  echo "wall $tree: $(echo "$end - $start" | bc) s; $(uptime)" | tee -a $log
done
echo "== $(date -u +%FT%TZ) end; $(uptime)" | tee -a $log
