"""A run's frame: its start (resume, validation, device, threads, seed, folder, loggers), the
bookkeeping every training loop shares (metrics, evaluation, checkpoints, progress bar), and
its end (curves, final evaluation, the command line's error guard).
"""

from __future__ import annotations

import math
import os
import shutil
import sys
import time
import warnings
from collections.abc import Callable
from pathlib import Path

import torch
import tqdm
from omegaconf import DictConfig, OmegaConf

from activeloc.checkpoint import CheckpointError, resume_config
from activeloc.training.config import ConfigError, check_bool, validate_config

__all__ = [
    "start_run",
    "crossed",
    "resolve_device",
    "make_run_dir",
    "release_run_dir",
    "RunLogger",
    "make_logger",
    "mean_losses",
    "Bookkeeper",
    "finish_run",
    "run_or_exit",
]


def start_run(cfg: DictConfig, recipe: str, obs: str, algorithm: str = "td3"):
    """A recipe's first steps: resume, validate, device, threads, seed, run folder and logger.

    Returns ``(cfg, resumed, device, run_dir, logger)``; ``cfg`` is the resumed run's config
    when ``cfg.resume`` names a checkpoint (``resumed`` its state, else None).
    """
    cfg, resumed = resume_config(cfg)  # keeps the command line's overwrite (run control)
    validate_config(cfg, obs=obs, algorithm=algorithm)
    device = resolve_device(cfg.device)
    if cfg.num_threads:
        torch.set_num_threads(cfg.num_threads)
    torch.manual_seed(cfg.seed)
    run_dir = make_run_dir(cfg, recipe)
    return cfg, resumed, device, run_dir, make_logger(cfg, run_dir, resumed)


def crossed(every: int, before: int, now: int) -> bool:
    """Whether a multiple of ``every`` frames lies in (before, now]: time to evaluate / save."""
    return now // every > before // every


def resolve_device(name) -> torch.device:
    """``None`` / ``"auto"``: CUDA when available, else CPU; otherwise the named device."""
    if name in (None, "auto"):
        return torch.device("cuda" if torch.cuda.is_available() else "cpu")
    try:
        device = torch.device(name)
    except (RuntimeError, TypeError) as err:
        raise ConfigError(f"device must be null, auto, cpu or cuda[:N], got {name!r}") from err
    if device.type == "cuda" and not torch.cuda.is_available():
        raise ConfigError(f"device={name!r} was requested but CUDA is not available")
    return device


# What a run writes into its folder: ``overwrite=true`` deletes these (and nothing else) first.
RUN_OUTPUTS = (
    "checkpoints",
    "plots",
    "csv",
    "wandb",
    "tensorboard",
    "mlruns",
    "mlflow_run_id.txt",
    "results.json",
    "results.md",
)
# The lock a live run holds on its folder (its content: the holder's process id).
LOCK_FILE = ".lock"
_held: dict[Path, object] = {}  # resolved run folder -> the open, locked LOCK_FILE of this process


def make_run_dir(cfg: DictConfig, recipe: str) -> Path:
    """``cfg.run_dir`` or a new ``runs/<recipe>-<YYYYmmdd-HHMMSS>``, locked for this run and
    created with its sub-folders.

    A ``run_dir`` that already holds files is refused (:class:`ConfigError`, before anything is
    written) unless the run resumes from that folder's own checkpoint, or ``cfg.overwrite`` is
    true, which deletes the previous run's :data:`RUN_OUTPUTS` first. A
    folder that another live run holds is refused in every case: the run holds an OS lock on
    ``<run_dir>/.lock`` until :func:`finish_run` (or :func:`release_run_dir`, or the end of its
    process, a crash included), so the lock file a killed run leaves blocks nothing.
    """
    overwrite = check_bool(cfg, "overwrite")
    if not cfg.run_dir:
        run_dir = _locked(_new_run_dir(recipe), reuse=True)
    else:
        run_dir = _named_run_dir(cfg, overwrite)
    for sub in ("checkpoints", "plots"):
        (run_dir / sub).mkdir(exist_ok=True)
    return run_dir


