"""Records tests/data/empty_world_rollouts.pt: the empty world's rollouts, recorded at a07a30f (the
commit before worlds with obstacles) with `python tests/record_empty_world.py OUT.pt`;
tests/test_empty_world.py replays the same rollouts with :func:`rollout` and compares."""

import sys

import torch

from activeloc import ActiveLocalizationEnv

CASES = {
    "bearing_torch": dict(sensor="bearing", belief_kernel="torch"),
    "bearing_cpp": dict(sensor="bearing", belief_kernel="cpp", reward="belief"),
    "range_cpp": dict(sensor="range", belief_kernel="cpp", reward="info_gain"),
    "brownian_cpp": dict(
        sensor="bearing", belief_kernel="cpp", target_motion="brownian", predict=True
    ),
}
KEYS = [
    "robot_position",
    "measurement",
    "target_estimate",
    "log_belief",
    "target_position",
    "localization_error",
    "reward",
]


def rollout(name: str):
    """Case ``name``'s env and its 8 steps from reset with fixed headings: (env, {key: (3, 8,
    ...)}, the last state)."""
    env = ActiveLocalizationEnv(2, batch_size=(3,), grid_size=24, seed=7, **CASES[name])
    actions = torch.linspace(-3.0, 3.0, 8 * 3).reshape(3, 8, 1)
    td = env.reset()
    steps = []
    for t in range(8):
        td["action"] = actions[:, t]
        td = env.step(td)["next"]
        steps.append(td.select(*[k for k in KEYS if k in td.keys()]).clone())
    return env, torch.stack(steps, 1).to_dict(), td


if __name__ == "__main__":
    torch.manual_seed(0)
    torch.save({name: rollout(name)[1] for name in CASES}, sys.argv[1])
