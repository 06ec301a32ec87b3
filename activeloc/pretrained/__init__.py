"""Trained actors shipped with the package, loadable by name.

Each ``<name>.pt`` file in this folder is a checkpoint reduced to what
:func:`~activeloc.checkpoint.load_actor` needs (format, model spec, actor weights, the run's
config) plus a ``pretrained`` record: its results row (the mean final error on the tables' 100
episodes, seed 0, and the planners' on the same episodes), the evaluation flags of its env and
the training command. The name is the file's stem: a file dropped in here is listed and loadable.

    from activeloc import pretrained
    pretrained.names()                      # ['distill-bearing-m2', ...]
    policy = load_actor("pretrained:distill-bearing-m2", env)  # also any path argument
    python -m activeloc.evaluate --list-pretrained
    python -m activeloc.evaluate --policy checkpoint --checkpoint pretrained:distill-bearing-m2 \\
        --sensor bearing --num-targets 2 --grid-size 64 --episodes 100 --seed 0

:func:`export` writes such a file from a run's checkpoint and its evaluation JSON
(``python -m activeloc.pretrained export CKPT NAME --evaluation JSON --train "COMMAND"``).
"""

from __future__ import annotations

import argparse
import json
import re
import sys
from functools import cache
from pathlib import Path

__all__ = [
    "PREFIX",
    "UnknownPretrainedError",
    "names",
    "path",
    "info",
    "resolve",
    "evaluate_flags",
    "listing",
    "export",
    "main",
]

PREFIX = "pretrained:"
SUFFIX = ".pt"
HERE = Path(__file__).resolve().parent
NAME = re.compile(r"[a-z0-9][a-z0-9-]*\Z")
# The checkpoint keys a shipped actor keeps: what load_actor reads, the config its env is read
# from, and the training progress for the record. Loss, optimizer, replay and RNG states go.
KEPT = ("format", "version", "algorithm", "model", "actor", "config", "progress")
# The env fields the evaluation CLI sets by name; the rest of EnvParams come through --env.
CLI_FIELDS = {
    "sensor": "--sensor",
    "num_targets": "--num-targets",
    "grid_size": "--grid-size",
    "max_steps": "--max-steps",
    "target_motion": "--target-motion",
}


class UnknownPretrainedError(ValueError):
    """A ``pretrained:<name>`` that names no shipped actor."""


def names(folder: Path | None = None) -> list[str]:
    """The shipped actors' names, sorted."""
    return sorted(p.stem for p in (folder or HERE).glob(f"*{SUFFIX}"))


def path(name: str, folder: Path | None = None) -> Path:
    """The file of the shipped actor ``name`` (with or without the ``pretrained:`` prefix)."""
    name = name[len(PREFIX) :] if name.startswith(PREFIX) else name
    available = names(folder)
    if name not in available:
        raise UnknownPretrainedError(
            f"unknown pretrained actor {name!r}; available: {available or 'none'}"
        )
    return (folder or HERE) / f"{name}{SUFFIX}"


def resolve(source) -> Path:
    """``pretrained:<name>`` -> its file; any other path as a :class:`~pathlib.Path`."""
    text = str(source)
    return path(text) if text.startswith(PREFIX) else Path(source)


@cache
def _record(file: Path) -> dict:
    from activeloc.checkpoint import load_checkpoint

    state = load_checkpoint(file)
    return {"env": dict(state["config"]["env"]), **state.get("pretrained", {})}


def info(name: str) -> dict:
    """The record of a shipped actor: ``env`` (its run's env config), ``final_error_mean``,
    ``final_error_std``, ``episodes``, ``seed``, ``planners`` (the planners' means on the same
    episodes), ``evaluate`` (the CLI flags of its env) and ``train`` (the training command)."""
    return dict(_record(path(name)))


def evaluate_flags(env: dict) -> str:
    """The evaluation CLI's flags for a run's env config (``config["env"]``)."""
    flags = [f"{flag} {env[key]}" for key, flag in CLI_FIELDS.items() if key in env]
    flags += [f"--env {k}={v}" for k, v in (env.get("extra") or {}).items()]
    return " ".join(flags)


def listing() -> str:
    """Per shipped actor: its name and row (mean final error over the episodes, next to the
    planners), the evaluation flags of its env and the training command."""
    lines = []
    for name in names():
        rec = info(name)
        planners = ", ".join(f"{k} {v:.3f}" for k, v in rec.get("planners", {}).items())
        row = f"{rec['final_error_mean']:.3f}" if "final_error_mean" in rec else "no row"
        if "episodes" in rec:
            row += f" ({rec['episodes']} episodes, seed {rec['seed']}"
            row += f"; {planners})" if planners else ")"
        lines.append(f"{name}: final error {row}")
        if "evaluate" in rec:
            lines.append(
                f"    evaluate: python -m activeloc.evaluate --policy checkpoint --checkpoint "
                f"{PREFIX}{name} {rec['evaluate']} --episodes {rec.get('episodes', 100)} "
                f"--seed {rec.get('seed', 0)}"
            )
        if "train" in rec:
            lines.append(f"    train: {rec['train']}")
    return "\n".join(lines) if lines else "no pretrained actors installed"


