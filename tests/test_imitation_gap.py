"""benchmarks/imitation_gap.py: an actor's headings against a planner's, on the planner's states."""

from __future__ import annotations

import json

import pytest
from test_checkpoint import actor_checkpoint
from test_recipes import benchmark

from activeloc.checkpoint import save_checkpoint
from activeloc.env import ActiveLocalizationEnv
from activeloc.models import ModelSpec
from activeloc.planners import make_planner


def test_the_planner_against_itself_has_no_gap_and_no_regret():
    gap = benchmark("imitation_gap")
    env = ActiveLocalizationEnv(
        num_targets=2, sensor="range", grid_size=16, max_steps=8, batch_size=(3,), seed=0
    )
    planner = make_planner("greedy-local", env)
    rows = gap.measure(env, planner, planner, phases=(2, 5))
    assert [r["steps"] for r in rows] == ["1-2", "3-5", "6-8"]
    for r in rows:
        assert r["mean_deg"] == pytest.approx(0.0, abs=1e-4) and r["over_45"] == 0.0
        assert r["regret_mean"] == pytest.approx(0.0, abs=1e-6)


@pytest.mark.parametrize(
    "phases, drive", [((5, 2), "planner"), ((0, 4), "planner"), ((2, 8), "planner"), ((2,), "x")]
)
def test_bad_phases_or_drive_are_refused(phases, drive):
    gap = benchmark("imitation_gap")
    env = ActiveLocalizationEnv(
        num_targets=2, sensor="range", grid_size=16, max_steps=8, batch_size=(2,), seed=0
    )
    planner = make_planner("greedy-local", env)
    with pytest.raises(ValueError, match="phases" if drive == "planner" else "drive"):
        gap.measure(env, planner, planner, phases=phases, drive=drive)


def test_a_checkpoint_runs_on_its_own_env(tmp_path, capsys):
    spec = ModelSpec(
        obs="multimodal", sensor="range", num_targets=2, hidden=(16, 16), belief_stats=True
    )
    state = actor_checkpoint(spec)[0]
    state["config"] = {
        "env": {
            "num_targets": 2,
            "sensor": "range",
            "grid_size": 16,
            "max_steps": 50,
            "target_motion": "brownian",
            "reward": "info_gain",
            "num_envs": 4,
            "compile": False,
            "extra": {},
        }
    }
    ckpt = save_checkpoint(state, tmp_path / "last.pt")
    out = tmp_path / "rows.json"
    gap = benchmark("imitation_gap")
    assert gap.main(["--checkpoint", str(ckpt), "--episodes", "3", "--json", str(out)]) == 0
    rows = json.loads(out.read_text())
    assert [r["steps"] for r in rows] == ["1-5", "6-15", "16-50"]
    for r in rows:  # an untrained actor: a heading gap, and never a negative regret
        assert 0 <= r["over_90"] <= r["over_45"] <= 1 and r["mean_deg"] > 0
        assert r["regret_median"] >= 0 and r["regret_mean"] >= 0
    assert "range, m = 2, brownian, 16 x 16" in capsys.readouterr().out
