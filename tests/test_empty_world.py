"""The empty square stays what it was before worlds with obstacles: bit for bit."""

from pathlib import Path

import pytest
import torch

from activeloc import ActiveLocalizationEnv

RECORDED = Path(__file__).parent / "data" / "empty_world_rollouts.pt"
CASES = {
    "bearing_torch": dict(sensor="bearing", belief_kernel="torch"),
    "bearing_cpp": dict(sensor="bearing", belief_kernel="cpp", reward="belief"),
    "range_cpp": dict(sensor="range", belief_kernel="cpp", reward="info_gain"),
    "brownian_cpp": dict(
        sensor="bearing", belief_kernel="cpp", target_motion="brownian", predict=True
    ),
}


@pytest.mark.parametrize("name", list(CASES))
def test_empty_world_rollouts_are_bit_identical_to_the_recorded_ones(name, request):
    if CASES[name]["belief_kernel"] == "cpp":
        request.getfixturevalue("cpp_kernel")
    want = torch.load(RECORDED)[name]
    env = ActiveLocalizationEnv(2, batch_size=(3,), grid_size=24, seed=7, **CASES[name])
    assert not env.world
    actions = torch.linspace(-3.0, 3.0, 8 * 3).reshape(3, 8, 1)
    td = env.reset()
    got = {k: [] for k in want}
    for t in range(8):
        td["action"] = actions[:, t]
        td = env.step(td)["next"]
        for k in want:
            got[k].append(td[k])
    for k, v in want.items():
        assert torch.equal(torch.stack(got[k], 1), v), k
    assert not {"obstacles", "detected", "occupancy"} & set(td.keys())
