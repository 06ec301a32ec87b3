"""Evaluation harness: batched episodes -> error tables, curves and plots.

    python -m activeloc.evaluate --policy greedy-local --sensor bearing --num-targets 4 \\
        --episodes 100 --seed 0 --json
    python -m activeloc.evaluate --compare random,offline-fisher,greedy-local \\
        --sensor bearing,range --num-targets 2,4,8 --episodes 100 --markdown table.md

All episodes of one setting run as one batch of envs. Only small per-step quantities (errors,
robot and target positions) are kept, never the beliefs, so 100 episodes at 200 x 200 cost one
belief tensor of memory, not one per step.
"""

from __future__ import annotations

import argparse
import inspect
import json
import math
import sys
import time
from dataclasses import asdict, dataclass, field

import torch
from torchrl.envs.utils import step_mdp

from activeloc.env import AUTHORS_CONVENTIONS, ActiveLocalizationEnv

__all__ = [
    "EpisodeStats",
    "run_episodes",
    "summarize",
    "evaluate",
    "load_policy",
    "compare",
    "plot_curves",
    "main",
]

THRESHOLD = 0.5  # "time to localize": first step whose mean error falls below this


@dataclass
class EpisodeStats:
    """Raw per-step records of a batch of episodes (T = max_steps, N = episodes)."""

    errors: torch.Tensor  # (N, T + 1, m): localization error, step 0 = after the reset measurement
    robot: torch.Tensor  # (N, T + 1, 2): robot positions
    targets: torch.Tensor  # (N, T + 1, m, 2): true target positions
    decision_s: float  # total wall time spent inside the policy
    steps: int  # batched policy calls
    noise_std: float
    sensor: str
    measured_at_reset: bool = True


# The policy names that load a trained actor from --checkpoint ("td3": the name before SAC, PPO
# and distilled actors shared the checkpoint format).
CHECKPOINT_POLICIES = ("checkpoint", "td3")


def load_policy(name: str, env: ActiveLocalizationEnv, checkpoint: str | None = None, seed=0):
    """A policy (``td -> td`` writing ``"action"``) from its name.

    Planner names come from :func:`activeloc.planners.make_planner`; ``checkpoint`` (alias
    ``td3``, its older name) loads the trained actor of any recipe's ``checkpoint`` file.
    """
    if name in CHECKPOINT_POLICIES:
        if checkpoint is None:
            raise ValueError(f"--policy {name} needs --checkpoint PATH (a recipe's checkpoint)")
        from activeloc.checkpoint import load_actor

        return load_actor(checkpoint, env)
    if checkpoint is not None:
        raise ValueError(
            f"--checkpoint is only used with --policy checkpoint (or td3), not with {name!r}"
        )
    from activeloc.planners import PLANNERS, make_planner

    if name not in PLANNERS:
        choices = sorted(PLANNERS) + list(CHECKPOINT_POLICIES)
        raise ValueError(f"unknown policy {name!r}; choose one of {choices}")
    # Only stochastic planners take a seed; the others are deterministic given the env's draws.
    takes_seed = "seed" in inspect.signature(PLANNERS[name]).parameters
    return make_planner(name, env, **({"seed": seed} if takes_seed else {}))


def _sync(device: torch.device):
    if device.type == "cuda":
        torch.cuda.synchronize(device)


