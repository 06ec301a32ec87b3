# @package _global_
# Pure TD3 (no expert), td3_multimodal.py's default with only the cell changed (range m4, static).
#   bash benchmarks/learned_rows.sh td3_multimodal td3_cell_range_m4 0 checkpoint,random,greedy-local
env:
  sensor: range
  num_targets: 4
  grid_size: 64
  target_motion: static
