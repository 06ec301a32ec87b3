# @package _global_
# Pure TD3 (no expert) with the target-sum actor: the td3_multimodal.py default of its time (no belief statistics) (bearing,
# m = 2, 64 x 64, 48k frames, the information-gain reward, the time feature, atan2 heading) with
# model.actor_net=target_sum (per-target heading scores summed over the targets); the critic is
# the default MLP.
#   python recipes/td3_multimodal.py +experiment=td3_sum_multimodal seed=0
#   python -m activeloc.evaluate --compare checkpoint --checkpoint <run>/checkpoints/last.pt \
#       --sensor bearing --num-targets 2 --grid-size 64 --episodes 100 --seed 0 --threads 1
# (benchmarks/learned_rows.sh runs both and writes docs/data/learned/.)
model:
  activation: tanh  # the heads these runs were trained with (the default is now relu)
  belief_stats: false  # the TD3 default's observation when this row was trained
  actor_net: target_sum
optim:
  backward: autograd  # the update these runs were trained with (the default is now analytic)
replay_buffer:
  sample_per_batch: false  # one draw per update, as these runs were trained
env:
  num_envs: 16  # the envs per collected batch these runs were trained with (the default is now 32)
