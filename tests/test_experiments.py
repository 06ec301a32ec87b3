"""Every shipped experiment config (recipes/experiment/*.yaml) composes with its recipe's config
and passes the recipe's validation, so the commands of docs/reproduce.md start; none pins how
the code runs (an implementation switch), only the problem, the model and the algorithm."""

from __future__ import annotations

from pathlib import Path

import pytest
from hydra import compose, initialize_config_dir

from activeloc import training as T
from activeloc.training import distill as D

RECIPES = Path(__file__).resolve().parents[1] / "recipes"
EXPERIMENTS = sorted(p.stem for p in (RECIPES / "experiment").glob("*.yaml"))


# Keys that say how the code runs, not what is learned: an experiment never sets them.
IMPLEMENTATION_KEYS = ("num_threads", "device", "logger", "run_dir", "overwrite")


def test_there_are_experiments():
    assert "distill_bearing_m2" in EXPERIMENTS and "td3_cell_range_m8" in EXPERIMENTS


@pytest.mark.parametrize("name", EXPERIMENTS)
def test_experiment_pins_no_implementation_switch(name):
    from omegaconf import OmegaConf

    cfg = OmegaConf.load(RECIPES / "experiment" / f"{name}.yaml")
    assert not set(cfg) & set(IMPLEMENTATION_KEYS), name


@pytest.mark.parametrize("name", EXPERIMENTS)
def test_experiment_composes_and_validates(name, tmp_path):
    config_name = "config_distill" if name.startswith("distill_") else "config_multimodal"
    if name.startswith("td3_image"):  # experiments of recipes/td3_image.py
        config_name = "config_image"
    with initialize_config_dir(config_dir=str(RECIPES), version_base=None):
        cfg = compose(config_name=config_name, overrides=[f"+experiment={name}"])
    if cfg.get("init_from"):  # a run another experiment makes: runs/learned/<experiment>_s<k>/...
        source = Path(cfg.init_from).parts[2].rsplit("_s", 1)[0]
        assert source in EXPERIMENTS, cfg.init_from
        # the file exists only after that run (which the recipe then loads); here a stand-in
        (tmp_path / "last.pt").write_bytes(b"")
        cfg.init_from = str(tmp_path / "last.pt")
    if config_name == "config_distill":
        T.validate_config(cfg, D.recipe_obs(cfg), "distill")
    else:
        T.validate_config(cfg, cfg.model.obs)
    spec = T.make_model_spec(cfg)  # the model fields agree with each other and the env
    assert spec.num_targets == cfg.env.num_targets
