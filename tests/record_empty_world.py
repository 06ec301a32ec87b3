"""Records tests/data/empty_world_rollouts.pt: the empty world's rollouts, recorded at a07a30f (the
commit before worlds with obstacles) with `python tests/data/record_empty_world.py OUT.pt`."""

import sys

import torch

from activeloc import ActiveLocalizationEnv

torch.manual_seed(0)
out = {}
cases = {
    "bearing_torch": dict(sensor="bearing", belief_kernel="torch"),
    "bearing_cpp": dict(sensor="bearing", belief_kernel="cpp", reward="belief"),
    "range_cpp": dict(sensor="range", belief_kernel="cpp", reward="info_gain"),
    "brownian_cpp": dict(
        sensor="bearing", belief_kernel="cpp", target_motion="brownian", predict=True
    ),
}
actions = torch.linspace(-3.0, 3.0, 8 * 3).reshape(3, 8, 1)
keys = [
    "robot_position",
    "measurement",
    "target_estimate",
    "log_belief",
    "target_position",
    "localization_error",
    "reward",
]
for name, kw in cases.items():
    env = ActiveLocalizationEnv(2, batch_size=(3,), grid_size=24, seed=7, **kw)
    td = env.reset()
    steps = []
    for t in range(8):
        td["action"] = actions[:, t]
        td = env.step(td)
        steps.append(td["next"].select(*[k for k in keys if k in td["next"].keys()]).clone())
        td = td["next"]
    out[name] = torch.stack(steps, 1).to_dict()
torch.save(out, sys.argv[1])
