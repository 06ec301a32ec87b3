"""Why do episodes that start near a wall end with large errors? Per-start-type statistics.

    python benchmarks/wall_tail.py --policies random,greedy-local
    python benchmarks/wall_tail.py --policies checkpoint,random,greedy-local \\
        --checkpoint runs/td3_multimodal-.../checkpoints/last.pt

Runs every policy on the same episodes (the evaluation harness's, ``--seed``) and splits them by
the start: "wall" when the start lies within ``--margin`` of a wall (the ring start is clamped
into the area, so it often sits exactly on one), "inside" otherwise. For each group it prints the
final error (mean / median / p95), the share of steps spent on a wall, the share of steps in
which a clamp shortened the move (the heading pointed out of the area) and the mean distance
travelled per step, and the final distance from the start.

``--critic`` (TD3 checkpoints) also rolls the trained actor out on the training observation and
asks the trained critic how much its value changes with the heading, ``|dQ/da|`` at the actor's
action, on steps whose move was clamped by a wall and on free steps: a heading that points into
a wall moves the robot only along it, so the value is flat in part of the heading and the
deterministic policy gradient that should turn the actor away has little to work with.
"""

from __future__ import annotations

import argparse

import torch

from activeloc.evaluate import (
    CHECKPOINT_POLICIES,
    EvalConfig,
    load_policy,
    make_eval_env,
    run_episodes,
)


def wall_report(stats, area: float, step: float, margin: float) -> dict:
    """Per start group: errors and how the robot moved (see the module docstring)."""
    robot = stats.robot  # (N, T + 1, 2)
    final = stats.errors[:, -1].mean(-1)  # (N,)
    to_wall = torch.minimum(robot, area - robot).amin(-1)  # (N, T + 1) distance to nearest wall
    moves = (robot[:, 1:] - robot[:, :-1]).norm(dim=-1)  # (N, T)
    clamped = moves < step - 1e-4
    wall_start = to_wall[:, 0] <= margin
    out = {}
    for name, mask in (("wall", wall_start), ("inside", ~wall_start), ("all", wall_start | True)):
        if not mask.any():
            continue
        e = final[mask]
        out[name] = {
            "episodes": int(mask.sum()),
            "mean": e.mean().item(),
            "median": e.median().item(),
            "p95": e.quantile(0.95).item(),
            "on_wall": (to_wall[mask, 1:] <= 1e-4).float().mean().item(),
            "clamped_steps": clamped[mask].float().mean().item(),
            "step_length": moves[mask].mean().item(),
            "net_travel": (robot[mask, -1] - robot[mask, 0]).norm(dim=-1).mean().item(),
        }
    return out


def critic_report(path, cfg: EvalConfig) -> dict:
    """Mean |dQ/da| of the checkpoint's first critic on clamped and free steps of its actor."""
    from omegaconf import OmegaConf

    from activeloc import training as T
    from activeloc.checkpoint import load_checkpoint, load_loss_state
    from activeloc.models import ModelSpec, make_actor, make_critic

    state = load_checkpoint(path)
    spec = ModelSpec.from_dict(dict(state["model"]))
    actor = make_actor(spec)
    critic = make_critic(spec, actor=actor)
    actor.load_state_dict(state["actor"])
    loss, _ = T.td3.make_loss(OmegaConf.create(state["config"]), spec, actor, critic)
    load_loss_state(loss, state["loss"])
    from activeloc.transforms import make_env

    env = make_env(
        spec.obs,
        **spec.observation_kwargs(),
        num_targets=cfg.env.num_targets,
        grid_size=cfg.env.grid_size,
        batch_size=(cfg.episodes,),
        seed=cfg.seed,
    )
    with torch.no_grad():
        td = env.rollout(env.base_env.params.max_steps, actor, break_when_any_done=False)
    step = env.base_env.params.step_size
    moved = (td["next", "robot_position"] - td["robot_position"]).norm(dim=-1)
    clamped = moved < step - 1e-4
    obs = td.select(*spec.obs_keys).clone()
    action = td["action"].clone().requires_grad_(True)
    obs.set("action", action)
    with loss.qvalue_network_params[0].to_module(loss.qvalue_network):
        q = loss.qvalue_network(obs)["state_action_value"]
    (grad,) = torch.autograd.grad(q.sum(), action)
    g = grad.abs()[..., 0]
    return {
        "clamped": (g[clamped].mean().item(), int(clamped.sum())),
        "free": (g[~clamped].mean().item(), int((~clamped).sum())),
    }


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--policies", default="random,greedy-local")
    ap.add_argument("--checkpoint", default=None)
    ap.add_argument("--episodes", type=int, default=100)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--num-targets", type=int, default=2)
    ap.add_argument("--grid-size", type=int, default=64)
    ap.add_argument("--margin", type=float, default=0.5, help="wall start: within this of a wall")
    ap.add_argument("--threads", type=int, default=1)
    ap.add_argument("--critic", action="store_true", help="|dQ/da| of a TD3 checkpoint's critic")
    args = ap.parse_args(argv)
    torch.set_num_threads(args.threads)
    cfg = EvalConfig(
        env={"num_targets": args.num_targets, "grid_size": args.grid_size},
        episodes=args.episodes,
        seed=args.seed,
    )
    head = (
        f"{'policy':<14}{'start':<8}{'n':>4}{'mean':>7}{'median':>8}{'p95':>7}"
        f"{'on wall':>9}{'clamped':>9}{'step':>6}{'travel':>8}"
    )
    print(head)
    for name in args.policies.split(","):
        env = make_eval_env(cfg)
        ckpt = args.checkpoint if name in CHECKPOINT_POLICIES else None
        policy = load_policy(name, env, ckpt, seed=args.seed)
        p = env.params
        rep = wall_report(run_episodes(env, policy), p.area_size, p.step_size, args.margin)
        for group, r in rep.items():
            print(
                f"{name:<14}{group:<8}{r['episodes']:>4}{r['mean']:>7.3f}{r['median']:>8.3f}"
                f"{r['p95']:>7.3f}{r['on_wall']:>9.2f}{r['clamped_steps']:>9.2f}"
                f"{r['step_length']:>6.2f}{r['net_travel']:>8.2f}"
            )
    if args.critic:
        rep = critic_report(args.checkpoint, cfg)
        for group, (g, n) in rep.items():
            print(f"critic |dQ/da| on {group} steps ({n}): {g:.4f}")


if __name__ == "__main__":
    main()
