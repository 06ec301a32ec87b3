"""The empty square stays what it was before worlds with obstacles: bit for bit."""

from pathlib import Path

import pytest
import torch
from record_empty_world import CASES, rollout

RECORDED = Path(__file__).parent / "data" / "empty_world_rollouts.pt"


@pytest.mark.parametrize("name", list(CASES))
def test_empty_world_rollouts_are_bit_identical_to_the_recorded_ones(name, request):
    if CASES[name]["belief_kernel"] == "cpp":
        request.getfixturevalue("cpp_kernel")
    want = torch.load(RECORDED)[name]
    env, got, last = rollout(name)
    assert not env.world
    assert set(got) == set(want)
    for k, v in want.items():
        assert torch.equal(got[k], v), k
    assert not {"obstacles", "detected", "occupancy"} & set(last.keys())
