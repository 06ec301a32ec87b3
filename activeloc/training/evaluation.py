"""Evaluation during and after training, with the same harness as ``python -m
activeloc.evaluate``: the periodic :class:`Evaluator` of the live actor, the
:func:`final_evaluation` of the saved checkpoint against the baselines, and the training-curve
figure.
"""

from __future__ import annotations

import json
from pathlib import Path

import torch
from omegaconf import DictConfig

from activeloc.models import ModelSpec
from activeloc.training.config import env_kwargs

__all__ = ["eval_config", "Evaluator", "final_evaluation", "plot_history"]

TRAIN_EVAL_SEED_OFFSET = 10_000  # periodic evaluation episodes differ from the final ones


def eval_config(
    cfg: DictConfig, episodes: int, seed: int, device, policy="random", checkpoint=None
):
    """The harness's :class:`~activeloc.evaluate.EvalConfig` for a recipe config's env."""
    from activeloc.evaluate import EvalConfig

    kw = env_kwargs(cfg)
    kw.pop("reward", None)  # the harness scores final errors, whatever the training reward
    belief_kernel = kw.pop("belief_kernel", "auto")
    return EvalConfig(
        policy=policy,
        checkpoint=checkpoint,
        env=kw,  # EnvParams keywords, validated by EvalConfig
        episodes=episodes,
        seed=seed,
        device=str(device),
        belief_kernel=belief_kernel,
    )


class Evaluator:
    """Periodic evaluation of the live actor with the evaluation harness (fixed episodes)."""

    def __init__(self, cfg: DictConfig, spec: ModelSpec, actor, device, run_dir: Path):
        from activeloc.checkpoint import DeployedActor
        from activeloc.evaluate import make_eval_env

        seed = cfg.eval.seed + TRAIN_EVAL_SEED_OFFSET
        self.env = make_eval_env(eval_config(cfg, cfg.eval.episodes, seed, device))
        one = eval_config(cfg, 1, seed, device)
        self.figure_env = make_eval_env(one)  # one episode kept whole, for the figure
        self.seed = seed
        self.actor = actor
        self.policy = DeployedActor(spec, actor)
        self.run_dir = run_dir
        self.figures = cfg.logger.episode_figures
        self.random_error = None

    def _run(self, policy) -> dict:
        from activeloc.evaluate import run_episodes, summarize

        self.env.set_seed(self.seed)
        return summarize(run_episodes(self.env, policy))

    @torch.no_grad()
    def __call__(self, frames: int, logger=None) -> dict:
        from activeloc.planners import make_planner

        if self.random_error is None:
            self.random_error = self._run(make_planner("random", self.env, seed=self.seed))[
                "final_error_mean"
            ]
        was_training = self.actor.training
        self.actor.eval()
        res = self._run(self.policy)
        out = {
            "eval/final_error_mean": res["final_error_mean"],
            "eval/final_error_median": res["final_error_median"],
            "eval/random_final_error_mean": self.random_error,
        }
        if self.figures:
            path = self.episode_figure(frames)
            if logger is not None and path is not None:
                logger.log_image("eval/episode", path, frames)
        self.actor.train(was_training)
        return out

    def episode_figure(self, frames: int) -> Path | None:
        """First, middle and last step of one evaluation episode (paper Fig. 2 style) as PNG."""
        try:
            from activeloc.render import save_episode_figure
        except ImportError:
            return None
        env = self.figure_env
        env.set_seed(self.seed)
        td = env.rollout(env.params.max_steps, self.policy, break_when_any_done=False)
        path = self.run_dir / "plots" / f"eval_episode_{frames:09d}.png"
        save_episode_figure(td[0], path, area_size=env.params.area_size)
        return path


def final_evaluation(
    cfg: DictConfig, checkpoint: Path, device, run_dir: Path, label: str = "td3"
) -> dict:
    """The harness on ``eval.final_episodes`` episodes for the checkpoint and each baseline.

    Identical to ``python -m activeloc.evaluate --policy checkpoint --checkpoint ... --seed
    eval.seed`` with the training env's settings; writes ``results.json`` and ``results.md``,
    where the checkpoint's row is named ``label`` (the recipe's algorithm).
    """
    from activeloc.evaluate import evaluate

    results = {}
    for name in [label, *cfg.eval.baselines]:
        mine = name == label
        ecfg = eval_config(
            cfg,
            cfg.eval.final_episodes,
            cfg.eval.seed,
            device,
            policy="checkpoint" if mine else name,
            checkpoint=str(checkpoint) if mine else None,
        )
        res = evaluate(ecfg)
        res.pop("config", None)
        results[name] = {k: v for k, v in res.items() if not k.endswith("_curve")} | {
            "error_curve": res["error_curve"]
        }
    (run_dir / "results.json").write_text(json.dumps(results, indent=1))
    lines = ["| policy | mean | std | median | p95 | decision ms / step |", "|---" * 6 + "|"]
    for name, r in results.items():
        lines.append(
            f"| {name} | {r['final_error_mean']:.3f} | {r['final_error_std']:.3f} | "
            f"{r['final_error_median']:.3f} | {r['final_error_p95']:.3f} | "
            f"{r['decision_ms_per_step']:.2f} |"
        )
    (run_dir / "results.md").write_text("\n".join(lines) + "\n")
    return results


def plot_history(history: dict, path: Path) -> None:
    """Training curves (episode reward, eval error vs random, losses, frames/s) as one PNG."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    panels = [
        ("episode reward", ["train/episode_reward"]),
        ("eval final error", ["eval/final_error_mean", "eval/random_final_error_mean"]),
        ("losses", ["train/q_loss", "train/actor_loss", "train/value_loss"]),
        ("frames / s", ["train/fps"]),
    ]
    fig = Figure(figsize=(12, 3.2))
    FigureCanvasAgg(fig)
    for ax, (title, names) in zip(fig.subplots(1, len(panels)), panels, strict=True):
        for name in names:
            pts = history.get(name)
            if pts:
                ax.plot([p[0] for p in pts], [p[1] for p in pts], label=name.split("/")[-1])
        ax.set_title(title, fontsize=9)
        ax.set_xlabel("frames", fontsize=8)
        ax.tick_params(labelsize=7)
        if any(history.get(n) for n in names):
            ax.legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
