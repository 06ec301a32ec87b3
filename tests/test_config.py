"""One source of truth for the defaults: the recipes' YAML tree. The model group's values are
ModelSpec's defaults, the recipe configs share their blocks through base.yaml and the groups
instead of copying them, and every recipe config composes."""

from __future__ import annotations

from dataclasses import fields
from pathlib import Path

import pytest
from hydra import compose, initialize_config_dir
from omegaconf import OmegaConf

from activeloc.models import ModelSpec

RECIPES = Path(__file__).resolve().parents[1] / "recipes"
CONFIGS = sorted(p.stem for p in RECIPES.glob("config_*.yaml"))


def group(obs: str) -> dict:
    """model/<obs>.yaml over model/base.yaml, as Hydra composes them."""
    base = OmegaConf.load(RECIPES / "model" / "base.yaml")
    own = OmegaConf.load(RECIPES / "model" / f"{obs}.yaml")
    own.pop("defaults")
    return OmegaConf.to_container(OmegaConf.merge(base, own))


@pytest.mark.parametrize("obs", ["multimodal", "image"])
def test_model_spec_defaults_are_the_model_groups_values(obs):
    spec = ModelSpec(obs=obs)
    values = group(obs)
    assert values, obs
    for key, value in values.items():
        have = getattr(spec, key)
        assert (list(have) if isinstance(have, tuple) else have) == value, key


def test_every_model_spec_field_is_a_config_field_or_an_env_fact():
    env_facts = {"area_size", "sensor", "num_targets", "max_steps", "world_obs", "max_range"}
    in_groups = set(group("multimodal")) | set(group("image"))
    assert {f.name for f in fields(ModelSpec)} == in_groups | env_facts


@pytest.mark.parametrize("name", CONFIGS)
def test_recipe_config_composes(name):
    with initialize_config_dir(config_dir=str(RECIPES), version_base=None):
        cfg = compose(config_name=name)
    assert cfg.model.obs in ("image", "multimodal")
    assert cfg.env.grid_size >= 1 and cfg.collector.total_frames >= 1


def test_recipe_configs_write_no_shared_block_twice(tmp_path):
    """A recipe config sets only values that differ from what it composes (base.yaml, its
    groups, its parent config): a key it repeats with the inherited value would be a copy."""
    import shutil

    shutil.copytree(RECIPES, tmp_path / "recipes")
    for name in CONFIGS:
        own = OmegaConf.load(RECIPES / f"{name}.yaml")
        defaults = own.pop("defaults")
        bare = tmp_path / "recipes" / f"{name}.yaml"  # the same defaults list, no own values
        OmegaConf.save(OmegaConf.create({"defaults": defaults}), bare)
        with initialize_config_dir(config_dir=str(tmp_path / "recipes"), version_base=None):
            inherited = _flat(OmegaConf.to_container(compose(config_name=name)))
        shutil.copy(RECIPES / f"{name}.yaml", bare)
        repeated = [
            k for k, v in _flat(OmegaConf.to_container(own)).items() if inherited.get(k) == v
        ]
        assert not repeated, (name, repeated)


def _flat(tree: dict, prefix: str = "") -> dict:
    out = {}
    for k, v in tree.items():
        if isinstance(v, dict) and v:
            out.update(_flat(v, f"{prefix}{k}."))
        else:
            out[f"{prefix}{k}"] = v
    return out


def test_the_configuration_reference_page_is_the_yaml():
    from activeloc.config_reference import markdown, rows

    page = (RECIPES.parent / "docs" / "config.md").read_text()
    assert page == markdown(RECIPES), "regenerate: python -m activeloc.config_reference recipes"
    # every composed key of the TD3 configs is on the page
    listed = {
        k for line in page.splitlines() if line.startswith("| `") for k in [line[3:].split("`")[0]]
    }
    with initialize_config_dir(config_dir=str(RECIPES), version_base=None):
        for name in ("config_multimodal", "config_image"):
            flat = _flat(OmegaConf.to_container(compose(config_name=name)))
            missing = {k for k in flat if not k.startswith("hydra")} - listed
            assert not missing, (name, missing)
    assert rows("a:\n  b: 1  # one\n    # more\nc:  # block\n  # not b's\n  d: x\n") == [
        ("a.b", "1", "one more"),
        ("c.d", "x", ""),
    ]
