"""PPO on the belief image: the TD3 image recipe's env, networks and logging with ClipPPOLoss.

    python recipes/ppo_image.py                                   # CPU default
    python recipes/ppo_image.py env.sensor=range collector.kind=multi_sync
    python recipes/ppo_image.py collector.kind=ray collector.num_workers=2
    python recipes/ppo_image.py resume=runs/ppo_image-.../checkpoints/last.pt
    python -m activeloc.evaluate --policy td3 --num-targets 2 --grid-size 64 \\
        --checkpoint runs/ppo_image-.../checkpoints/last.pt

On-policy, so there is no replay buffer: each collected batch (``frames_per_batch`` frames from
the current actor) gets advantages from TorchRL's ``GAE`` with the value net, and is then split
into ``minibatch_size`` minibatches in a fresh random order for ``ppo_epochs`` epochs of
``ClipPPOLoss`` (clipped surrogate, value loss, entropy bonus); then it is thrown away. The actor
is the SAC actor's TanhNormal heading on the same image encoder, writing its log-probability;
the value net has its own encoder.

The checkpoint is the TD3 format: its ``actor`` is the PPO actor's deterministic policy
``k pi tanh(loc)`` exported as a TD3-shaped actor, so ``activeloc.evaluate --policy td3`` and
``load_actor`` read it; ``loss`` holds the stochastic actor and the value net, ``optim`` their
two Adam states.
"""

from __future__ import annotations

import time

import hydra
import torch
import tqdm

from activeloc import checkpoint as C
from activeloc import training as T
from activeloc.models import make_ppo_actor, make_value, sac_deterministic_actor

RECIPE, OBS, ALGO = "ppo_image", "image", "ppo"


def train(cfg) -> dict:
    # ---- config, run folder, logger
    cfg, resumed, device, run_dir, logger = T.start_run(cfg, RECIPE, OBS, ALGO)

    # ---- env, networks, PPO loss and GAE, optimizers
    spec = T.make_model_spec(cfg)
    env = T.make_train_env(cfg, spec, device)
    actor = make_ppo_actor(spec, device)
    value = make_value(spec, device)
    loss, gae = T.make_ppo_loss(cfg, actor, value)
    optim_actor, optim_critic = T.make_ppo_optimizers(cfg, loss)
    progress = {"frames": 0, "updates": 0}
    if resumed is not None:
        # The "exploration" slot holds the stochastic actor: PPO has no separate noise module.
        progress = C.restore_training_state(resumed, loss, optim_actor, optim_critic, actor, env)

    # ---- collector (the live actor samples headings), evaluation
    total = cfg.collector.total_frames
    collector = None  # a resumed run that already reached total_frames only re-evaluates
    if progress["frames"] < total:
        collector = T.make_collector(cfg, env, actor, progress["frames"])
    evaluator = T.Evaluator(cfg, spec, actor, device, run_dir)  # deterministic outside collection
    ckpt_path = run_dir / "checkpoints" / "last.pt"
    log_prob_key = loss.tensor_keys.sample_log_prob  # "action_log_prob", written by the actor

    def checkpoint():
        deployed = sac_deterministic_actor(spec, actor)
        state = C.training_state(
            cfg, spec, deployed, loss, optim_actor, optim_critic, actor, env, progress, logger
        )
        state["algorithm"] = ALGO
        C.save_checkpoint(state, ckpt_path)

    # ---- the PPO loop
    bar = tqdm.tqdm(total=total, initial=progress["frames"], disable=not cfg.logger.progress_bar)
    shown = {}
    tic = time.perf_counter()
    for batch in collector or ():
        frames = batch.numel()
        before, progress["frames"] = progress["frames"], progress["frames"] + frames

        # Advantages along time: (num_envs, T) batches, or (workers, num_envs, T) -> (N, T).
        data = T.to_rollout(batch, spec.obs_keys, [log_prob_key]).to(device)  # no log_belief
        data = data.reshape(-1, data.shape[-1])
        data["next", "reward"] = data["next", "reward"] * cfg.optim.reward_scale  # value scale
        with torch.no_grad():
            data = gae(data)
        data = data.reshape(-1)
        losses = []
        for _ in range(cfg.optim.ppo_epochs):
            for minibatch in T.minibatches(data, cfg.optim.minibatch_size):
                progress["updates"] += 1
                losses.append(
                    T.ppo_update(
                        loss, optim_actor, optim_critic, minibatch, cfg.optim.max_grad_norm
                    )
                )
        metrics = {key: torch.stack([d[key] for d in losses]).mean().item() for key in losses[0]}

        done = batch["next", "done"]
        if done.any():
            metrics["train/episode_reward"] = batch["next", "episode_reward"][done].mean().item()
            metrics["train/final_error"] = (
                batch["next", "localization_error"].mean(-1, keepdim=True)[done].mean().item()
            )
        now = time.perf_counter()
        metrics["train/fps"] = frames / (now - tic)
        tic = now
        last = progress["frames"] >= total
        if T.crossed(cfg.eval.every_frames, before, progress["frames"]) or last:
            metrics.update(evaluator(progress["frames"], logger))
            tic = time.perf_counter()  # frames/s measures training, not evaluation
        logger.log(metrics, progress["frames"])
        if T.crossed(cfg.checkpoint.every_frames, before, progress["frames"]):
            checkpoint()

        for key, short in (
            ("train/episode_reward", "reward"),
            ("train/entropy", "entropy"),
            ("eval/final_error_mean", "eval"),
        ):
            if key in metrics:
                shown[short] = f"{metrics[key]:.3f}"
        bar.set_postfix(shown, refresh=False)
        bar.update(frames)
    bar.close()
    if collector is not None:
        collector.shutdown()

    # ---- final checkpoint, curves, evaluation against the baselines
    checkpoint()
    return T.finish_run(cfg, run_dir, ckpt_path, logger, device, progress, label=ALGO)


@hydra.main(version_base=None, config_path=".", config_name="config_ppo_image")
def main(cfg) -> None:
    T.run_or_exit(train, cfg)


if __name__ == "__main__":
    main()
