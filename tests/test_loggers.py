"""The tensorboard and mlflow backends through RunLogger, read back from what they wrote.

Each backend's test skips where its package is absent (``pip install -e ".[tensorboard]"``,
``".[mlflow]"``); both extras are in ``dev``, so CI runs them. No recipe runs here: a RunLogger
is built from a recipe config, written to, closed, reopened as a resumed run, and read back.
"""

from __future__ import annotations

import io
import re
import sys

import numpy as np
import pytest
from PIL import Image
from test_recipes import config

from activeloc import training as T
from activeloc.training.run import MLFLOW_RUN_FILE


def _cfg(backends, overrides=()):
    return config("config_image", [f"logger.backends=[{','.join(backends)}]", *overrides])


def _figure(path):
    """A small random RGB PNG standing in for the evaluator's episode figure."""
    image = np.random.default_rng(0).integers(0, 256, (12, 20, 3), dtype=np.uint8)
    path.parent.mkdir(parents=True, exist_ok=True)
    Image.fromarray(image).save(path)
    return image


def _write_two_sessions(cfg, run_dir):
    """A run (two logged steps and a figure) and its resumed continuation (one more step)."""
    logger = T.make_logger(cfg, run_dir)
    logger.log({"train/episode_reward": 1.5, "eval/final_error_mean": 3.0}, step=40)
    logger.log({"train/episode_reward": 2.5}, step=80)
    image = _figure(run_dir / "plots" / "eval_episode_000000080.png")
    logger.log_image("eval/episode", run_dir / "plots" / "eval_episode_000000080.png", 80)
    logger.close()
    logger.close()  # a second close is harmless
    resumed = T.make_logger(cfg, run_dir, {"history": logger.history, "logger": {}})
    resumed.log({"train/episode_reward": 3.5}, step=120)
    resumed.close()
    assert resumed.history["train/episode_reward"] == [[40, 1.5], [80, 2.5], [120, 3.5]]
    return image


@pytest.mark.slow
def test_tensorboard_event_files_hold_the_scalars_the_figure_and_the_config(tmp_path):
    pytest.importorskip("tensorboard")
    from tensorboard.backend.event_processing.event_accumulator import EventAccumulator

    cfg = _cfg(["tensorboard"])
    T.validate_config(cfg, obs="image")
    image = _write_two_sessions(cfg, tmp_path)

    assert len(list((tmp_path / "tensorboard").glob("events.out.tfevents.*"))) == 2
    acc = EventAccumulator(str(tmp_path / "tensorboard"), size_guidance={"images": 0})
    acc.Reload()  # both sessions' event files, as TensorBoard shows them: one run
    reward = [(e.step, e.value) for e in acc.Scalars("train/episode_reward")]
    assert reward == [(40, 1.5), (80, 2.5), (120, 3.5)]
    assert [(e.step, e.value) for e in acc.Scalars("eval/final_error_mean")] == [(40, 3.0)]
    [logged] = acc.Images("eval/episode")
    assert (logged.step, logged.width, logged.height) == (80, 20, 12)
    with Image.open(io.BytesIO(logged.encoded_image_string)) as png:
        assert np.array_equal(np.asarray(png), image)  # PNG is lossless: the same pixels
    text = acc.Tensors("config/text_summary")[0].tensor_proto.string_val[0].decode()
    assert "backends:" in text and "grid_size: 16" in text


@pytest.mark.slow
def test_mlflow_file_store_holds_the_metrics_params_and_figure_of_one_continued_run(
    tmp_path, monkeypatch
):
    pytest.importorskip("mlflow")
    from mlflow.tracking import MlflowClient

    monkeypatch.delenv("MLFLOW_ALLOW_FILE_STORE", raising=False)  # restored after the test
    cfg = _cfg(["mlflow"], ["logger.exp_name=tiny-run"])
    T.validate_config(cfg, obs="image")
    _write_two_sessions(cfg, tmp_path)

    client = MlflowClient(tracking_uri=(tmp_path / "mlruns").resolve().as_uri())
    experiment = client.get_experiment_by_name("activeloc")  # logger.project
    [run] = client.search_runs([experiment.experiment_id])
    assert run.info.run_id == (tmp_path / MLFLOW_RUN_FILE).read_text().strip()
    assert (run.info.run_name, run.info.status) == ("tiny-run", "FINISHED")
    history = client.get_metric_history(run.info.run_id, "train/episode_reward")
    assert sorted((m.step, m.value) for m in history) == [(40, 1.5), (80, 2.5), (120, 3.5)]
    assert run.data.params["env.grid_size"] == "16"
    assert run.data.params["logger.backends"] == "['mlflow']"
    [artifact] = client.list_artifacts(run.info.run_id, "eval/episode")
    assert artifact.path == "eval/episode/eval_episode_000000080.png"
    local = client.download_artifacts(run.info.run_id, artifact.path, str(tmp_path / "dl"))
    figure = tmp_path / "plots" / "eval_episode_000000080.png"
    assert open(local, "rb").read() == figure.read_bytes()
    # Artifacts inside the experiment's folder: every folder at the store's root is an experiment.
    store = sorted(p.name for p in (tmp_path / "mlruns").iterdir() if p.name != ".trash")
    assert store == sorted(["0", experiment.experiment_id])

    # A run folder whose recorded mlflow run is not in the store: a warning and a new run.
    (tmp_path / MLFLOW_RUN_FILE).write_text("0" * 32)
    with pytest.warns(UserWarning, match="starting a new mlflow run"):
        T.make_logger(cfg, tmp_path, {"logger": {}}).close()
    assert len(client.search_runs([experiment.experiment_id])) == 2


def test_unknown_backend_missing_package_and_bad_tracking_uri_are_config_errors(monkeypatch):
    allowed = re.escape("['wandb', 'csv', 'tensorboard', 'mlflow']")
    with pytest.raises(T.ConfigError, match=f"logger.backends entries must be in {allowed}"):
        T.validate_config(_cfg(["wandb", "neptune"]), obs="image")
    for name, package in [("tensorboard", "tensorboard"), ("mlflow", "mlflow-skinny")]:
        monkeypatch.setitem(sys.modules, name, None)  # as if not installed: find_spec -> None
        hint = re.escape(f"pip install -e '.[{name}]' or pip install {package}")
        with pytest.raises(T.ConfigError, match=f"logger.backends={name} needs .*{hint}"):
            T.validate_config(_cfg(["csv", name]), obs="image")
    with pytest.raises(T.ConfigError, match="logger.mlflow_tracking_uri must be null"):
        T.validate_config(_cfg(["csv"], ["logger.mlflow_tracking_uri=' '"]), obs="image")
