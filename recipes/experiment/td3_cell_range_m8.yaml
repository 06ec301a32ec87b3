# @package _global_
# Pure TD3 (no expert) on the range m = 8 static cell: the default recipe as it is (32 envs, the
# written-out update, ReLU heads), only the cell changed; the TD3 multimodal row of a cell that no
# earlier TD3 run covered.
#   bash benchmarks/learned_rows.sh td3_multimodal td3_cell_range_m8 0 checkpoint,random,greedy-local
env:
  sensor: range
  num_targets: 8
  grid_size: 64
  target_motion: static
