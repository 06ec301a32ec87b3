# @package _global_
# td3_image_stats with td3_image_shared_utd's update budget: batch 128 and 0.5 updates per frame
# (the multimodal recipe's ratio; 12,000 updates in the 24,000 frames).
#   bash benchmarks/learned_rows.sh td3_image td3_image_stats_utd 0 checkpoint,random,greedy-local
model:
  shared_encoder: true
  belief_stats: true
optim:
  batch_size: 128
  utd_ratio: 0.5
