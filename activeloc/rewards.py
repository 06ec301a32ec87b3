"""Reward functions: small objects with one method, computed after the belief update.

A reward sees the step's :class:`RewardInputs` and returns (*B,). ``needs_image_mean`` tells the
env to compute the belief image's mean intensity in the same pass as the update.

==============  ===========================================================  ===========
name            reward                                                       uses truth
==============  ===========================================================  ===========
``error``       minus the mean localization error (the authors' code)         yes
``belief``      minus the mean pixel intensity of the belief image (paper)   no
``info_gain``   decrease of the beliefs' total entropy over the step (nats)  no
==============  ===========================================================  ===========
"""

from __future__ import annotations

from dataclasses import dataclass

import torch

from activeloc import belief as B

__all__ = [
    "RewardInputs",
    "Reward",
    "ErrorReward",
    "BeliefReward",
    "InformationGainReward",
    "REWARDS",
    "make_reward",
]


@dataclass
class RewardInputs:
    localization_error: torch.Tensor  # (*B, m): ||q_hat_i - q_i||, uses the truth
    log_belief: torch.Tensor  # (*B, m, G, G)
    image_mean: torch.Tensor | None  # (*B,): mean of the G x G belief image in [0, 1]
    # (*B, m, G, G): the belief the step started from (the previous step's posterior, before
    # any prediction step)
    prev_log_belief: torch.Tensor | None = None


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


class InformationGainReward(Reward):
    """The step's information gain: ``H(previous beliefs) - H(beliefs)``, nats, summed over targets.

    ``H`` is the entropy of each normalized histogram (:func:`activeloc.belief.entropy`). It
    reads no truth, and unlike the image mean it keeps rewarding progress once the beliefs are
    peaked (the entropy keeps falling as a peak narrows, the image mean barely moves). Over an
    episode the rewards sum to ``H(after reset) - H(last)`` (with ``gamma = 1``), so the
    return is the total entropy reduction and the shaping adds no preference of its own. With
    moving targets and ``predict=True`` the step's prediction blur, which widens the beliefs,
    is part of the step, so its reward can be negative.
    """

    name = "info_gain"

    def __call__(self, inputs):
        if inputs.prev_log_belief is None:
            raise ValueError("the info_gain reward needs RewardInputs.prev_log_belief")
        gain = B.entropy(inputs.prev_log_belief) - B.entropy(inputs.log_belief)  # (*B, m)
        return gain.sum(-1)


REWARDS = {"error": ErrorReward, "belief": BeliefReward, "info_gain": InformationGainReward}


def make_reward(reward: str | Reward) -> Reward:
    if isinstance(reward, Reward):
        return reward
    try:
        return REWARDS[reward]()
    except (KeyError, TypeError):
        raise ValueError(
            f"reward must be one of {sorted(REWARDS)} or a Reward instance, got {reward!r}"
        ) from None
