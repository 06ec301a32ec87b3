"""Time to quality: a recipe's evaluation error against training minutes and frames.

    # run a recipe for several seeds, on a frame or a wall-clock budget (one run at a time)
    python benchmarks/time_to_quality.py --recipe distill --seeds 0 1 2 --frames 16000
    python benchmarks/time_to_quality.py --recipe td3_multimodal --seeds 0 1 2 --minutes 10 \\
        -- optim.utd_ratio=0.25 env.num_envs=32
    # or read run folders that exist (one --runs per curve; its folders are its seeds)
    python benchmarks/time_to_quality.py --runs runs/distill_a runs/distill_b \\
        --runs runs/td3_a runs/td3_b --labels distill td3 --out ttq

Every run's periodic evaluation (``eval/final_error_mean``: the deterministic actor on the
``eval.episodes`` episodes of seed ``eval.seed + 10000``, every ``eval.every_frames`` frames) is
read from its CSV log (``csv/scalars``), or from its checkpoint's history when the run has no
CSV backend. Minutes are training minutes: the sum of each batch's ``frames / train/fps``,
which the recipes measure without the evaluations, so runs on different evaluation schedules
compare fairly. Seeds are drawn as the mean curve with a min-max band. The planners named in
``--baselines`` (default random, greedy-local and offline-fisher) run on exactly those
evaluation episodes (:func:`activeloc.training.eval_config` with the run's config, as the
recipes' Evaluator) and are drawn as horizontal lines.

Writes ``<out>.png`` (two panels: error against minutes and against frames) and ``<out>.json``
(every run's points, each curve's mean / min / max, the baselines, and the first minute and
frame at which each curve's mean comes within 1.5x and 1.2x of greedy-local), and prints a
table. A wall-clock budget (``--minutes``) stops the recipe's process when the time is up (the
whole run: start, evaluations and training); what it logged until then is read as usual.
"""

from __future__ import annotations

import argparse
import csv
import json
import math
import os
import subprocess
import sys
import time
from pathlib import Path

import torch

ROOT = Path(__file__).resolve().parents[1]
RECIPES = ROOT / "recipes"
DEFAULT_BASELINES = ("random", "greedy-local", "offline-fisher")
RATIOS = (1.5, 1.2)  # "within this factor of greedy-local" milestones in the summary
# The config fields that fix the evaluation episodes: runs drawn against the same baseline
# lines must agree on all of them.
EPISODE_FIELDS = ("env", "eval.episodes", "eval.seed")


# ------------------------------------------------------------------------ reading runs
def _csv_series(path: Path) -> list[tuple[int, float]]:
    with open(path) as f:
        return [(int(float(row[0])), float(row[1])) for row in csv.reader(f) if row]


def read_run(run_dir) -> dict:
    """One run folder -> its config, frames, training minutes and evaluation errors."""
    from activeloc.checkpoint import load_checkpoint

    run_dir = Path(run_dir)
    ckpt = run_dir / "checkpoints" / "last.pt"
    if not ckpt.is_file():
        raise FileNotFoundError(
            f"{run_dir}: no checkpoints/last.pt, so no config to rebuild the evaluation episodes "
            "from (a run stopped before its first checkpoint: lower checkpoint.every_frames)"
        )
    state = load_checkpoint(ckpt)
    scalars = run_dir / "csv" / "scalars"
    if (scalars / "eval" / "final_error_mean.csv").is_file():
        evals = _csv_series(scalars / "eval" / "final_error_mean.csv")
        fps = _csv_series(scalars / "train" / "fps.csv")
        source = "csv"
    else:  # no CSV backend: the checkpoint's history (up to the last checkpoint)
        history = state.get("history", {})
        evals = [(int(s), float(v)) for s, v in history.get("eval/final_error_mean", [])]
        fps = [(int(s), float(v)) for s, v in history.get("train/fps", [])]
        source = "checkpoint"
    if not evals:
        raise ValueError(f"{run_dir}: no eval/final_error_mean logged yet")
    minutes = training_minutes(fps, [f for f, _ in evals])
    return {
        "run_dir": str(run_dir),
        "source": source,
        "algorithm": state.get("algorithm"),
        "obs": state["model"]["obs"],
        "config": state["config"],
        "frames": [f for f, _ in evals],
        "minutes": minutes,
        "error": [e for _, e in evals],
    }


