"""TD3 on the belief image: the paper's "TD3 image" policy.

    python recipes/td3_image.py                                   # CPU default, ~15 minutes
    python recipes/td3_image.py env.num_targets=4 env.sensor=range collector.total_frames=50000
    python recipes/td3_image.py --config-name config_image_paper  # ResNet-34, 200 x 200 (GPU)
    python recipes/td3_image.py resume=runs/td3_image-.../checkpoints/last.pt
    python -m activeloc.evaluate --policy td3 --checkpoint runs/td3_image-.../checkpoints/last.pt

The actor sees the summed belief histogram as an S x S image and the robot position; the loop
is TorchRL's TD3: collect a batch with a noisy actor, store its transitions, run
``utd_ratio * frames`` critic updates with an actor and target update every
``policy_update_delay`` of them, evaluate and checkpoint every N frames.
"""

from __future__ import annotations

import time

import hydra
import torch
import tqdm

from activeloc import checkpoint as C
from activeloc import training as T
from activeloc.models import make_actor, make_critic

RECIPE, OBS = "td3_image", "image"


def train(cfg, recipe: str = RECIPE, obs: str = OBS) -> dict:
    """The TD3 loop; ``td3_multimodal.py`` runs it with ``obs="multimodal"``."""
    # ---- config, run folder, logger
    cfg, resumed, device, run_dir, logger = T.start_run(cfg, recipe, obs)

    # ---- env, networks, TD3 loss, exploration, optimizers
    spec = T.make_model_spec(cfg)
    env = T.make_train_env(cfg, spec, device)
    actor = make_actor(spec, device)
    critic = make_critic(spec, device)
    loss, target_updater = T.make_td3_loss(cfg, spec, actor, critic)
    exploration = T.make_exploration(cfg, spec, actor)
    optim_actor, optim_critic = T.make_optimizers(cfg, loss)
    progress = {"frames": 0, "updates": 0}
    if resumed is not None:
        progress = C.restore_training_state(
            resumed, loss, optim_actor, optim_critic, exploration, env
        )

    # ---- collector, replay buffer, evaluation
    total = cfg.collector.total_frames
    collector = None  # a resumed run that already reached total_frames only re-evaluates
    if progress["frames"] < total:
        collector = T.make_collector(cfg, env, exploration, progress["frames"])
    buffer = T.make_replay_buffer(cfg, device)
    evaluator = T.Evaluator(cfg, spec, actor, device, run_dir)
    ckpt_path = run_dir / "checkpoints" / "last.pt"

    def checkpoint():
        state = C.training_state(
            cfg, spec, actor, loss, optim_actor, optim_critic, exploration, env, progress, logger
        )
        C.save_checkpoint(state, ckpt_path)

    # ---- the TD3 loop
    bar = tqdm.tqdm(total=total, initial=progress["frames"], disable=not cfg.logger.progress_bar)
    shown = {}
    tic = time.perf_counter()
    for batch in collector or ():
        frames = batch.numel()
        before, progress["frames"] = progress["frames"], progress["frames"] + frames
        exploration[1].step(frames)
        buffer.extend(T.to_transitions(batch, spec.obs_keys))  # never the raw log_belief

        metrics = {}
        if len(buffer) >= max(cfg.optim.learning_starts, cfg.optim.batch_size):
            losses = []
            for _ in range(max(1, round(cfg.optim.utd_ratio * frames))):
                progress["updates"] += 1
                update_actor = progress["updates"] % cfg.optim.policy_update_delay == 0
                sample = buffer.sample()  # already on the training device
                losses.append(
                    T.td3_update(
                        loss, target_updater, optim_actor, optim_critic, sample, update_actor
                    )
                )
            for key in ("train/q_loss", "train/actor_loss"):
                vals = [d[key] for d in losses if key in d]
                if vals:
                    metrics[key] = torch.stack(vals).mean().item()

        done = batch["next", "done"]
        if done.any():
            metrics["train/episode_reward"] = batch["next", "episode_reward"][done].mean().item()
            metrics["train/final_error"] = (
                batch["next", "localization_error"].mean(-1, keepdim=True)[done].mean().item()
            )
        now = time.perf_counter()
        metrics["train/fps"] = frames / (now - tic)
        tic = now
        metrics["train/exploration_std"] = float(exploration[1].sigma * cfg.exploration.std)
        last = progress["frames"] >= total
        if T.crossed(cfg.eval.every_frames, before, progress["frames"]) or last:
            metrics.update(evaluator(progress["frames"], logger))
            tic = time.perf_counter()  # frames/s measures training, not evaluation
        logger.log(metrics, progress["frames"])
        if T.crossed(cfg.checkpoint.every_frames, before, progress["frames"]):
            checkpoint()

        for key, short in (("train/episode_reward", "reward"), ("eval/final_error_mean", "eval")):
            if key in metrics:
                shown[short] = f"{metrics[key]:.3f}"
        bar.set_postfix(shown, refresh=False)
        bar.update(frames)
    bar.close()
    if collector is not None:
        collector.shutdown()

    # ---- final checkpoint, curves, evaluation against the baselines
    checkpoint()
    return T.finish_run(cfg, run_dir, ckpt_path, logger, device, progress)


@hydra.main(version_base=None, config_path=".", config_name="config_image")
def main(cfg) -> None:
    T.run_or_exit(train, cfg)


if __name__ == "__main__":
    main()