@torch.no_grad()
def run_episodes(env: ActiveLocalizationEnv, policy) -> EpisodeStats:
    """Run one episode per env of the batch for ``max_steps`` steps with ``policy``."""
    if len(env.batch_size) != 1:
        raise ValueError(f"run_episodes needs a 1-D env batch, got {tuple(env.batch_size)}")
    T = env.params.max_steps
    td = env.reset()
    errors, robot, targets = (
        [td["localization_error"]],
        [td["robot_position"]],
        [td["target_position"]],
    )
    decision = 0.0
    for _ in range(T):
        _sync(env.device)
        start = time.perf_counter()
        td = policy(td)
        _sync(env.device)
        decision += time.perf_counter() - start
        td = env.step(td)
        nxt = td["next"]
        errors.append(nxt["localization_error"])
        robot.append(nxt["robot_position"])
        targets.append(nxt["target_position"])
        td = step_mdp(td, keep_other=True)
    return EpisodeStats(
        errors=torch.stack(errors, 1).cpu(),
        robot=torch.stack(robot, 1).cpu(),
        targets=torch.stack(targets, 1).cpu(),
        decision_s=decision,
        steps=T,
        noise_std=env.params.sigma,
        sensor=env.params.sensor,
        measured_at_reset=env.params.measure_at_reset,
    )


def _first_below(curve: torch.Tensor, threshold: float) -> int | None:
    below = (curve < threshold).nonzero()
    return int(below[0]) if below.numel() else None


def summarize(stats: EpisodeStats) -> dict:
    """Table figures of a batch of episodes (all errors in area units)."""
    from activeloc.fisher import crlb_along_path
    from activeloc.sensors import make_sensor

    per_episode = stats.errors.mean(-1)  # (N, T + 1): mean over targets
    final = per_episode[:, -1]
    n = final.numel()
    curve = per_episode.mean(0)
    curve_std = per_episode.std(0) if n > 1 else torch.zeros_like(curve)
    # The bound along the executed path, w.r.t. the true targets (at each step, if they move; the
    # process noise between measurements is ignored, so for moving targets it is optimistic).
    mask = torch.ones(stats.robot.shape[:-1], dtype=torch.bool)
    mask[:, 0] = stats.measured_at_reset
    crlb = crlb_along_path(
        make_sensor(stats.sensor), stats.robot, stats.targets, stats.noise_std, mask=mask
    )  # (N, T + 1, m)
    batch = stats.errors.shape[0]
    first_each = [_first_below(per_episode[i], THRESHOLD) for i in range(batch)]
    reached = [s for s in first_each if s is not None]
    return {
        "episodes": n,
        "final_error_mean": float(final.mean()),
        "final_error_std": float(final.std()) if n > 1 else 0.0,
        "final_error_stderr": float(final.std() / math.sqrt(n)) if n > 1 else 0.0,
        "final_error_median": float(final.median()),
        "final_error_p95": float(torch.quantile(final, 0.95)),
        "first_step_below_0.5": _first_below(curve, THRESHOLD),
        "fraction_reaching_0.5": len(reached) / n,
        "median_step_to_0.5": (float(torch.tensor(reached).float().median()) if reached else None),
        "decision_ms_per_step": 1e3 * stats.decision_s / stats.steps,
        "decision_ms_per_env_step": 1e3 * stats.decision_s / (stats.steps * n),
        "error_curve": [round(float(x), 5) for x in curve],
        "error_curve_std": [round(float(x), 5) for x in curve_std],
        "crlb_curve": [round(float(x), 5) for x in crlb.mean(-1).mean(0)],
    }


@dataclass
class EvalConfig:
    policy: str = "random"
    checkpoint: str | None = None
    sensor: str = "bearing"
    num_targets: int = 4
    target_motion: str = "static"
    episodes: int = 100
    seed: int = 0
    grid_size: int = 200
    max_steps: int = 50
    conventions: str = "ours"
    predict: bool = False
    device: str = "cpu"
    compile: bool = False
    env_kwargs: dict = field(default_factory=dict)


def make_eval_env(cfg: EvalConfig) -> ActiveLocalizationEnv:
    if cfg.episodes < 1:
        raise ValueError(f"episodes must be >= 1, got {cfg.episodes}")
    if cfg.conventions not in ("ours", "authors"):
        raise ValueError(f"conventions must be 'ours' or 'authors', got {cfg.conventions!r}")
    kwargs = dict(cfg.env_kwargs)
    if cfg.conventions == "authors":
        kwargs.update(AUTHORS_CONVENTIONS)
    return ActiveLocalizationEnv(
        num_targets=cfg.num_targets,
        sensor=cfg.sensor,
        target_motion=cfg.target_motion,
        grid_size=cfg.grid_size,
        max_steps=cfg.max_steps,
        predict=cfg.predict,
        batch_size=(cfg.episodes,),
        device=cfg.device,
        seed=cfg.seed,
        compile=cfg.compile,
        **kwargs,
    )