def training_minutes(fps: list[tuple[int, float]], at_frames: list[int]) -> list[float]:
    """Cumulative training minutes at each of ``at_frames`` from the per-batch frames/s log.

    Batch ``k`` logged at frame ``f_k`` took ``(f_k - f_{k-1}) / fps_k`` seconds (``f_0 = 0``,
    the first batch of a run; a resumed run's log simply goes on).
    """
    elapsed, before, clock = 0.0, 0, {}
    for frame, rate in sorted(fps):
        elapsed += (frame - before) / rate if rate > 0 else 0.0
        before = frame
        clock[frame] = elapsed / 60.0
    out = []
    for f in at_frames:
        known = [t for frame, t in clock.items() if frame <= f]
        out.append(max(known) if known else 0.0)
    return out


# ------------------------------------------------------------------------ running recipes
def run_recipe(recipe: str, seed: int, run_dir: Path, overrides, frames=None, minutes=None):
    """Run ``recipes/<recipe>.py`` for one seed; stop it after ``minutes`` if given.

    Returns ``"finished"``, ``"stopped"`` (the budget ran out) or raises on a failed run. The
    recipe imports this checkout's ``activeloc``; its output goes to ``<run_dir>.log``.
    """
    script = RECIPES / f"{recipe}.py"
    if not script.is_file():
        names = sorted(p.stem for p in RECIPES.glob("*.py"))
        raise ValueError(f"--recipe must be one of {names}, got {recipe!r}")
    cmd = [sys.executable, str(script), *overrides, f"seed={seed}", f"run_dir={run_dir}"]
    cmd.append("logger.progress_bar=false")
    if frames is not None:
        cmd.append(f"collector.total_frames={frames}")
    env = {
        **os.environ,
        "PYTHONPATH": os.pathsep.join(filter(None, [str(ROOT), os.environ.get("PYTHONPATH")])),
    }
    env.setdefault("OMP_NUM_THREADS", "1")
    run_dir.parent.mkdir(parents=True, exist_ok=True)
    log = Path(f"{run_dir}.log")
    print(f"$ {' '.join(cmd)}  > {log}", file=sys.stderr)
    with open(log, "w") as out:
        return _wait(subprocess.Popen(cmd, stdout=out, stderr=out, env=env), minutes, log)


def _wait(proc: subprocess.Popen, minutes, log) -> str:
    """Wait for ``proc``; terminate it once ``minutes`` have passed (None: no limit)."""
    deadline = None if minutes is None else time.monotonic() + 60.0 * minutes
    while proc.poll() is None:
        if deadline is not None and time.monotonic() >= deadline:
            proc.terminate()
            try:
                proc.wait(30)
            except subprocess.TimeoutExpired:
                proc.kill()
                proc.wait()
            return "stopped"
        time.sleep(0.2)
    if proc.returncode != 0:
        raise RuntimeError(f"the run failed (exit {proc.returncode}); see {log}")
    return "finished"


# ------------------------------------------------------------------------ baselines
def _select(cfg: dict, dotted: str):
    for part in dotted.split("."):
        cfg = cfg.get(part) if isinstance(cfg, dict) else None
    return cfg


def check_same_episodes(runs: list[dict]) -> None:
    """Every run must evaluate on the same episodes for the baseline lines to mean anything."""
    first = runs[0]
    for run in runs[1:]:
        for key in EPISODE_FIELDS:
            a, b = _select(first["config"], key), _select(run["config"], key)
            if key == "env":  # the training batch, the reward and the belief kernel (older
                # runs: compile) leave the episodes (and the errors) as they are
                same = ("num_envs", "reward", "belief_kernel", "compile")
                a, b = ({k: v for k, v in d.items() if k not in same} for d in (a, b))
            if a != b:
                raise ValueError(
                    f"{run['run_dir']} and {first['run_dir']} evaluate on different episodes "
                    f"({key}: {b} vs {a}); draw them in separate figures"
                )


def baselines(config: dict, names, device="cpu") -> dict:
    """The planners on the recipes' periodic evaluation episodes of ``config``."""
    from omegaconf import OmegaConf

    from activeloc.evaluate import evaluate
    from activeloc.training.evaluation import TRAIN_EVAL_SEED_OFFSET, eval_config

    cfg = OmegaConf.create(config)
    seed = cfg.eval.seed + TRAIN_EVAL_SEED_OFFSET
    out = {}
    for name in names:
        res = evaluate(eval_config(cfg, cfg.eval.episodes, seed, device, policy=name))
        out[name] = {
            k: res[k]
            for k in ("final_error_mean", "final_error_median", "final_error_p95")
            + ("decision_ms_per_step",)
        }
        print(f"{name}: {res['final_error_mean']:.3f} mean on the same episodes", file=sys.stderr)
    return out


