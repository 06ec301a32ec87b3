"""TD3 on the belief image: the paper's "TD3 image" policy.

    python recipes/td3_image.py                                   # CPU default, 8-10 minutes
    python recipes/td3_image.py env.num_targets=4 env.sensor=range collector.total_frames=50000
    python recipes/td3_image.py --config-name config_image_paper  # ResNet-34, 200 x 200 (GPU)
    python recipes/td3_image.py resume=runs/td3_image-.../checkpoints/last.pt
    python -m activeloc.evaluate --policy checkpoint \\
        --checkpoint runs/td3_image-.../checkpoints/last.pt

The actor sees the summed belief histogram as an S x S image through a small CNN, with the
multimodal vector beside its latent (``model.vector``). One encoder serves the actor and both
critics and is trained by the critic loss (DrQ-v2's scheme). The loop is TorchRL's TD3: collect
a batch with a noisy actor, store its transitions, run ``utd_ratio * frames`` updates of
``TD3Loss`` (a critic step each, an actor and ``SoftUpdate`` target step every
``policy_update_delay``), evaluate and checkpoint every N frames. ``td3_multimodal.py`` runs
this same loop on the paper's multimodal vector.

``init_from=<checkpoint>`` starts from another run's actor (e.g. a distilled one) and
``optim.bc_coef=0.8`` keeps it near that start (TD3+BC's term, :func:`activeloc.training.td3.
anchor_loss`); ``optim.actor_frozen_frames`` lets the critic warm up on it first.
"""

from __future__ import annotations

import hydra

from activeloc import checkpoint as C
from activeloc import training as T

RECIPE, OBS, ALGO = "td3_image", "image", "td3"


def make_update(cfg, loss, target_updater, optim, encoder=None, policy=None, anchor=None):
    """One TD3 update on a replay sample: TorchRL's TD3Loss, as its sota td3.py runs it.

    ``update(sample, update_actor, train_actor=True)`` returns the detached losses and the
    samples' ``|Q - target|`` (for prioritized replay). ``encoder``, ``policy``: the image
    networks' shared encoder and the loss's actor (:func:`activeloc.training.td3.make_networks`);
    ``anchor``: the frozen start of TD3+BC fine-tuning.
    """

    def update(sample, update_actor: bool, train_actor: bool = True):
        if encoder is not None:  # image: the shared encoder's features, "state"
            sample = encoder(sample)
        critic_loss, info = loss.value_loss(sample)
        optim["critic"].zero_grad(set_to_none=True)
        critic_loss.backward()
        optim["critic"].step()
        td_error = info["td_error"].detach().sqrt()  # (2, B) |Q - target| of each critic
        out = {"train/q_loss": critic_loss.detach(), "td_error": td_error}

        if update_actor and train_actor:
            sample = sample.detach()  # the actor loss trains the actor, never the encoder
            actor_loss, info = loss.actor_loss(sample)
            if anchor is not None:  # TD3+BC: stay near the init_from actor
                q = info["state_action_value_actor"][0]
                away = T.td3.anchor_loss(policy, anchor, sample, q)
                actor_loss = actor_loss + cfg.optim.bc_coef * away
                out["train/anchor_loss"] = away.detach()
            optim["actor"].zero_grad(set_to_none=True)
            actor_loss.backward()
            optim["actor"].step()
            out["train/actor_loss"] = actor_loss.detach()
        if update_actor:  # the targets move also while the actor waits (actor_frozen_frames)
            target_updater.step()
        return out

    return update


def train(cfg, recipe: str = RECIPE, obs: str = OBS) -> dict:
    # ---- config, run folder, logger
    cfg, resumed, device, run_dir, logger = T.start_run(cfg, recipe, obs, ALGO)

    # ---- env, networks, TD3 loss, exploration, optimizers
    spec = T.make_model_spec(cfg)
    env = T.make_train_env(cfg, spec, device)
    actor, encoder, policy, critic = T.td3.make_networks(spec, device)
    source = T.td3.warm_start(cfg, spec, actor) if resumed is None else None  # init_from
    if source is not None:
        frames = source["progress"].get("frames", 0)
        print(f"init_from: the actor of {cfg.init_from} ({source['algorithm']}, {frames} frames)")
    anchor = T.td3.make_anchor(cfg, actor, resumed)  # optim.bc_coef > 0: the frozen start
    loss, target_updater = T.td3.make_loss(cfg, spec, policy, critic)
    exploration = T.td3.make_exploration(cfg, spec, actor)
    optim = T.td3.make_optimizers(cfg, loss, encoder)
    progress = {"frames": 0, "updates": 0}
    if resumed is not None:
        progress = C.restore_training_state(resumed, loss, optim, env, exploration, actor=actor)

    # ---- collector, replay buffer, evaluation
    collector = None  # a resumed run that already reached total_frames only re-evaluates
    if progress["frames"] < cfg.collector.total_frames:
        collector = T.make_collector(cfg, env, exploration, progress["frames"])
    buffer = T.make_replay_buffer(cfg, device)
    evaluator = T.Evaluator(cfg, spec, actor, device, run_dir)
    ckpt_path = run_dir / "checkpoints" / "last.pt"

    def checkpoint(name="last.pt"):
        state = C.training_state(
            cfg,
            spec,
            actor,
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

    update = make_update(cfg, loss, target_updater, optim, encoder, policy, anchor)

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
            for sample in T.replay_samples(buffer, num_updates):
                progress["updates"] += 1
                update_actor = progress["updates"] % cfg.optim.policy_update_delay == 0
                out = update(sample, update_actor, train_actor)
                T.update_priorities(buffer, sample, out.pop("td_error"))  # prioritized only
                losses.append(out)
            metrics.update(T.mean_losses(losses))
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
