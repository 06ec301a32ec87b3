"""Evaluation harness: batched episodes -> error tables, curves and plots.

    python -m activeloc.evaluate --policy greedy-local --sensor bearing --num-targets 4 \\
        --episodes 100 --seed 0 --json
    python -m activeloc.evaluate --compare random,offline-fisher,greedy-local \\
        --sensor bearing,range --num-targets 2,4,8 --episodes 100 --markdown table.md
    python -m activeloc.evaluate --policy offline-fisher --target-motion brownian \\
        --target-motion-variance 0.01 --env noise_std=0.3 --json

All episodes of one setting run as one batch of envs. Only small per-step quantities (errors,
estimates, robot and target positions) are kept, never the beliefs, so 100 episodes at
200 x 200 cost one belief tensor of memory, not one per step.
"""

from __future__ import annotations

import argparse
import inspect
import json
import math
import sys
import time
from dataclasses import asdict, dataclass, field, fields, replace

import torch
from torchrl.envs.utils import step_mdp

from activeloc.belief import BELIEF_KERNELS
from activeloc.env import (
    AUTHORS_CONVENTIONS,
    AUTHORS_MOVING_CONVENTIONS,
    ActiveLocalizationEnv,
    EnvParams,
)
from activeloc.world import FORESTS

__all__ = [
    "EpisodeStats",
    "EvalConfig",
    "make_eval_env",
    "eval_params",
    "parse_env_options",
    "run_episodes",
    "summarize",
    "evaluate",
    "load_policy",
    "reference_planner",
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
    estimates: torch.Tensor | None = None  # (N, T + 1, m, 2): the estimates the errors came from
    error_reference: str = "current"  # what ``errors`` were measured against (EnvParams field)
    # (N, T + 1, m): which targets were detected at each step, in worlds with limited sensing
    detected: torch.Tensor | None = None


# The policy names that load a trained actor from --checkpoint ("td3": the name before SAC, PPO
# and distilled actors shared the checkpoint format).
CHECKPOINT_POLICIES = ("checkpoint", "td3")


def reference_planner(config: dict) -> str:
    """The planner a learned policy is held against in a cell (an evaluation's ``config``): the
    best practical one measured here, Lookahead on moving bearing targets, else Greedy-Local."""
    moving = config["target_motion"] != "static"
    return "lookahead" if moving and config["sensor"] == "bearing" else "greedy-local"


def load_policy(name: str, env: ActiveLocalizationEnv, checkpoint: str | None = None, seed=0):
    """A policy (``td -> td`` writing ``"action"``) from its name.

    Planner names come from :func:`activeloc.planners.make_planner`; ``checkpoint`` (alias
    ``td3``, its older name) loads the trained actor of any recipe's ``checkpoint`` file, or of
    ``"pretrained:<name>"``, an actor shipped with the package (:mod:`activeloc.pretrained`).
    """
    if name in CHECKPOINT_POLICIES:
        if checkpoint is None:
            raise ValueError(
                f"--policy {name} needs --checkpoint PATH (a recipe's checkpoint) or"
                " pretrained:NAME (see --list-pretrained)"
            )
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
    errors, robot, targets, estimates = (
        [td["localization_error"]],
        [td["robot_position"]],
        [td["target_position"]],
        [td["target_estimate"]],
    )
    detected = [td["detected"]] if "detected" in td.keys() else None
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
        estimates.append(nxt["target_estimate"])
        if detected is not None:
            detected.append(nxt["detected"])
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
        estimates=torch.stack(estimates, 1).cpu(),
        error_reference=env.params.error_reference,
        detected=torch.stack(detected, 1).cpu() if detected is not None else None,
    )


def _first_below(curve: torch.Tensor, threshold: float) -> int | None:
    below = (curve < threshold).nonzero()
    return int(below[0]) if below.numel() else None


def _final_figures(errors: torch.Tensor) -> dict:
    """Mean, std, standard error and median of the final per-episode error, and the mean curve."""
    per_episode = errors.mean(-1)
    final, n = per_episode[:, -1], per_episode.shape[0]
    return {
        "final_error_mean": float(final.mean()),
        "final_error_std": float(final.std()) if n > 1 else 0.0,
        "final_error_stderr": float(final.std() / math.sqrt(n)) if n > 1 else 0.0,
        "final_error_median": float(final.median()),
        "error_curve": [round(float(x), 5) for x in per_episode.mean(0)],
    }