# ------------------------------------------------------------------------ curves and summary
def curve(runs: list[dict]) -> dict:
    """The seeds' mean and min / max at the evaluation frames they all reached."""
    common = sorted(set.intersection(*(set(r["frames"]) for r in runs)))
    rows = []
    for f in common:
        errs = torch.tensor([r["error"][r["frames"].index(f)] for r in runs])
        mins = torch.tensor([r["minutes"][r["frames"].index(f)] for r in runs])
        rows.append(
            (f, float(mins.mean()), float(errs.mean()), float(errs.min()), float(errs.max()))
        )
    return {
        "frames": [r[0] for r in rows],
        "minutes": [r[1] for r in rows],
        "mean": [r[2] for r in rows],
        "min": [r[3] for r in rows],
        "max": [r[4] for r in rows],
    }


def milestones(c: dict, reference) -> dict:
    """First (frames, minutes) at which the mean curve is within each ratio of ``reference``."""
    out = {}
    for ratio in RATIOS:
        hit = next((i for i, e in enumerate(c["mean"]) if e <= ratio * reference), None)
        out[f"{ratio}x"] = (
            None if hit is None else {"frames": c["frames"][hit], "minutes": c["minutes"][hit]}
        )
    return out


def _minor_label(y: float, _) -> str:
    lead = round(y / 10 ** math.floor(math.log10(y))) if y > 0 else 0
    return f"{y:g}" if lead in (2, 3, 5) else ""


def _seeds(n: int) -> str:
    return f"{n} seed{'s' if n > 1 else ''}"


def plot(groups: dict, lines: dict, path: Path, title: str) -> None:
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure
    from matplotlib.ticker import FuncFormatter

    fig = Figure(figsize=(11, 4))
    FigureCanvasAgg(fig)
    axes = fig.subplots(1, 2, sharey=True)
    for ax, x, xlabel in zip(
        axes, ("minutes", "frames"), ("training minutes", "frames"), strict=True
    ):
        for label, g in groups.items():
            c = g["curve"]
            (line,) = ax.plot(
                c[x], c["mean"], marker="o", ms=3, label=f"{label} ({_seeds(len(g['runs']))})"
            )
            ax.fill_between(c[x], c["min"], c["max"], alpha=0.2, color=line.get_color())
        for i, (name, res) in enumerate(lines.items()):
            ax.axhline(
                res["final_error_mean"], ls="--", lw=1, color=f"C{len(groups) + i}", label=name
            )
        ax.set_xlabel(xlabel)
        ax.set_yscale("log")
        # Plain numbers on the log axis (0.3, not 3 x 10^-1), minor ticks only at 2, 3 and 5.
        ax.yaxis.set_major_formatter(FuncFormatter(lambda y, _: f"{y:g}"))
        ax.yaxis.set_minor_formatter(FuncFormatter(_minor_label))
        ax.grid(alpha=0.3, which="both")
    axes[0].set_ylabel("mean final error (periodic evaluation)")
    axes[0].legend(fontsize=8)
    fig.suptitle(title, fontsize=10)
    fig.tight_layout()
    fig.savefig(path, dpi=120)


