# The paper's multimodal vector: robot position, measurements, estimates (+ base.yaml's extras).
defaults:
  - base
  - _self_

obs: multimodal  # fixed by the recipe: the actor sees the observation vector
normalize: true  # positions / L, ranges / (L sqrt 2), angle-encoded bearings / pi
bearing_encoding: cossin  # cossin: each bearing as (cos z, sin z); angle: raw radians
actor_net: mlp  # mlp, or target_sum (atan2 heading): one MLP shared by the targets scores
                # heading_bins headings per target, summed over the targets (Greedy-Local's
                # form), so it runs for any number of targets; the critic stays an MLP
heading_bins: 36  # target_sum: candidate headings 2 pi k / K scored per target