def evaluate(cfg: EvalConfig) -> dict:
    """Run ``cfg.episodes`` batched episodes of one policy and return the summary dict."""
    env = make_eval_env(cfg)
    torch.manual_seed(cfg.seed)
    policy = load_policy(cfg.policy, env, cfg.checkpoint, seed=cfg.seed)
    result = summarize(run_episodes(env, policy))
    result["config"] = {k: v for k, v in asdict(cfg).items() if k != "env_kwargs"}
    return result


def compare(
    policies, sensors, num_targets, base: EvalConfig, progress=None
) -> tuple[list[dict], str]:
    """The paper's Table I / II layout: one row per (sensor, policy), one column per m."""
    rows, results = [], []
    for sensor in sensors:
        for name in policies:
            row = {"sensor": sensor, "policy": name}
            for m in num_targets:
                cfg = EvalConfig(**{**asdict(base), "policy": name, "sensor": sensor})
                cfg.num_targets = m
                res = evaluate(cfg)
                results.append(res)
                row[m] = res
                if progress:
                    progress(
                        f"{sensor} {name} m={m}: {res['final_error_mean']:.3f} / "
                        f"{res['final_error_std']:.3f} (se {res['final_error_stderr']:.3f}, "
                        f"{res['decision_ms_per_env_step']:.2f} ms / env-step)"
                    )
            rows.append(row)
    head = "| sensor | policy | " + " | ".join(f"m={m}" for m in num_targets) + " |"
    lines = [head, "|" + "---|" * (2 + len(num_targets))]
    for row in rows:
        cells = [
            f"{row[m]['final_error_mean']:.3f} / {row[m]['final_error_std']:.3f} "
            f"(se {row[m]['final_error_stderr']:.3f})"
            for m in num_targets
        ]
        lines.append(f"| {row['sensor']} | {row['policy']} | " + " | ".join(cells) + " |")
    return results, "\n".join(lines) + "\n"