def summary(groups: dict, lines: dict) -> str:
    out = []
    for label, g in groups.items():
        c = g["curve"]
        out.append(f"\n{label}: {len(g['runs'])} run(s)")
        out.append(f"{'frames':>9} {'minutes':>8} {'mean':>7} {'min':>7} {'max':>7}")
        for row in zip(c["frames"], c["minutes"], c["mean"], c["min"], c["max"], strict=True):
            out.append("{:>9d} {:>8.2f} {:>7.3f} {:>7.3f} {:>7.3f}".format(*row))
        for ratio, hit in g.get("milestones", {}).items():
            where = (
                "not reached"
                if hit is None
                else f"{hit['frames']} frames, {hit['minutes']:.2f} min"
            )
            out.append(f"within {ratio} greedy-local: {where}")
    for name, res in lines.items():
        out.append(f"{name}: {res['final_error_mean']:.3f} (same episodes)")
    return "\n".join(out)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(
        prog="python benchmarks/time_to_quality.py",
        description="Evaluation error against training minutes and frames, several seeds, with "
        "planner baselines on the same episodes.",
    )
    src = ap.add_mutually_exclusive_group(required=True)
    src.add_argument("--recipe", help="run recipes/<RECIPE>.py (e.g. distill, td3_multimodal)")
    src.add_argument(
        "--runs",
        nargs="+",
        action="append",
        metavar="RUN_DIR",
        help="read these run folders as one curve (its seeds); repeat for more curves",
    )
    ap.add_argument("--seeds", type=int, nargs="+", default=[0], help="with --recipe (default 0)")
    ap.add_argument(
        "--frames", type=int, default=None, help="with --recipe: collector.total_frames"
    )
    ap.add_argument(
        "--minutes", type=float, default=None, help="with --recipe: stop each run after this long"
    )
    ap.add_argument("--labels", nargs="+", default=None, help="one label per curve")
    ap.add_argument(
        "--baselines",
        default=",".join(DEFAULT_BASELINES),
        help="comma-separated planners on the same episodes ('' for none)",
    )
    ap.add_argument("--out", default="time_to_quality", help="writes OUT.png and OUT.json")
    ap.add_argument(
        "--runs-root", default="runs/time_to_quality", help="with --recipe: run folders"
    )
    ap.add_argument("--threads", type=int, default=1, help="torch threads for the baselines")
    ap.add_argument("--device", default="cpu", help="device of the baselines' episodes")
    ap.add_argument("overrides", nargs="*", help="with --recipe: key=value config overrides")
    args = ap.parse_args(argv)
    torch.set_num_threads(args.threads)
    try:
        if args.recipe:
            if args.frames is None and args.minutes is None:
                raise ValueError("--recipe needs a budget: --frames N and/or --minutes M")
            stamp = time.strftime("%Y%m%d-%H%M%S")
            dirs = []
            for seed in args.seeds:
                run_dir = Path(args.runs_root) / f"{args.recipe}-{stamp}-seed{seed}"
                status = run_recipe(
                    args.recipe, seed, run_dir, args.overrides, args.frames, args.minutes
                )
                print(f"seed {seed}: {status} ({run_dir})", file=sys.stderr)
                dirs.append(run_dir)
            groups_dirs = [dirs]
        else:
            if args.overrides or args.frames is not None or args.minutes is not None:
                raise ValueError("overrides, --frames and --minutes go with --recipe, not --runs")
            groups_dirs = args.runs
        if args.labels is not None and len(args.labels) != len(groups_dirs):
            raise ValueError(f"--labels needs one label per curve ({len(groups_dirs)})")
        groups = {}
        for i, dirs in enumerate(groups_dirs):
            runs = [read_run(d) for d in dirs]
            label = (
                args.labels[i]
                if args.labels
                else args.recipe or (f"{runs[0]['algorithm']} {runs[0]['obs']}")
            )
            if label in groups:  # two curves of the same algorithm: name them by folder
                label = f"{label} ({Path(dirs[0]).name})"
            groups[label] = {"runs": runs, "curve": curve(runs)}
        every = [r for g in groups.values() for r in g["runs"]]
        check_same_episodes(every)
        names = [n for n in args.baselines.split(",") if n]
        lines = baselines(every[0]["config"], names, args.device) if names else {}
    except (ValueError, FileNotFoundError, RuntimeError) as err:
        print(f"error: {err}", file=sys.stderr)
        return 2
    if "greedy-local" in lines:
        for g in groups.values():
            g["milestones"] = milestones(g["curve"], lines["greedy-local"]["final_error_mean"])
    cfg = every[0]["config"]
    e = cfg["env"]
    title = (
        f"{e['sensor']} m={e['num_targets']} {e['target_motion']}, G={e['grid_size']}; "
        f"{cfg['eval']['episodes']} evaluation episodes (seed {cfg['eval']['seed']} + 10000)"
    )
    out = Path(args.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    plot(groups, lines, out.with_suffix(".png"), title)
    for g in groups.values():
        for r in g["runs"]:
            r.pop("config")
    record = {"title": title, "groups": groups, "baselines": lines}
    out.with_suffix(".json").write_text(json.dumps(record, indent=1))
    print(summary(groups, lines))
    print(f"\nwrote {out.with_suffix('.png')} and {out.with_suffix('.json')}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
