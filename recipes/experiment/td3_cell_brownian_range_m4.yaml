# @package _global_
# Pure TD3 (no expert), td3_multimodal.py's default with only the cell changed (brownian range m4).
# The row on the results page was trained by 0.1's recipe (the same TD3 through a hand-written
# update; 0.1's last commit is b353fa6); this config trains it through TorchRL's TD3Loss.
#   bash benchmarks/learned_rows.sh td3_multimodal td3_cell_brownian_range_m4 0 checkpoint,random,greedy-local
env:
  sensor: range
  num_targets: 4
  grid_size: 64
  target_motion: brownian
