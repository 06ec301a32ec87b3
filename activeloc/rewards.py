"""Reward functions: small objects with one method, computed after the belief update.

A reward sees the step's :class:`RewardInputs` and returns (*B,). ``needs_image_mean`` tells the
env to compute the belief image's mean intensity in the same pass as the update.
"""

from __future__ import annotations

from dataclasses import dataclass

import torch

__all__ = ["RewardInputs", "Reward", "ErrorReward", "BeliefReward", "REWARDS", "make_reward"]


@dataclass
class RewardInputs:
    localization_error: torch.Tensor  # (*B, m): ||q_hat_i - q_i||, uses the truth
    log_belief: torch.Tensor  # (*B, m, G, G)
    image_mean: torch.Tensor | None  # (*B,): mean of the G x G belief image in [0, 1]


class Reward:
    name = "base"
    needs_image_mean = False
    uses_truth = False

    def __call__(self, inputs: RewardInputs) -> torch.Tensor:
        raise NotImplementedError


class ErrorReward(Reward):
    """Minus the mean localization error over the targets (the authors' code; supervised)."""

    name = "error"
    uses_truth = True

    def __call__(self, inputs):
        return -inputs.localization_error.mean(-1)


class BeliefReward(Reward):
    """Minus the mean pixel intensity of the belief image (the paper's unsupervised reward)."""

    name = "belief"
    needs_image_mean = True

    def __call__(self, inputs):
        return -inputs.image_mean


REWARDS = {"error": ErrorReward, "belief": BeliefReward}


def make_reward(reward: str | Reward) -> Reward:
    if isinstance(reward, Reward):
        return reward
    try:
        return REWARDS[reward]()
    except (KeyError, TypeError):
        raise ValueError(
            f"reward must be one of {sorted(REWARDS)} or a Reward instance, got {reward!r}"
        ) from None
