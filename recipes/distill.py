"""Planner-guided learning: DAgger with a planner as the expert, on either observation.

    python recipes/distill.py                                       # multimodal, CPU default
    python recipes/distill.py model=image                           # the belief-image actor
    python recipes/distill.py dagger.expert=lookahead env.sensor=range
    python recipes/distill.py resume=runs/distill_multimodal-.../checkpoints/last.pt
    python -m activeloc.evaluate --policy checkpoint --num-targets 2 --grid-size 64 \\
        --checkpoint runs/distill_multimodal-.../checkpoints/last.pt

Each collected batch is one DAgger iteration (with the default 800 frames, one 50-step episode
of each of the 16 envs): act with the mixture that executes the expert's heading with
probability ``beta_i = dagger.beta_decay ** i`` (iteration 0: the expert alone), label every
visited state with the expert's heading, add the (observation, heading) pairs to the aggregated
dataset, then run ``utd_ratio * frames`` Adam steps of the periodic loss ``1 - cos(a - a_e)`` on
uniform samples of all the pairs so far. The actor is :func:`~activeloc.models.make_actor`'s,
the network TD3 trains, and the checkpoint is every recipe's (``algorithm: distill``, one
``actor`` optimizer, plus the dataset, so a resumed run keeps every label), so ``activeloc.
evaluate --policy checkpoint`` reads it and a TD3 run can start from its actor
(:func:`activeloc.training.distill.init_actor_from`). The expert reads the beliefs; the actor
reads only its observation, so it decides in a fraction of the planner's time.
"""

from __future__ import annotations

import math

import hydra
import torch

from activeloc import checkpoint as C
from activeloc import training as T
from activeloc.models import make_actor
from activeloc.training import distill as D

ALGO = "distill"


def train(cfg) -> dict:
    # ---- config, run folder, logger; the observation is the config's (or the resumed run's)
    obs = D.recipe_obs(cfg)
    cfg, resumed, device, run_dir, logger = T.start_run(cfg, f"distill_{obs}", obs, ALGO)

    # ---- env, actor, expert, loss, optimizer, aggregated dataset
    spec = T.make_model_spec(cfg)
    env = T.make_train_env(cfg, spec, device)
    actor = make_actor(spec, device)
    expert = D.make_expert(cfg, env)
    loss = D.HeadingLoss(actor, spec.obs_keys)
    optim = D.make_optimizers(cfg, loss)
    dataset = D.make_dataset(cfg, device)
    progress = {"frames": 0, "updates": 0}
    if resumed is not None:
        progress = C.restore_training_state(resumed, loss, optim, env)
        D.restore_dataset(dataset, resumed)

    # ---- collector (the beta mixture acts, the expert labels), evaluation
    policy = D.DAggerPolicy(actor, expert, spec.obs_keys)
    collector = None  # a resumed run that already reached total_frames only re-evaluates
    if progress["frames"] < cfg.collector.total_frames:
        collector = T.make_collector(cfg, env, policy, progress["frames"])
    evaluator = T.Evaluator(cfg, spec, actor, device, run_dir)
    ckpt_path = run_dir / "checkpoints" / "last.pt"

    def checkpoint(name="last.pt"):
        state = C.training_state(
            cfg, spec, actor, loss, optim, env, progress, logger, algorithm=ALGO
        )
        state["dataset"] = D.dataset_state(dataset)
        C.save_checkpoint(state, ckpt_path.with_name(name))

    # ---- the supervised update on a uniform sample of every pair labelled so far
    def update(sample) -> dict:
        out = loss(sample)
        optim["actor"].zero_grad(set_to_none=True)
        out["loss_actor"].backward()
        optim["actor"].step()
        return {
            "train/actor_loss": out["loss_actor"].detach(),
            "train/heading_error": out["heading_error"],
        }

    # ---- the loop: one collected batch is one DAgger iteration
    show = {
        "train/onpolicy_heading_error_deg": "disagree",
        "train/beta": "beta",
        "eval/final_error_mean": "eval",
    }
    book = T.Bookkeeper(cfg, progress, logger, evaluator, checkpoint, show)
    fpb = cfg.collector.frames_per_batch
    policy.beta = D.beta_at(cfg, progress["frames"] // fpb)
    for batch in collector or ():
        frames = book.start(batch)
        # How far the actor is from its teacher on the states of this batch, before learning them.
        gap = D.heading_error(batch[D.LEARNER_KEY], batch[D.EXPERT_KEY])
        metrics = {
            "train/onpolicy_heading_error_deg": math.degrees(gap.mean().item()),
            "train/beta": policy.beta,
            "train/expert_ms_per_env_step": 1e3 * policy.expert_seconds / frames,
        }
        policy.expert_seconds = 0.0
        dataset.extend(D.to_labels(batch, spec.obs_keys))  # never the raw log_belief
        metrics["train/dataset_size"] = len(dataset)

        losses = []
        for _ in range(max(1, round(cfg.optim.utd_ratio * frames))):
            progress["updates"] += 1
            losses.append(update(dataset.sample()))
        metrics["train/actor_loss"] = (
            torch.stack([d["train/actor_loss"] for d in losses]).mean().item()
        )
        err = torch.stack([d["train/heading_error"] for d in losses]).mean().item()
        metrics["train/heading_error_deg"] = math.degrees(err)
        policy.beta = D.beta_at(cfg, progress["frames"] // fpb)  # the next iteration's mixture
        book.finish(batch, metrics)
    book.close(collector)

    # ---- final checkpoint, curves, evaluation against the baselines
    checkpoint()
    return T.finish_run(cfg, run_dir, ckpt_path, logger, device, progress, label=ALGO)


@hydra.main(version_base=None, config_path=".", config_name="config_distill")
def main(cfg) -> None:
    T.run_or_exit(train, cfg)


if __name__ == "__main__":
    main()
