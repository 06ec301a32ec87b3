"""SAC on the paper's multimodal vector: the same env, logging and evaluation as TD3 multimodal.

    python recipes/sac_multimodal.py                                   # CPU default
    python recipes/sac_multimodal.py env.sensor=range collector.kind=multi_sync
    python recipes/sac_multimodal.py resume=runs/sac_multimodal-.../checkpoints/last.pt
    python -m activeloc.evaluate --policy td3 --num-targets 2 --grid-size 64 \\
        --checkpoint runs/sac_multimodal-.../checkpoints/last.pt

Only the algorithm differs from ``td3_multimodal.py``: TorchRL's ``SACLoss`` (twin critics, no
state-value net, learned temperature) with a TanhNormal heading actor that explores by itself,
so there is no noise module. Each collected batch is followed by ``utd_ratio * frames`` updates,
each one actor, critic and temperature step plus a SoftUpdate of the target critics.

The checkpoint is the TD3 format: its ``actor`` is the SAC actor's deterministic policy
``k pi tanh(loc)`` exported as a TD3-shaped actor, so ``activeloc.evaluate --policy td3`` and
``load_actor`` read it; ``loss`` holds the stochastic actor, critics, targets and ``log_alpha``,
``optim.critic`` holds the critics' and the temperature's Adam states.
"""

from __future__ import annotations

import time

import hydra
import torch
import tqdm

from activeloc import checkpoint as C
from activeloc import training as T
from activeloc.models import make_critic, make_sac_actor, sac_deterministic_actor

RECIPE, OBS, ALGO = "sac_multimodal", "multimodal", "sac"


def train(cfg) -> dict:
    # ---- config, run folder, logger
    cfg, resumed, device, run_dir, logger = T.start_run(cfg, RECIPE, OBS, ALGO)

    # ---- env, networks, SAC loss, optimizers
    spec = T.make_model_spec(cfg)
    env = T.make_train_env(cfg, spec, device)
    actor = make_sac_actor(spec, device)
    critic = make_critic(spec, device)
    loss, target_updater = T.make_sac_loss(cfg, spec, actor, critic)
    optim_actor, optim_critic = T.make_sac_optimizers(cfg, loss)
    progress = {"frames": 0, "updates": 0}
    if resumed is not None:
        # The "exploration" slot holds the stochastic actor: SAC has no separate noise module.
        progress = C.restore_training_state(resumed, loss, optim_actor, optim_critic, actor, env)

    # ---- collector, replay buffer, evaluation
    total = cfg.collector.total_frames
    collector = None  # a resumed run that already reached total_frames only re-evaluates
    if progress["frames"] < total:
        collector = T.make_collector(cfg, env, actor, progress["frames"])
    buffer = T.make_replay_buffer(cfg, device)
    evaluator = T.Evaluator(cfg, spec, actor, device, run_dir)  # deterministic outside collection
    ckpt_path = run_dir / "checkpoints" / "last.pt"

    def checkpoint():
        deployed = sac_deterministic_actor(spec, actor)
        state = C.training_state(
            cfg, spec, deployed, loss, optim_actor, optim_critic, actor, env, progress, logger
        )
        state["algorithm"] = ALGO
        C.save_checkpoint(state, ckpt_path)

    # ---- the SAC loop
    bar = tqdm.tqdm(total=total, initial=progress["frames"], disable=not cfg.logger.progress_bar)
    shown = {}
    tic = time.perf_counter()
    for batch in collector or ():
        frames = batch.numel()
        before, progress["frames"] = progress["frames"], progress["frames"] + frames
        buffer.extend(T.to_transitions(batch, spec.obs_keys))  # never the raw log_belief

        metrics = {}
        if len(buffer) >= max(cfg.optim.learning_starts, cfg.optim.batch_size):
            losses = []
            for _ in range(max(1, round(cfg.optim.utd_ratio * frames))):
                progress["updates"] += 1
                sample = buffer.sample()  # already on the training device
                losses.append(T.sac_update(loss, target_updater, optim_actor, optim_critic, sample))
            for key in losses[0]:
                metrics[key] = torch.stack([d[key] for d in losses]).mean().item()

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
            ("train/alpha", "alpha"),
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


@hydra.main(version_base=None, config_path=".", config_name="config_sac_multimodal")
def main(cfg) -> None:
    T.run_or_exit(train, cfg)


if __name__ == "__main__":
    main()