def _named_run_dir(cfg: DictConfig, overwrite: bool) -> Path:
    run_dir = Path(cfg.run_dir)
    resuming_here = bool(cfg.resume) and (
        Path(cfg.resume).resolve().parent.parent == run_dir.resolve()
    )
    if not (resuming_here or overwrite) and _has_files(run_dir):
        raise ConfigError(_refusal(run_dir))
    run_dir.mkdir(parents=True, exist_ok=True)
    _locked(run_dir, reuse=resuming_here or overwrite)
    if overwrite and not resuming_here:
        for name in RUN_OUTPUTS:
            path = run_dir / name
            if path.is_dir() and not path.is_symlink():
                shutil.rmtree(path)
            elif path.exists() or path.is_symlink():
                path.unlink()
    return run_dir


def release_run_dir(run_dir: Path | None = None) -> None:
    """Release this process's lock on ``run_dir`` (None: on every folder it holds)."""
    keys = list(_held) if run_dir is None else [Path(run_dir).resolve()]
    for key in keys:
        handle = _held.pop(key, None)
        if handle is not None:
            handle.close()  # closing the file releases its lock


def _new_run_dir(recipe: str) -> Path:
    """A folder no run has used: ``runs/<recipe>-<stamp>``, or with ``-2``, ``-3``, ... when
    another run started in the same second."""
    base = Path("runs") / f"{recipe}-{time.strftime('%Y%m%d-%H%M%S')}"
    base.parent.mkdir(parents=True, exist_ok=True)
    run_dir, n = base, 1
    while True:
        try:
            run_dir.mkdir()  # atomic: of two runs asking for the same name, one gets it
            return run_dir
        except FileExistsError:
            n += 1
            run_dir = base.with_name(f"{base.name}-{n}")


def _has_files(run_dir: Path) -> bool:
    """Whether ``run_dir`` holds a file other than a lock file (empty sub-folders, such as a
    start that failed leaves, do not count)."""
    for root, _, files in os.walk(run_dir):
        if any(not (f == LOCK_FILE and Path(root) == run_dir) for f in files):
            return True
    return False


def _refusal(run_dir: Path) -> str:
    holder = _holder(run_dir)
    if holder is not None:
        return _busy(run_dir, holder)
    return (
        f"run_dir={run_dir} already holds a run's files; continue that run with "
        f"resume={run_dir / 'checkpoints' / 'last.pt'}, or start a fresh one with another "
        "run_dir (or none: a new dated folder) or overwrite=true (deletes its previous outputs)"
    )


def _busy(run_dir: Path, holder: str) -> str:
    return (
        f"run_dir={run_dir} is in use by a live run (process {holder or '?'}); wait for it to "
        "end or choose another run_dir"
    )


def _locked(run_dir: Path, reuse: bool) -> Path:
    """Take this process's lock on ``run_dir`` (refused when another live run holds it); without
    ``reuse``, refuse a folder that has gained files since :func:`make_run_dir` looked."""
    key = run_dir.resolve()
    release_run_dir(key)  # a run of this process that ended without finish_run (it raised)
    handle = open(run_dir / LOCK_FILE, "a+")  # a+: the holder's id stays until the lock is ours
    if not _try_lock(handle):
        handle.seek(0)
        holder = handle.read().strip()
        handle.close()
        raise ConfigError(_busy(run_dir, holder))
    _held[key] = handle
    if not reuse and _has_files(run_dir):
        release_run_dir(key)
        raise ConfigError(_refusal(run_dir))
    handle.seek(0)
    handle.truncate()
    handle.write(f"{os.getpid()}\n")
    handle.flush()
    return run_dir


def _holder(run_dir: Path) -> str | None:
    """The process id in ``run_dir``'s lock file while a live run holds it ('' if it wrote none
    yet), else None."""
    path = run_dir / LOCK_FILE
    if not path.is_file():
        return None
    with open(path) as handle:  # read-only: a refused start writes nothing
        if _try_lock(handle):
            return None  # free (a killed run's file): closing the handle lets go again
        handle.seek(0)
        return handle.read().strip()


if os.name == "nt":
    import msvcrt

    def _try_lock(handle) -> bool:
        handle.seek(0)
        try:
            msvcrt.locking(handle.fileno(), msvcrt.LK_NBLCK, 1)
        except OSError:
            return False
        return True

