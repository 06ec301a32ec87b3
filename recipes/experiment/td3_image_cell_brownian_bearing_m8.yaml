# @package _global_
# Pure TD3 (no expert), the image recipe, on moving bearing targets (Brownian, m = 8):
# recipes/td3_image.py's default as it is (the belief image beside the vector, one shared encoder,
# 72k frames), only the cell changed; the TD3 image row of a cell that no earlier image run
# covered.
#   bash benchmarks/learned_rows.sh td3_image td3_image_cell_brownian_bearing_m8 0 checkpoint,random,greedy-local
env:
  sensor: bearing
  num_targets: 8
  grid_size: 64
  target_motion: brownian
