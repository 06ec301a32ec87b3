"""SAC on the paper's multimodal vector: the same env, logging and evaluation as TD3 multimodal.

    python recipes/sac_multimodal.py                                   # CPU default
    python recipes/sac_multimodal.py env.sensor=range collector.kind=multi_sync
    python recipes/sac_multimodal.py resume=runs/sac_multimodal-.../checkpoints/last.pt
    python -m activeloc.evaluate --policy checkpoint --num-targets 2 --grid-size 64 \\
        --checkpoint runs/sac_multimodal-.../checkpoints/last.pt

Only the algorithm differs from ``td3_multimodal.py``: TorchRL's ``SACLoss`` (twin critics, no
state-value net, learned temperature) with a TanhNormal heading actor that explores by itself,
so there is no noise module. Each collected batch is followed by ``utd_ratio * frames`` updates,
each one actor, critic and temperature step plus a SoftUpdate of the target critics.

The checkpoint's ``actor`` is the stochastic actor's deterministic policy ``k pi tanh(loc)``
(:func:`~activeloc.models.export_deterministic_actor`), so ``activeloc.evaluate --policy
checkpoint`` and ``load_actor`` read it like any other; ``loss`` holds the stochastic actor,
critics, targets and ``log_alpha``; ``optim`` the actor's, critics' and temperature's Adam states.
"""

from __future__ import annotations

import hydra

from activeloc import checkpoint as C
from activeloc import training as T
from activeloc.models import export_deterministic_actor, make_critic, make_sac_actor

RECIPE, OBS, ALGO = "sac_multimodal", "multimodal", "sac"


def train(cfg) -> dict:
    # ---- config, run folder, logger
    cfg, resumed, device, run_dir, logger = T.start_run(cfg, RECIPE, OBS, ALGO)

    # ---- env, networks, SAC loss, optimizers
    spec = T.make_model_spec(cfg)
    env = T.make_train_env(cfg, spec, device)
    actor = make_sac_actor(spec, device)
    critic = make_critic(spec, device)
    loss, target_updater = T.sac.make_loss(cfg, spec, actor, critic)
    optim = T.sac.make_optimizers(cfg, loss)
    progress = {"frames": 0, "updates": 0}
    if resumed is not None:
        progress = C.restore_training_state(resumed, loss, optim, env)

    # ---- collector (the stochastic actor explores), replay buffer, evaluation
    collector = None  # a resumed run that already reached total_frames only re-evaluates
    if progress["frames"] < cfg.collector.total_frames:
        collector = T.make_collector(cfg, env, actor, progress["frames"])
    buffer = T.make_replay_buffer(cfg, device)
    evaluator = T.Evaluator(cfg, spec, actor, device, run_dir)  # deterministic outside collection
    ckpt_path = run_dir / "checkpoints" / "last.pt"

    def checkpoint(name="last.pt"):
        deployed = export_deterministic_actor(spec, actor)
        state = C.training_state(
            cfg, spec, deployed, loss, optim, env, progress, logger, algorithm=ALGO
        )
        C.save_checkpoint(state, ckpt_path.with_name(name))

    # ---- the SAC update: actor, twin critics and temperature from one sample, then the targets.
    # The three losses touch disjoint parameters (the actor loss reads detached critics), so one
    # backward serves all three.
    def update(sample) -> dict:
        out = loss(sample)
        total = out["loss_actor"] + out["loss_qvalue"] + out["loss_alpha"]
        for opt in optim.values():
            opt.zero_grad(set_to_none=True)
        total.backward()
        for opt in optim.values():
            opt.step()
        target_updater.step()
        return {
            "train/q_loss": out["loss_qvalue"].detach(),
            "train/actor_loss": out["loss_actor"].detach(),
            "train/alpha_loss": out["loss_alpha"].detach(),
            "train/alpha": out["alpha"].detach(),
            "train/entropy": out["entropy"].detach(),
        }

    # ---- the loop
    show = {
        "train/episode_reward": "reward",
        "train/alpha": "alpha",
        "eval/final_error_mean": "eval",
    }
    book = T.Bookkeeper(cfg, progress, logger, evaluator, checkpoint, show)
    for batch in collector or ():
        frames = book.start(batch)
        buffer.extend(T.to_transitions(batch, spec.obs_keys))  # never the raw log_belief

        metrics = {}
        if len(buffer) >= max(cfg.optim.learning_starts, cfg.optim.batch_size):
            losses = []
            num_updates = max(1, round(cfg.optim.utd_ratio * frames))
            for sample in T.replay_samples(buffer, num_updates):  # one draw (uniform replay)
                progress["updates"] += 1
                losses.append(update(sample))
                # SACLoss weighted its critic loss by priority_weight and wrote |Q - target|
                T.update_priorities(buffer, sample, sample["td_error"])
            metrics.update(T.mean_losses(losses))
        book.finish(batch, metrics)
    book.close(collector)

    # ---- final checkpoint, curves, evaluation against the baselines
    checkpoint()
    return T.finish_run(cfg, run_dir, ckpt_path, logger, device, progress, label=ALGO)


@hydra.main(version_base=None, config_path=".", config_name="config_sac_multimodal")
def main(cfg) -> None:
    T.run_or_exit(train, cfg)


if __name__ == "__main__":
    main()