else:
    import fcntl

    def _try_lock(handle) -> bool:
        try:
            fcntl.flock(handle.fileno(), fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            return False
        return True


class RunLogger:
    """Fans metrics and episode figures out to TorchRL loggers and keeps a history for
    checkpoints and plots."""

    def __init__(self, loggers: dict, history: dict | None = None):
        self.loggers = loggers  # backend name -> torchrl Logger
        self.history = history if history is not None else {}  # name -> [[step, value], ...]

    def log(self, metrics: dict, step: int) -> None:
        values = {name: float(value) for name, value in metrics.items()}
        for name, value in values.items():
            self.history.setdefault(name, []).append([int(step), value])
        for logger in self.loggers.values():
            # One call per step: wandb writes one history row, mlflow one batch request.
            logger.log_metrics(values, step=step)

    def log_image(self, name: str, path: Path, step: int) -> None:
        """A PNG to the backends that show images (wandb, tensorboard, mlflow as an artifact
        under ``name``); the file on disk is the CSV backend's copy."""
        if "wandb" in self.loggers:
            import wandb

            self.loggers["wandb"].experiment.log({name: wandb.Image(str(path))}, step=step)
        if "tensorboard" in self.loggers:
            import numpy as np
            from PIL import Image  # matplotlib's own dependency

            with Image.open(path) as png:
                image = np.asarray(png.convert("RGB"))  # uint8 (H, W, 3)
            writer = self.loggers["tensorboard"].experiment
            writer.add_image(name, image, global_step=step, dataformats="HWC")
        if "mlflow" in self.loggers:
            import mlflow

            mlflow.log_artifact(str(path), artifact_path=name)

    def wandb_id(self) -> str | None:
        w = self.loggers.get("wandb")
        return getattr(w.experiment, "id", None) if w is not None else None

    def close(self) -> None:
        """Flush and close every backend; safe to call twice."""
        for name, logger in self.loggers.items():
            logger.close()  # flush, then wandb's finish or tensorboard's SummaryWriter.close
            if name == "mlflow":
                import mlflow

                mlflow.end_run()  # TorchRL's close leaves the mlflow run active


# The mlflow run a resumed run continues (TorchRL's MLFlowLogger does not keep it across processes).
MLFLOW_RUN_FILE = "mlflow_run_id.txt"


def make_logger(cfg: DictConfig, run_dir: Path, resume_state: dict | None = None) -> RunLogger:
    """TorchRL loggers named in ``logger.backends``, each writing under ``run_dir``.

    csv: ``csv/scalars/``. wandb: ``wandb/``, offline unless ``wandb_mode=online``; a resumed
    run continues the saved wandb id. tensorboard: ``tensorboard/`` (a resumed run adds an event
    file there, which TensorBoard shows as the same run). mlflow: experiment ``logger.project``,
    run named ``logger.exp_name`` or after the run folder, in ``logger.mlflow_tracking_uri`` or
    by default a local file store ``mlruns/``; a resumed run continues the mlflow run whose id
    the run folder's ``mlflow_run_id.txt`` records.
    """
    loggers = {}
    name = cfg.logger.exp_name or run_dir.name
    backends = cfg.logger.backends
    if "csv" in backends:
        from torchrl.record.loggers import CSVLogger

        loggers["csv"] = CSVLogger(exp_name="csv", log_dir=str(run_dir), video_format="pt")
    if "wandb" in backends and cfg.logger.wandb_mode != "disabled":
        from torchrl.record.loggers import WandbLogger

        mode = cfg.logger.wandb_mode
        if mode == "offline":  # no account, no network, never a login prompt
            os.environ["WANDB_MODE"] = "offline"
        os.environ.setdefault("WANDB_SILENT", "true")
        saved_id = (resume_state or {}).get("logger", {}).get("wandb_id")
        loggers["wandb"] = WandbLogger(
            exp_name=name,
            offline=mode == "offline",
            save_dir=str(run_dir),
            id=saved_id,
            project=cfg.logger.project,
            mode=mode,
            config=OmegaConf.to_container(cfg, resolve=True),
            log_env_packages=False,
        )
    if "tensorboard" in backends:
        from torchrl.record.loggers import TensorboardLogger

        tb = TensorboardLogger(exp_name="tensorboard", log_dir=str(run_dir))
        # Indented: TensorBoard's text tab renders markdown, and this keeps the YAML verbatim.
        yaml = OmegaConf.to_yaml(cfg, resolve=True)
        tb.experiment.add_text("config", "\n".join("    " + line for line in yaml.splitlines()))
        loggers["tensorboard"] = tb
    if "mlflow" in backends:
        loggers["mlflow"] = _mlflow_logger(cfg, run_dir, name, resume_state is not None)
    history = (resume_state or {}).get("history")
    return RunLogger(loggers, history=dict(history) if history else None)


def _mlflow_logger(cfg: DictConfig, run_dir: Path, name: str, resuming: bool):
    import mlflow
    from mlflow.exceptions import MlflowException
    from torchrl.record.loggers import MLFlowLogger

    uri = cfg.logger.mlflow_tracking_uri
    if uri is None:
        uri = (run_dir / "mlruns").resolve().as_uri()
    if uri.startswith("file:"):
        # mlflow >= 3.10 refuses its file store unless asked to use it; it is the one store that
        # needs neither a server nor a database package.
        os.environ.setdefault("MLFLOW_ALLOW_FILE_STORE", "true")
    client = mlflow.MlflowClient(tracking_uri=uri)
    id_file = run_dir / MLFLOW_RUN_FILE
    saved_id = id_file.read_text().strip() if resuming and id_file.exists() else None
    if saved_id is not None:
        try:
            client.get_run(saved_id)
        except MlflowException:
            warnings.warn(
                f"resume: mlflow run {saved_id} is not in {uri}; starting a new mlflow run",
                stacklevel=2,
            )
            saved_id = None
    if client.get_experiment_by_name(cfg.logger.project) is None:
        # Created here with mlflow's default artifact location (in a file store: inside the
        # experiment's folder); TorchRL's logger would put artifacts at the store's root, whose
        # folders the file store then reads as malformed experiments.
        try:
            client.create_experiment(cfg.logger.project)
        except MlflowException:  # another run sharing the tracking server created it first
            pass
    if saved_id is not None:
        os.environ["MLFLOW_RUN_ID"] = saved_id  # mlflow.start_run continues it, then unsets it
    logger = MLFlowLogger(exp_name=cfg.logger.project, tracking_uri=uri)
    if saved_id is None:
        mlflow.set_tag("mlflow.runName", name)
        # Params are write-once in mlflow: a continued run keeps those of its first start.
        mlflow.log_params(_flat(OmegaConf.to_container(cfg, resolve=True)))
        id_file.write_text(logger.experiment.info.run_id + "\n")
    return logger


def _flat(tree: dict, prefix: str = "") -> dict:
    """Nested config -> ``{"env.grid_size": 64, ...}``, mlflow's flat params."""
    out = {}
    for key, value in tree.items():
        if isinstance(value, dict):
            out.update(_flat(value, f"{prefix}{key}."))
        else:
            out[f"{prefix}{key}"] = value
    return out


def mean_losses(losses: list[dict]) -> dict[str, float]:
    """The mean of each key over a batch's update outputs (dicts of scalar tensors); a key only
    some updates return (e.g. TD3's delayed actor loss) is averaged over those."""
    keys = dict.fromkeys(k for d in losses for k in d)
    return {k: torch.stack([d[k] for d in losses if k in d]).mean().item() for k in keys}


class Bookkeeper:
    """What every training loop does around its algorithm, once per collected batch.

    :meth:`start` counts the batch's frames into ``progress``; :meth:`finish` adds the episode
    metrics and frames/s to the algorithm's ``metrics``, evaluates every ``eval.every_frames``
    (and at the end), logs, calls ``save()`` every ``checkpoint.every_frames``, and moves the
    progress bar, whose postfix shows the metrics named in ``show`` (metric -> short label).
    With ``checkpoint.keep_best`` it also calls ``save("best.pt")`` after every periodic
    evaluation whose mean error is the lowest so far (kept in ``progress["best_eval_error"]``
    and ``progress["best_eval_frames"]``, so a resumed run compares against the same record).
    ``save(name)`` writes ``<run>/checkpoints/<name>``.
    """

    def __init__(
        self,
        cfg: DictConfig,
        progress: dict,
        logger: RunLogger,
        evaluator: Callable[[int, RunLogger], dict],
        save: Callable[[], None],
        show: dict[str, str] | None = None,
    ):
        self.cfg, self.progress, self.logger = cfg, progress, logger
        self.evaluator, self.save = evaluator, save
        self.show = show or {"train/episode_reward": "reward", "eval/final_error_mean": "eval"}
        self.shown: dict[str, str] = {}
        self.bar = tqdm.tqdm(
            total=cfg.collector.total_frames,
            initial=progress["frames"],
            disable=not cfg.logger.progress_bar,
        )
        self.before = progress["frames"]
        self.tic = time.perf_counter()

    def start(self, batch) -> int:
        """Count a collected batch; returns its number of frames."""
        frames = batch.numel()
        self.before = self.progress["frames"]
        self.progress["frames"] += frames
        return frames

    def finish(self, batch, metrics: dict) -> None:
        frames, now_frames = batch.numel(), self.progress["frames"]
        done = batch["next", "done"]
        if done.any():
            metrics["train/episode_reward"] = batch["next", "episode_reward"][done].mean().item()
            metrics["train/final_error"] = (
                batch["next", "localization_error"].mean(-1, keepdim=True)[done].mean().item()
            )
        now = time.perf_counter()
        metrics["train/fps"] = frames / (now - self.tic)
        self.tic = now
        last = now_frames >= self.cfg.collector.total_frames
        best = False
        if crossed(self.cfg.eval.every_frames, self.before, now_frames) or last:
            metrics.update(self.evaluator(now_frames, self.logger))
            best = self._record(metrics["eval/final_error_mean"], now_frames)
            self.tic = time.perf_counter()  # frames/s measures training, not evaluation
        self.logger.log(metrics, now_frames)
        if best:
            self.save("best.pt")
        if crossed(self.cfg.checkpoint.every_frames, self.before, now_frames):
            self.save()
        for key, short in self.show.items():
            if key in metrics:
                self.shown[short] = f"{metrics[key]:.3f}"
        self.bar.set_postfix(self.shown, refresh=False)
        self.bar.update(frames)

    def _record(self, error: float, frames: int) -> bool:
        """Whether ``error`` is the best periodic evaluation so far (and a best.pt is due)."""
        if not self.cfg.checkpoint.keep_best:
            return False
        if error >= self.progress.get("best_eval_error", math.inf):
            return False
        self.progress["best_eval_error"] = float(error)
        self.progress["best_eval_frames"] = int(frames)
        return True

    def close(self, collector=None) -> None:
        """The loop's end: close the progress bar and shut ``collector`` down (None: a resumed
        run that had no frames left to collect)."""
        self.bar.close()
        if collector is not None:
            collector.shutdown()


def finish_run(cfg, run_dir: Path, ckpt_path: Path, logger, device, progress, label="td3") -> dict:
    """A recipe's ending, after its final checkpoint: curves, final evaluation, summary.

    With ``checkpoint.keep_best`` the run's policy is ``best.pt`` (the best periodic
    evaluation): it gets the final evaluation and is the returned ``checkpoint``; ``last.pt``
    stays the state a resumed run continues from."""
    from activeloc.training.evaluation import final_evaluation, plot_history

    plot_history(logger.history, run_dir / "plots" / "training_curves.png")
    best = ckpt_path.with_name("best.pt")
    if cfg.checkpoint.keep_best and best.exists():
        print(
            f"keep_best: {best} (periodic evaluation {progress['best_eval_error']:.3f} at "
            f"{progress['best_eval_frames']} frames)"
        )
        ckpt_path = best
    results = {}
    if cfg.eval.final_episodes > 0:
        results = final_evaluation(cfg, ckpt_path, device, run_dir, label=label)
        print((run_dir / "results.md").read_text())
    logger.close()
    release_run_dir(run_dir)
    print(
        f"run folder: {run_dir}\nevaluate with: python -m activeloc.evaluate --policy checkpoint "
        f"--checkpoint {ckpt_path} --grid-size {cfg.env.grid_size} "
        f"--num-targets {cfg.env.num_targets} --sensor {cfg.env.sensor}{_env_flags(cfg)}"
    )
    return {
        "run_dir": str(run_dir),
        "checkpoint": str(ckpt_path),
        "results": results,
        "progress": progress,
    }


def run_or_exit(train, cfg) -> None:
    """Run a recipe's ``train(cfg)``; bad configs and checkpoints exit 2 with a one-line error
    (a run folder that is not empty or is in use is a bad config). The run folder's lock is
    released however ``train`` ends."""
    try:
        train(cfg)
    except (ConfigError, CheckpointError, FileNotFoundError) as err:
        print(f"error: {err}", file=sys.stderr)
        sys.exit(2)
    finally:
        release_run_dir()


def _env_flags(cfg) -> str:
    """The evaluation CLI's ``--env`` flags for the run's ``env.extra`` fields."""

    def text(v):
        if isinstance(v, bool):
            return str(v).lower()
        if isinstance(v, (list, tuple)):
            return ",".join(str(x) for x in v)
        return "none" if v is None else str(v)

    extra = cfg.env.get("extra") or {}
    return "".join(f" --env {k}={text(v)}" for k, v in extra.items())
