# The networks' fields both observations have (activeloc.models.ModelSpec; its defaults are
# these values, tests/test_config.py holds them equal).
hidden: [256, 256]  # actor and critic MLP heads
activation: relu  # heads' hidden layers: relu (the authors' TD3) or tanh
heading: atan2  # deterministic actor's output: atan2 (two outputs (x, y), heading atan2(y, x):
                # no seam, no saturation) or tanh (wrap(k pi tanh u); the paper: k = 1)
heading_scale: 2.0  # k of the tanh heading (and of the TanhNormal actors of SAC / PPO); k = 1,
                    # the paper's, puts the +-pi seam where the tanh saturates
belief_stats: true  # + per target the belief's mean, std (x, y), correlation and entropy; the
                    # actor then runs for this num_targets only
time_feature: true  # + the remaining episode time (max_steps - step) / max_steps
num_rays: 8  # in a world (obstacles or limited sensing): range-finder directions in the vector
