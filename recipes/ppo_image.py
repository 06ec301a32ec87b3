"""PPO on the belief image: the TD3 image recipe's env, networks and logging with ClipPPOLoss.

    python recipes/ppo_image.py                                   # CPU default
    python recipes/ppo_image.py env.sensor=range collector.kind=multi_sync
    python recipes/ppo_image.py collector.kind=ray collector.num_workers=2
    python recipes/ppo_image.py resume=runs/ppo_image-.../checkpoints/last.pt
    python -m activeloc.evaluate --policy checkpoint --num-targets 2 --grid-size 64 \\
        --checkpoint runs/ppo_image-.../checkpoints/last.pt

On-policy, so there is no replay buffer: each collected batch (``frames_per_batch`` frames from
the current actor) gets advantages from TorchRL's ``GAE`` with the value net, and is then split
into ``minibatch_size`` minibatches in a fresh random order for ``ppo_epochs`` epochs of
``ClipPPOLoss`` (clipped surrogate, value loss, entropy bonus); then it is thrown away. The actor
is the SAC actor's TanhNormal heading on the same image encoder, writing its log-probability;
the value net has its own encoder.

The checkpoint's ``actor`` is the PPO actor's deterministic policy ``k pi tanh(loc)``
(:func:`~activeloc.models.export_deterministic_actor`), so ``activeloc.evaluate --policy
checkpoint`` and ``load_actor`` read it like any other; ``loss`` holds the stochastic actor and
the value net, ``optim`` their two Adam states.
"""

from __future__ import annotations

import hydra
import torch

from activeloc import checkpoint as C
from activeloc import training as T
from activeloc.models import export_deterministic_actor, make_ppo_actor, make_value

RECIPE, OBS, ALGO = "ppo_image", "image", "ppo"


def train(cfg) -> dict:
    # ---- config, run folder, logger
    cfg, resumed, device, run_dir, logger = T.start_run(cfg, RECIPE, OBS, ALGO)

    # ---- env, networks, PPO loss and GAE, optimizers
    spec = T.make_model_spec(cfg)
    env = T.make_train_env(cfg, spec, device)
    actor = make_ppo_actor(spec, device)
    value = make_value(spec, device)
    loss, gae = T.ppo.make_loss(cfg, actor, value)
    optim = T.ppo.make_optimizers(cfg, loss)
    progress = {"frames": 0, "updates": 0}
    if resumed is not None:
        progress = C.restore_training_state(resumed, loss, optim, env)

    # ---- collector (the live actor samples headings), evaluation
    collector = None  # a resumed run that already reached total_frames only re-evaluates
    if progress["frames"] < cfg.collector.total_frames:
        collector = T.make_collector(cfg, env, actor, progress["frames"])
    evaluator = T.Evaluator(cfg, spec, actor, device, run_dir)  # deterministic outside collection
    ckpt_path = run_dir / "checkpoints" / "last.pt"
    log_prob_key = loss.tensor_keys.sample_log_prob  # "action_log_prob", written by the actor

    def checkpoint(name="last.pt"):
        deployed = export_deterministic_actor(spec, actor)
        state = C.training_state(
            cfg, spec, deployed, loss, optim, env, progress, logger, algorithm=ALGO
        )
        C.save_checkpoint(state, ckpt_path.with_name(name))

    # ---- the PPO update on one minibatch: clipped objective + entropy bonus and value loss.
    # The actor and the value net share no parameter, so one backward serves both; each
    # network's gradient is clipped on its own (the value loss, on returns of tens, would
    # otherwise dominate a joint norm and shrink the actor's step).
    def update(minibatch) -> dict:
        out = loss(minibatch)
        total = out["loss_objective"] + out["loss_critic"]
        if "loss_entropy" in out.keys():
            total = total + out["loss_entropy"]
        for opt in optim.values():
            opt.zero_grad(set_to_none=True)
        total.backward()
        for opt in optim.values():
            if cfg.optim.max_grad_norm is not None:
                params = [p for group in opt.param_groups for p in group["params"]]
                torch.nn.utils.clip_grad_norm_(params, cfg.optim.max_grad_norm)
            opt.step()
        return {f"train/{name}": out[key].detach() for name, key in T.ppo.METRICS if key in out}

    # ---- the loop
    show = {
        "train/episode_reward": "reward",
        "train/entropy": "entropy",
        "eval/final_error_mean": "eval",
    }
    book = T.Bookkeeper(cfg, progress, logger, evaluator, checkpoint, show)
    for batch in collector or ():
        book.start(batch)
        # Advantages along time: (num_envs, T) batches, or (workers, num_envs, T) -> (N, T).
        data = T.to_rollout(batch, spec.obs_keys, [log_prob_key]).to(device)  # no log_belief
        data = data.reshape(-1, data.shape[-1])
        data["next", "reward"] = data["next", "reward"] * cfg.optim.reward_scale  # value scale
        with torch.no_grad():
            data = gae(data)
        data = data.reshape(-1)
        losses = []
        for _ in range(cfg.optim.ppo_epochs):
            for minibatch in T.ppo.minibatches(data, cfg.optim.minibatch_size):
                progress["updates"] += 1
                losses.append(update(minibatch))
        metrics = T.mean_losses(losses)
        book.finish(batch, metrics)
    book.close(collector)

    # ---- final checkpoint, curves, evaluation against the baselines
    checkpoint()
    return T.finish_run(cfg, run_dir, ckpt_path, logger, device, progress, label=ALGO)


@hydra.main(version_base=None, config_path=".", config_name="config_ppo_image")
def main(cfg) -> None:
    T.run_or_exit(train, cfg)


if __name__ == "__main__":
    main()
