"""TD3 on the belief image: the paper's "TD3 image" policy.

    python recipes/td3_image.py                                   # CPU default, ~15 minutes
    python recipes/td3_image.py env.num_targets=4 env.sensor=range collector.total_frames=50000
    python recipes/td3_image.py --config-name config_image_paper  # ResNet-34, 200 x 200 (GPU)
    python recipes/td3_image.py resume=runs/td3_image-.../checkpoints/last.pt
    python recipes/td3_image.py init_from=runs/distill_image-.../checkpoints/last.pt \\
        model.latent_dim=128 model.vector=false model.belief_stats=false \\
        optim.actor_frozen_frames=4000 collector.init_random_frames=0
        # fine-tune a distilled actor (the distill config's image actor: the paper's 128-d
        # latent, the position and the time, no vector)
        # (add optim.bc_coef=0.8 to keep it near its start, TD3+BC-style)
    python -m activeloc.evaluate --policy checkpoint \\
        --checkpoint runs/td3_image-.../checkpoints/last.pt

The actor sees the summed belief histogram as an S x S image and the robot position (on the CPU
default through a 16-d latent of one encoder shared with the critics, with the multimodal
vector beside it: ``model.vector``); the loop
is TorchRL's TD3: collect a batch with a noisy actor, store its transitions, run
``utd_ratio * frames`` critic updates with an actor and target update every
``policy_update_delay`` of them, evaluate and checkpoint every N frames.
``td3_multimodal.py`` runs this same loop on the paper's multimodal vector.
"""

from __future__ import annotations

import hydra

from activeloc import checkpoint as C
from activeloc import training as T
from activeloc.models import make_actor, make_critic

RECIPE, OBS, ALGO = "td3_image", "image", "td3"


def train(cfg, recipe: str = RECIPE, obs: str = OBS) -> dict:
    # ---- config, run folder, logger
    cfg, resumed, device, run_dir, logger = T.start_run(cfg, recipe, obs, ALGO)

    # ---- env, networks, TD3 loss, exploration, optimizers
    spec = T.make_model_spec(cfg)
    env = T.make_train_env(cfg, spec, device)
    actor = make_actor(spec, device)
    # init_from=<checkpoint>: start from another run's actor (e.g. a distilled one), fine-tune it
    source = T.td3.warm_start(cfg, spec, actor) if resumed is None else None
    if source is not None:
        frames = source["progress"].get("frames", 0)
        print(f"init_from: the actor of {cfg.init_from} ({source['algorithm']}, {frames} frames)")
    # optim.bc_coef > 0: a frozen copy of that actor, which the actor loss keeps the policy near
    anchor = T.td3.make_anchor(cfg, actor, resumed)
    critic = make_critic(spec, device, actor=actor)  # actor: its encoder, if model.shared_encoder
    loss, _ = T.td3.make_loss(cfg, spec, actor, critic)
    # optim.actor_ema > 0: a moving average of the actor's weights is what gets evaluated and saved
    average = T.td3.make_actor_average(cfg, actor, resumed)
    deployed = actor if average is None else average.module
    exploration = T.td3.make_exploration(cfg, spec, actor)
    optim = T.td3.make_optimizers(cfg, loss)
    progress = {"frames": 0, "updates": 0}
    if resumed is not None:
        progress = C.restore_training_state(resumed, loss, optim, env, exploration)

    # ---- collector, replay buffer, evaluation
    collector = None  # a resumed run that already reached total_frames only re-evaluates
    if progress["frames"] < cfg.collector.total_frames:
        collector = T.make_collector(cfg, env, exploration, progress["frames"])
    buffer = T.make_replay_buffer(cfg, device)
    evaluator = T.Evaluator(cfg, spec, deployed, device, run_dir)
    ckpt_path = run_dir / "checkpoints" / "last.pt"

    def checkpoint(name="last.pt"):
        state = C.training_state(
            cfg,
            spec,
            deployed,
            loss,
            optim,
            env,
            progress,
            logger,
            algorithm=ALGO,
            exploration=exploration,
            anchor=anchor,
        )
        C.save_checkpoint(state, ckpt_path.with_name(name))

    # ---- the TD3 update: a critic step, and every policy_update_delay an actor + target step,
    # on the loss's own parameters without its tensordict plumbing (T.td3.TD3Update; same
    # losses as TD3Loss.value_loss / actor_loss, ~1.6x faster on a CPU; compiled if optim.compile;
    # with optim.backward=analytic, td3_multimodal's default, the gradients are written out)
    update = T.td3.TD3Update(cfg, spec, loss, optim, anchor)

    # ---- the loop
    book = T.Bookkeeper(cfg, progress, logger, evaluator, checkpoint)
    for batch in collector or ():
        frames = book.start(batch)
        exploration[1].step(frames)
        buffer.extend(T.to_transitions(batch, spec.obs_keys))  # never the raw log_belief

        metrics = {}
        if len(buffer) >= max(cfg.optim.learning_starts, cfg.optim.batch_size):
            losses = []
            train_actor = not T.td3.actor_frozen(cfg, progress["frames"])  # critic warm-up
            num_updates = max(1, round(cfg.optim.utd_ratio * frames))
            for sample in T.replay_samples(cfg, buffer, num_updates):  # one draw (uniform replay)
                progress["updates"] += 1
                update_actor = progress["updates"] % cfg.optim.policy_update_delay == 0
                out = update(sample, update_actor, train_actor)
                if average is not None and update_actor and train_actor:
                    average.step()
                T.update_priorities(buffer, sample, out.pop("td_error"))  # prioritized replay only
                losses.append(out)
            metrics.update(T.mean_losses(losses))  # the q, actor (and anchor) losses
        metrics["train/exploration_std"] = float(exploration[1].sigma * cfg.exploration.std)
        book.finish(batch, metrics)
    book.close(collector)

    # ---- final checkpoint, curves, evaluation against the baselines
    checkpoint()
    return T.finish_run(cfg, run_dir, ckpt_path, logger, device, progress, label=ALGO)


@hydra.main(version_base=None, config_path=".", config_name="config_image")
def main(cfg) -> None:
    T.run_or_exit(train, cfg)


if __name__ == "__main__":
    main()