def _checkpoint_row(evaluation) -> tuple[dict, dict]:
    """The trained actor's result and the planners' means from an ``evaluate --json`` output."""
    from activeloc.evaluate import CHECKPOINT_POLICIES

    results = evaluation if isinstance(evaluation, list) else [evaluation]
    actor = [r for r in results if r["config"]["policy"] in CHECKPOINT_POLICIES]
    if len(actor) != 1:
        raise ValueError(
            f"evaluation: expected one result of a trained actor (policy in "
            f"{list(CHECKPOINT_POLICIES)}), found {len(actor)}"
        )
    planners = {
        r["config"]["policy"]: round(r["final_error_mean"], 5)
        for r in results
        if r["config"]["policy"] not in CHECKPOINT_POLICIES
    }
    return actor[0], planners


def export(checkpoint, name: str, *, evaluation, train: str, folder: Path | None = None) -> Path:
    """Write the shipped actor ``name`` from a run's ``checkpoint`` and its evaluation.

    ``evaluation`` is the parsed (or a path to the) JSON of ``python -m activeloc.evaluate
    --json`` run on that checkpoint (a ``--compare`` list or one result); its env must be the
    checkpoint's. ``train`` is the command that trained the run. Returns the file written.
    """
    from activeloc.checkpoint import CheckpointError, load_checkpoint, save_checkpoint

    if not NAME.match(name):
        raise ValueError(f"name must be lowercase letters, digits and '-', got {name!r}")
    if isinstance(evaluation, (str, Path)):
        evaluation = json.loads(Path(evaluation).read_text())
    state = load_checkpoint(checkpoint)
    if "config" not in state:
        raise CheckpointError(f"checkpoint {str(checkpoint)!r} holds no config (no env to name)")
    result, planners = _checkpoint_row(evaluation)
    env, used = state["config"]["env"], result["config"]
    for res in evaluation if isinstance(evaluation, list) else [evaluation]:
        run = res["config"]
        differ = [
            f"{k}: trained {env[k]!r}, evaluated {run[k]!r}"
            for k in (*CLI_FIELDS, "seed", "episodes", "conventions")
            if k in env and env[k] != run[k] or k not in env and run[k] != used[k]
        ]
        if differ:
            raise ValueError(
                f"evaluation of {run['policy']!r}: not run on the checkpoint's env and the "
                f"actor's episodes ({'; '.join(differ)})"
            )
    kept = {k: state[k] for k in KEPT if k in state}
    kept["config"] = {**state["config"], "run_dir": None}  # the run's folder stays behind
    kept["pretrained"] = {
        "final_error_mean": round(result["final_error_mean"], 5),
        "final_error_std": round(result["final_error_std"], 5),
        "episodes": result["episodes"],
        "seed": used["seed"],
        "planners": planners,
        "evaluate": evaluate_flags(env),
        "train": train,
    }
    out = (folder or HERE) / f"{name}{SUFFIX}"
    save_checkpoint(kept, out)
    _record.cache_clear()
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(
        prog="python -m activeloc.pretrained",
        description="List the shipped trained actors, or export a run's actor as one.",
    )
    sub = ap.add_subparsers(dest="command")
    sub.add_parser("list", help="the shipped actors and their rows (the default)")
    ex = sub.add_parser("export", help="write <name>.pt here from a run's checkpoint")
    ex.add_argument("checkpoint", help="a recipe's checkpoint, e.g. <run>/checkpoints/last.pt")
    ex.add_argument("name", help="e.g. distill-bearing-m2")
    ex.add_argument("--evaluation", required=True, help="its `activeloc.evaluate --json` output")
    ex.add_argument("--train", required=True, help="the command that trained the run")
    ex.add_argument("--folder", type=Path, default=None, help="where to write (default: here)")
    args = ap.parse_args(argv)
    if args.command == "export":
        try:
            out = export(
                args.checkpoint,
                args.name,
                evaluation=args.evaluation,
                train=args.train,
                folder=args.folder,
            )
        except (ValueError, FileNotFoundError) as err:
            print(f"error: {err}", file=sys.stderr)
            return 2
        print(f"{out} ({out.stat().st_size / 1024:.0f} KiB)")
        return 0
    print(listing())
    return 0