def plot_curves(results: list[dict], path: str, title: str = "") -> None:
    """Error-vs-step curves with 1-sigma bands and the Cramer-Rao bound (paper Fig. 3)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(6, 4))
    for res in results:
        mean = torch.tensor(res["error_curve"])
        std = torch.tensor(res["error_curve_std"])
        steps = torch.arange(mean.numel())
        (line,) = ax.plot(steps, mean, label=res["config"]["policy"])
        ax.fill_between(
            steps, (mean - std).clamp_min(0), mean + std, alpha=0.2, color=line.get_color()
        )
        ax.plot(steps, res["crlb_curve"], ls="--", color=line.get_color(), lw=1)
    ax.set_xlabel("step")
    ax.set_ylabel("mean localization error")
    ax.set_yscale("log")
    ax.set_title(title or "localization error (dashed: Cramer-Rao bound along the path)")
    ax.legend()
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def _table(res: dict) -> str:
    keys = [
        ("final error mean", "final_error_mean"),
        ("final error std", "final_error_std"),
        ("standard error", "final_error_stderr"),
        ("median", "final_error_median"),
        ("95th percentile", "final_error_p95"),
        (f"first step mean < {THRESHOLD}", "first_step_below_0.5"),
        (f"episodes reaching {THRESHOLD}", "fraction_reaching_0.5"),
        ("decision ms / step (batch)", "decision_ms_per_step"),
        ("decision ms / env-step", "decision_ms_per_env_step"),
        ("CRLB at the end", None),
    ]
    out = []
    for label, key in keys:
        v = res["crlb_curve"][-1] if key is None else res[key]
        out.append(f"{label:>30}: {v:.4f}" if isinstance(v, float) else f"{label:>30}: {v}")
    return "\n".join(out)


def _csv(text, cast):
    return [cast(x) for x in text.split(",") if x]


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(
        prog="python -m activeloc.evaluate",
        description="Evaluate a policy (planner or trained TD3 actor) over batched episodes.",
    )
    ap.add_argument(
        "--policy",
        default="random",
        help="planner name, or 'checkpoint' (alias 'td3') with --checkpoint",
    )
    ap.add_argument(
        "--checkpoint", default=None, help="a recipe's checkpoint, for --policy checkpoint"
    )
    ap.add_argument("--compare", default=None, help="comma-separated policies: Table I/II layout")
    ap.add_argument("--sensor", default="bearing", help="bearing | range (comma list w/ --compare)")
    ap.add_argument("--num-targets", default="4", help="m (comma list with --compare)")
    ap.add_argument("--target-motion", default="static", choices=("static", "brownian"))
    ap.add_argument("--predict", action="store_true", help="Bayes prediction step (moving targets)")
    ap.add_argument("--episodes", type=int, default=100)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--grid-size", type=int, default=200)
    ap.add_argument("--max-steps", type=int, default=50)
    ap.add_argument(
        "--conventions",
        default="ours",
        choices=("ours", "authors"),
        help="'authors': corner estimate, no reset measurement, no clamp",
    )
    ap.add_argument("--device", default="cuda" if torch.cuda.is_available() else "cpu")
    ap.add_argument(
        "--compile",
        action="store_true",
        help="torch.compile the env's belief kernels: faster steps at G = 200 after a compile of"
        " 10-60 s; same results within float rounding",
    )
    ap.add_argument(
        "--threads",
        type=int,
        default=None,
        help="torch CPU threads (default: torch's); 1 gives steadier decision times on a busy CPU",
    )
    ap.add_argument("--json", action="store_true", help="print one JSON object")
    ap.add_argument("--plot", default=None, help="save error-vs-step curves to this file")
    ap.add_argument("--markdown", default=None, help="with --compare: write the table here")
    args = ap.parse_args(argv)
    if args.threads is not None:
        if args.threads < 1:
            print(f"error: --threads must be >= 1, got {args.threads}", file=sys.stderr)
            return 2
        torch.set_num_threads(args.threads)

    base = EvalConfig(
        policy=args.policy,
        checkpoint=args.checkpoint,
        target_motion=args.target_motion,
        episodes=args.episodes,
        seed=args.seed,
        grid_size=args.grid_size,
        max_steps=args.max_steps,
        conventions=args.conventions,
        predict=args.predict,
        device=args.device,
        compile=args.compile,
    )
    try:
        sensors = _csv(args.sensor, str)
        ms = _csv(args.num_targets, int)
        if args.compare:
            policies = _csv(args.compare, str)
            log = (lambda s: print(s, file=sys.stderr)) if not args.json else None
            results, table = compare(policies, sensors, ms, base, progress=log)
            if args.markdown:
                with open(args.markdown, "w") as f:
                    f.write(table)
            if args.plot:
                plot_curves(results, args.plot)
            print(json.dumps(results) if args.json else table)
            return 0
        if len(sensors) != 1 or len(ms) != 1:
            raise ValueError("lists of --sensor / --num-targets need --compare")
        base.sensor, base.num_targets = sensors[0], ms[0]
        res = evaluate(base)
    except (ValueError, FileNotFoundError) as err:
        print(f"error: {err}", file=sys.stderr)
        return 2
    if args.plot:
        plot_curves([res], args.plot)
    if args.json:
        print(json.dumps(res))
    else:
        c = res["config"]
        print(
            f"{c['policy']} | {c['sensor']} m={c['num_targets']} {c['target_motion']} | "
            f"{c['episodes']} episodes, G={c['grid_size']}, seed {c['seed']}"
        )
        print(_table(res))
    return 0


if __name__ == "__main__":
    sys.exit(main())
