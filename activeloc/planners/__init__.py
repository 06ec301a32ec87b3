"""Batched planning baselines, each a TorchRL policy ``td -> td`` that writes ``action`` (*B, 1).

=================  ===========================================================  ==============
name               rule                                                         reads
=================  ===========================================================  ==============
``random``         uniform headings from a seeded generator                     position
``offline-fisher`` paper's Algorithm 1: min sum_i 1/det J_i at the truth        truth (oracle)
``fisher-estimate`` the same rule at the current estimates                     estimates
``greedy-local``   max one-step expected information I(X; Z) on the beliefs     beliefs
``lookahead``      receding horizon, min Bayesian CRB of 2-segment plans        beliefs
=================  ===========================================================  ==============

Example::

    env = ActiveLocalizationEnv(num_targets=2, batch_size=(16,), seed=0)
    td = env.rollout(50, make_planner("greedy-local", env), break_when_any_done=False)

Only ``offline-fisher`` reads ``target_position``.

In worlds with obstacles and limited sensing (:mod:`activeloc.world`) every planner reads the
discs from ``obstacles``, moves its candidates as the env moves the robot and never takes a
heading a disc blocks while another is free (:class:`~activeloc.planners.base.Planner`);
``greedy-local`` scores the information of a detection or a miss as well as the measurement's,
and the Fisher planners and ``lookahead`` weight each measurement's information by its detection
probability.
"""

from __future__ import annotations

from activeloc.planners.base import Planner, PlannerSettings, candidate_headings, env_params
from activeloc.planners.greedy_local import GreedyLocalPlanner
from activeloc.planners.lookahead import LookaheadPlanner
from activeloc.planners.offline_fisher import (
    FisherEstimatePlanner,
    FisherPlanner,
    OfflineFisherPlanner,
)
from activeloc.planners.random_headings import RandomPlanner

__all__ = [
    "PLANNERS",
    "make_planner",
    "Planner",
    "PlannerSettings",
    "RandomPlanner",
    "FisherPlanner",
    "OfflineFisherPlanner",
    "FisherEstimatePlanner",
    "GreedyLocalPlanner",
    "LookaheadPlanner",
    "candidate_headings",
    "env_params",
]

PLANNERS: dict[str, type[Planner]] = {
    "random": RandomPlanner,
    "offline-fisher": OfflineFisherPlanner,
    "fisher-estimate": FisherEstimatePlanner,
    "greedy-local": GreedyLocalPlanner,
    "lookahead": LookaheadPlanner,
}


def make_planner(name: str, env, **kwargs) -> Planner:
    """Build the planner ``name`` for ``env`` (an env, a ``TransformedEnv`` or ``EnvParams``).

    ``kwargs`` go to the planner's constructor (e.g. ``seed`` for ``random``, ``num_headings``).
    """
    try:
        cls = PLANNERS[name]
    except (KeyError, TypeError):
        raise ValueError(f"planner name must be one of {sorted(PLANNERS)}, got {name!r}") from None
    return cls(env, **kwargs)