def summarize(stats: EpisodeStats) -> dict:
    """Table figures of a batch of episodes (all errors in area units).

    The headline figures use the env's own errors (``error_reference``); with the estimates
    recorded, ``final_error_by_reference`` adds both readings of a moving-target episode, the
    error against the current positions and against those at reset, from the same run.
    """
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
    if stats.detected is not None:  # only the detections were measurements
        mask = mask.unsqueeze(-1) & stats.detected
    crlb = crlb_along_path(
        make_sensor(stats.sensor), stats.robot, stats.targets, stats.noise_std, mask=mask
    )  # (N, T + 1, m)
    batch = stats.errors.shape[0]
    first_each = [_first_below(per_episode[i], THRESHOLD) for i in range(batch)]
    reached = [s for s in first_each if s is not None]
    out = {
        "episodes": n,
        "error_reference": stats.error_reference,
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
        # Per episode, in episode order: two policies run with the same --seed meet the same
        # targets (start, motion) and noise draws, so their errors can be compared pairwise.
        "final_errors": [round(float(x), 5) for x in final],
    }
    if stats.estimates is not None:
        refs = {"current": stats.targets, "initial": stats.targets[:, :1]}
        out["final_error_by_reference"] = {
            name: _final_figures((stats.estimates - ref).norm(dim=-1)) for name, ref in refs.items()
        }
    return out


CONVENTIONS = ("ours", "authors")


@dataclass
class EvalConfig:
    """One evaluation setting: the problem (an :class:`~activeloc.env.EnvParams`) and the run.

    ``env`` may be given as a dict of EnvParams keywords; it is validated here, once.
    ``conventions="authors"`` replaces the fields of ``AUTHORS_CONVENTIONS`` (and, for moving
    targets, of ``AUTHORS_MOVING_CONVENTIONS``) when the env is built: see :func:`eval_params`.
    ``belief_kernel`` is the env's (``"auto"``, ``"cpp"``, ``"torch"`` or ``"compile"``: how
    the belief step runs, with the same results within float rounding).

    Example::

        EvalConfig(policy="offline-fisher", episodes=20, env=EnvParams(num_targets=2, grid_size=64))
    """

    policy: str = "random"
    checkpoint: str | None = None
    env: EnvParams = field(default_factory=EnvParams)
    episodes: int = 100
    seed: int = 0
    conventions: str = "ours"
    device: str = "cpu"
    belief_kernel: str = "auto"

    def __post_init__(self):
        if isinstance(self.env, dict):
            unknown = set(self.env) - {f.name for f in fields(EnvParams)}
            if unknown:
                raise ValueError(
                    f"env: unknown EnvParams field(s) {sorted(unknown)}; "
                    f"allowed: {[f.name for f in fields(EnvParams)]}"
                )
            self.env = EnvParams(**self.env)
        if not isinstance(self.env, EnvParams):
            raise TypeError(f"env must be an EnvParams or a dict of its fields, got {self.env!r}")
        if isinstance(self.episodes, bool) or not isinstance(self.episodes, int):
            raise ValueError(f"episodes must be an integer >= 1, got {self.episodes!r}")
        if self.episodes < 1:
            raise ValueError(f"episodes must be >= 1, got {self.episodes}")
        if self.conventions not in CONVENTIONS:
            raise ValueError(f"conventions must be 'ours' or 'authors', got {self.conventions!r}")
        if self.belief_kernel not in BELIEF_KERNELS:
            raise ValueError(
                f"belief_kernel must be one of {list(BELIEF_KERNELS)}, got {self.belief_kernel!r}"
            )


def eval_params(cfg: EvalConfig) -> EnvParams:
    """The env's parameters after the conventions: ``cfg.env`` itself under ``"ours"``.

    ``"authors"`` sets the authors' estimator, reset and clamp conventions and, with moving
    targets, their per-step std 0.1 and the error against the positions at reset. These win over
    the same fields of ``cfg.env`` (the CLI refuses ``--env`` values for them with ``authors``).
    """
    if cfg.conventions == "ours":
        return cfg.env
    over = dict(AUTHORS_CONVENTIONS)
    if cfg.env.target_motion != "static":
        over.update(AUTHORS_MOVING_CONVENTIONS)
    return replace(cfg.env, **over)


def make_eval_env(cfg: EvalConfig) -> ActiveLocalizationEnv:
    """A batch of ``cfg.episodes`` envs with the parameters of :func:`eval_params`."""
    return ActiveLocalizationEnv(
        **asdict(eval_params(cfg)),
        batch_size=(cfg.episodes,),
        device=cfg.device,
        seed=cfg.seed,
        belief_kernel=cfg.belief_kernel,
    )


def evaluate(cfg: EvalConfig) -> dict:
    """Run ``cfg.episodes`` batched episodes of one policy and return the summary dict.

    ``result["config"]`` holds the run's settings and every field of the env's parameters as
    used (after the conventions), with ``belief_kernel`` the kernel that ran (``"auto"``
    resolved: the C++ and torch steps agree within float rounding, so a near-tie between two
    cells may break differently and a rerun reproduces the numbers bit for bit only with the
    same kernel).
    """
    env = make_eval_env(cfg)
    torch.manual_seed(cfg.seed)
    policy = load_policy(cfg.policy, env, cfg.checkpoint, seed=cfg.seed)
    result = summarize(run_episodes(env, policy))
    run = {k: v for k, v in asdict(cfg).items() if k != "env"}
    result["config"] = {**run, "belief_kernel": env.belief_kernel, **asdict(env.params)}
    return result


