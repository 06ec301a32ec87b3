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


# The config each recipe's @hydra.main names.
RECIPE_CONFIGS = {"distill": "config_distill", "td3_multimodal": "config_multimodal",
                  "td3_image": "config_image"}  # fmt: skip


def recipe_line(name: str) -> str | None:
    """The recipe a ``# recipe: NAME`` line of the file's header names (None without one).
    It follows the ``# @package _global_`` line: Hydra reads the package only from the first
    comment lines that start with ``@``."""
    for line in (RECIPES / "experiment" / f"{name}.yaml").read_text().splitlines()[:3]:
        if line.startswith("# recipe:"):
            return line.split(":", 1)[1].strip()
    return None


@pytest.mark.parametrize("name", [n for n in EXPERIMENTS if n.startswith("forest_")])
def test_a_cell_s_best_row_names_the_recipe_that_trains_it(name):
    # forest_<density>_<sensor>_m<m>: the second header line names recipes/<recipe>.py
    lines = (RECIPES / "experiment" / f"{name}.yaml").read_text().splitlines()
    assert lines[0] == "# @package _global_"
    recipe = recipe_line(name)
    assert lines[1] == f"# recipe: {recipe}" and (RECIPES / f"{recipe}.py").is_file(), name
    density, sensor, m = name.split("_")[1:]
    assert density in ("none", "sparse", "dense") and sensor in ("bearing", "range"), name
    assert m[0] == "m" and m[1:].isdigit(), name


@pytest.mark.parametrize("name", EXPERIMENTS)
def test_experiment_composes_and_validates(name, tmp_path):
    config_name = "config_distill" if name.startswith("distill_") else "config_multimodal"
    if name.startswith("td3_image"):  # experiments of recipes/td3_image.py
        config_name = "config_image"
    if recipe_line(name) is not None:
        config_name = RECIPE_CONFIGS[recipe_line(name)]
    with initialize_config_dir(config_dir=str(RECIPES), version_base=None):
        cfg = compose(config_name=config_name, overrides=[f"+experiment={name}"])
    if cfg.get("init_from"):  # a run another experiment makes: runs/learned/<experiment>_s<k>/...
        source = Path(cfg.init_from).parts[2].rsplit("_s", 1)[0]
        assert source in EXPERIMENTS, cfg.init_from
        # the file exists only after that run (which the recipe then loads); here a stand-in
        (tmp_path / "last.pt").write_bytes(b"")
        cfg.init_from = str(tmp_path / "last.pt")
    if config_name == "config_distill":
        if name.startswith("forest_"):  # the cell's env, from the file's name
            density, sensor, m = name.split("_")[1:]
            assert cfg.env.sensor == sensor and cfg.env.num_targets == int(m[1:])
            assert cfg.env.extra.num_obstacles == {"none": 0, "sparse": 8, "dense": 24}[density]
        T.validate_config(cfg, D.recipe_obs(cfg), "distill")
    else:
        T.validate_config(cfg, cfg.model.obs)
    spec = T.make_model_spec(cfg)  # the model fields agree with each other and the env
    assert spec.num_targets == cfg.env.num_targets
