"""Records tests/data/transforms_empty_world.pt: make_env's observations in the empty world,
recorded at 64fef47 (before the world's observation parts) with
`python tests/record_transforms_empty_world.py OUT.pt`; tests/test_transforms.py replays the
same rollouts with :func:`make` and :func:`frames` and compares."""

import sys

import torch

from activeloc.transforms import make_env

CASES = {
    "multimodal": dict(obs="multimodal"),
    "multimodal_raw": dict(obs="multimodal", normalize=False, bearing_encoding="angle"),
    "multimodal_range": dict(obs="multimodal", sensor="range"),
    "multimodal_stats_time": dict(obs="multimodal", belief_stats=True, time_feature=True),
    "image": dict(obs="image", image_size=8),
    "image_same": dict(obs="image", image_size=12),
    "image_uint8_up": dict(obs="image", image_size=20, image_dtype="uint8"),
    "image_stats_time": dict(obs="image", image_size=8, belief_stats=True, time_feature=True),
    "image_vector": dict(obs="image", image_size=8, vector=True, time_feature=True),
}
OUT_KEYS = ("observation", "belief_image", "time_left", "belief_stats")


def make(kw: dict):
    """The recorded cases' env with a case's observation keywords ``kw``."""
    return make_env(
        num_targets=2, grid_size=12, max_steps=6, batch_size=(2,), seed=5, belief_kernel="torch",
        **kw,
    )  # fmt: skip


def frames(env):
    """The reset state and 4 steps with fixed headings, stacked: (2, 5) (rewards left out)."""
    actions = torch.linspace(-3.0, 3.0, 4 * 2).reshape(2, 4, 1)
    td = env.reset()
    out = [td.clone()]
    for t in range(4):
        td = env.step(td.clone().set("action", actions[:, t]))["next"]
        out.append(td.exclude("reward").clone())
    return torch.stack(out, 1)


if __name__ == "__main__":
    out = {}
    for name, kw in CASES.items():
        env = make(kw)
        spec = {}
        for k in OUT_KEYS:
            if k in env.observation_spec.keys():
                s = env.observation_spec[k]
                spec[k] = {
                    "shape": tuple(s.shape),
                    "dtype": s.dtype,
                    "low": s.space.low.clone(),
                    "high": s.space.high.clone(),
                }
        out[name] = {"kwargs": kw, "td": frames(env).to_dict(), "spec": spec}
    torch.save(out, sys.argv[1])