def compare(
    policies, sensors, num_targets, base: EvalConfig, progress=None
) -> tuple[list[dict], str]:
    """The paper's Table I / II layout: one row per (sensor, policy), one column per m.

    ``base.checkpoint`` is used by a ``checkpoint`` (or ``td3``) entry of ``policies``, so a
    trained actor is scored next to the planners on the same episodes."""
    rows, results = [], []
    for sensor in sensors:
        for name in policies:
            row = {"sensor": sensor, "policy": name}
            for m in num_targets:
                env = replace(base.env, sensor=sensor, num_targets=m)
                # --checkpoint belongs to the 'checkpoint' entry; the planners beside it get none
                ckpt = base.checkpoint if name in CHECKPOINT_POLICIES else None
                res = evaluate(replace(base, policy=name, env=env, checkpoint=ckpt))
                results.append(res)
                row[m] = res
                if progress:
                    other = "initial" if res["error_reference"] == "current" else "current"
                    second = res["final_error_by_reference"][other]
                    moving = res["config"]["target_motion"] != "static"
                    progress(
                        f"{sensor} {name} m={m}: {res['final_error_mean']:.3f} / "
                        f"{res['final_error_std']:.3f} (se {res['final_error_stderr']:.3f}, "
                        f"{res['decision_ms_per_env_step']:.2f} ms / env-step)"
                        + (
                            f"; against the {other} positions {second['final_error_mean']:.3f}"
                            if moving
                            else ""
                        )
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


# EnvParams fields the CLI sets with their own options; --env refuses them so that one setting
# has one spelling (and --sensor / --num-targets can be lists with --compare).
_NAMED = {
    "sensor": "--sensor",
    "num_targets": "--num-targets",
    "target_motion": "--target-motion",
    "target_motion_variance": "--target-motion-variance",
    "predict": "--predict",
    "grid_size": "--grid-size",
    "max_steps": "--max-steps",
    "error_reference": "--error-reference",
}


def _parse_value(name: str, kind: str, text: str):
    """``text`` as the EnvParams field's declared type (``kind``: its annotation)."""
    low = text.strip().lower()
    if "None" in kind and low in ("none", "null"):
        return None
    base = kind.replace("| None", "").strip()
    if base.startswith("tuple"):  # e.g. obstacle_radius=0.4,1.0
        try:
            return tuple(float(v) for v in text.split(","))
        except ValueError:
            raise ValueError(
                f"--env {name}: must be numbers separated by commas, got {text!r}"
            ) from None
    if base == "bool":
        if low in ("true", "1", "yes", "on"):
            return True
        if low in ("false", "0", "no", "off"):
            return False
        raise ValueError(f"--env {name}: must be true or false, got {text!r}")
    try:
        if base == "int":
            return int(text)
        if base == "float":
            return float(text)
    except ValueError:
        nullable = " or none" if "None" in kind else ""
        article = "an integer" if base == "int" else "a number"
        raise ValueError(f"--env {name}: must be {article}{nullable}, got {text!r}") from None
    return text


def parse_env_options(items) -> dict:
    """``["key=value", ...]`` (the ``--env`` options) -> EnvParams keywords, typed and checked.

    Values are read as the field's type (numbers, ``true``/``false``, ``none`` where the field
    allows it); unknown keys, keys with a named option and repeated keys are refused. The values
    themselves are validated by :class:`~activeloc.env.EnvParams`.
    """
    types = {f.name: str(f.type) for f in fields(EnvParams)}
    out = {}
    for item in items or ():
        key, sep, text = item.partition("=")
        key = key.strip()
        if not sep or not key:
            raise ValueError(f"--env takes KEY=VALUE, got {item!r}")
        if key not in types:
            settable = sorted(set(types) - set(_NAMED))
            raise ValueError(f"--env: unknown env parameter {key!r}; allowed: {settable}")
        if key in _NAMED:
            raise ValueError(f"--env {key}: set it with {_NAMED[key]}")
        if key in out:
            raise ValueError(f"--env {key} given twice")
        out[key] = _parse_value(key, types[key], text)
    return out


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
        "--checkpoint",
        default=None,
        help="a recipe's checkpoint, for --policy checkpoint; or pretrained:NAME, an actor shipped"
        " with the package (the env flags must be its training env's: see --list-pretrained)",
    )
    ap.add_argument(
        "--list-pretrained",
        action="store_true",
        help="list the shipped actors (NAME, result, env flags) and exit",
    )
    ap.add_argument("--compare", default=None, help="comma-separated policies: Table I/II layout")
    ap.add_argument("--sensor", default="bearing", help="bearing | range (comma list w/ --compare)")
    ap.add_argument("--num-targets", default="4", help="m (comma list with --compare)")
    ap.add_argument("--target-motion", default="static", choices=("static", "brownian"))
    ap.add_argument(
        "--target-motion-variance",
        type=float,
        default=None,
        help=f"per-step variance of the Brownian targets (default"
        f" {EnvParams.target_motion_variance}; the paper's Table II is reproduced by 0.01, a std"
        " of 0.1)",
    )
    ap.add_argument("--predict", action="store_true", help="Bayes prediction step (moving targets)")
    ap.add_argument(
        "--error-reference",
        default=None,
        choices=("current", "initial"),
        help=f"error against the targets' current positions (default: "
        f"{EnvParams.error_reference}) or those at reset (the authors'); the JSON has both in"
        " final_error_by_reference either way",
    )
    ap.add_argument(
        "--forest",
        default="none",
        choices=tuple(FORESTS),
        help="a random forest of disc obstacles per episode: "
        + ", ".join(f"{k} ({v} discs)" for k, v in FORESTS.items())
        + "; sensing limits via --env max_range=8 --env line_of_sight=true etc.",
    )
    ap.add_argument("--episodes", type=int, default=100)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--grid-size", type=int, default=200)
    ap.add_argument("--max-steps", type=int, default=50)
    ap.add_argument(
        "--conventions",
        default="ours",
        choices=("ours", "authors"),
        help="'authors': corner estimate, no reset measurement, no clamp; with brownian targets"
        " also per-step std 0.1 and the error against the positions at reset",
    )
    ap.add_argument(
        "--env",
        action="append",
        default=[],
        metavar="KEY=VALUE",
        help="any other EnvParams field, e.g. --env noise_std=0.3 --env estimator=mean"
        " (repeatable; 'none' for an optional field)",
    )
    ap.add_argument("--device", default="cuda" if torch.cuda.is_available() else "cpu")
    ap.add_argument(
        "--belief-kernel",
        default="auto",
        choices=BELIEF_KERNELS,
        help="how the env's belief step runs, with the same results within float rounding: auto"
        " (default: the C++ kernel on the CPU for the bearing and range sensors, else torch),"
        " cpp, torch, or compile (torch.compile'd kernels, compiled at the first step)",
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
    if args.list_pretrained:
        from activeloc.pretrained import listing

        print(listing())
        return 0
    if args.threads is not None:
        if args.threads < 1:
            print(f"error: --threads must be >= 1, got {args.threads}", file=sys.stderr)
            return 2
        torch.set_num_threads(args.threads)

    try:
        sensors = _csv(args.sensor, str)
        ms = _csv(args.num_targets, int)
        if not sensors or not ms:
            raise ValueError("--sensor and --num-targets need at least one value")
        env_kw = parse_env_options(args.env)
        if args.forest != "none" and "num_obstacles" in env_kw:
            raise ValueError("--forest sets num_obstacles itself; drop --env num_obstacles")
        named = {
            k: v
            for k, v in (
                ("target_motion_variance", args.target_motion_variance),
                ("error_reference", args.error_reference),
            )
            if v is not None
        }
        if args.conventions == "authors":
            fixed = set(AUTHORS_CONVENTIONS)
            if args.target_motion != "static":
                fixed |= set(AUTHORS_MOVING_CONVENTIONS)
            clash = sorted((set(env_kw) | set(named)) & fixed)
            if clash:
                raise ValueError(
                    f"--conventions authors sets {clash} itself; drop them or use --conventions"
                    " ours"
                )
        env = EnvParams(
            sensor=sensors[0],
            num_targets=ms[0],
            target_motion=args.target_motion,
            predict=args.predict,
            grid_size=args.grid_size,
            max_steps=args.max_steps,
            **({"num_obstacles": FORESTS[args.forest]} if args.forest != "none" else {}),
            **named,
            **env_kw,
        )
        base = EvalConfig(
            policy=args.policy,
            checkpoint=args.checkpoint,
            env=env,
            episodes=args.episodes,
            seed=args.seed,
            conventions=args.conventions,
            device=args.device,
            belief_kernel=args.belief_kernel,
        )
        if args.compare:
            policies = _csv(args.compare, str)
            log = lambda s: print(s, file=sys.stderr)  # noqa: E731 (stdout may carry the JSON)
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
        if c["target_motion"] != "static":
            by = res["final_error_by_reference"]
            for name in ("current", "initial"):
                print(f"{'final error vs ' + name:>30}: {by[name]['final_error_mean']:.4f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
