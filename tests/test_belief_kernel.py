"""The env's ``belief_kernel`` option: every kernel gives the torch step's rollout, bad values
and unserved sensors are refused, a failed C++ build falls back to torch with one warning, and
the option reaches the recipes' envs (``env.compile`` of older runs is retired)."""

from __future__ import annotations

import json
import os
import subprocess
import sys
import warnings
from pathlib import Path

import pytest
import torch
from hydra import compose, initialize_config_dir
from omegaconf import OmegaConf
from torchrl.envs.utils import check_env_specs

from activeloc import ActiveLocalizationEnv
from activeloc import checkpoint as C
from activeloc import evaluate as ev
from activeloc import training as T
from activeloc.belief import BELIEF_KERNELS
from activeloc.sensors import SENSORS, RangeSensor
from activeloc.training.config import problem_kwargs

ROOT = Path(__file__).resolve().parents[1]
# compile: torch.compile at the first step of each shape, about 10 s each on a 2-core CPU.
KERNELS = [pytest.param(k, marks=pytest.mark.slow) if k == "compile" else k for k in BELIEF_KERNELS]


def _rollout(kernel, sensor="bearing", batch_size=(3,), steps=6):
    env = ActiveLocalizationEnv(
        num_targets=2,
        sensor=sensor,
        grid_size=16,
        batch_size=batch_size,
        reward="belief",
        seed=1,
        belief_kernel=kernel,
    )
    torch.manual_seed(0)
    with torch.no_grad():
        return env, env.rollout(steps, break_when_any_done=False)


@pytest.mark.parametrize("batch_size", [(), (3,), (2, 3)])
@pytest.mark.parametrize("sensor", ["bearing", "range"])
@pytest.mark.parametrize("kernel", KERNELS)
def test_every_kernel_gives_the_torch_rollout(kernel, sensor, batch_size, request):
    if kernel in ("cpp", "auto"):
        request.getfixturevalue("cpp_kernel")  # built here, so auto picks it
    env, got = _rollout(kernel, sensor, batch_size)
    assert env.belief_kernel == {"auto": "cpp"}.get(kernel, kernel)
    _, want = _rollout("torch", sensor, batch_size)
    for key in ["robot_position", "target_position", "measurement"]:
        assert torch.equal(got["next", key], want["next", key])
    torch.testing.assert_close(
        got["next", "log_belief"], want["next", "log_belief"], rtol=1e-4, atol=1e-3
    )
    torch.testing.assert_close(got["next", "reward"], want["next", "reward"], rtol=1e-4, atol=1e-6)
    # Estimates are argmax cells: a near tie may flip, never by more than a cell or two.
    gap = (got["next", "target_estimate"] - want["next", "target_estimate"]).abs()
    assert (gap > 1e-5).float().mean() < 0.05
    check_env_specs(env)


def test_a_bad_kernel_is_refused_with_the_allowed_values():
    with pytest.raises(ValueError, match="belief_kernel") as err:
        ActiveLocalizationEnv(num_targets=2, grid_size=16, belief_kernel="fast")
    assert all(repr(k) in str(err.value) for k in BELIEF_KERNELS)
    with pytest.raises(ValueError, match="belief_kernel must be one of"):
        ev.EvalConfig(belief_kernel="fast")
    with pytest.raises(SystemExit) as exit_:
        ev.main(["--policy", "random", "--belief-kernel", "fast"])
    assert exit_.value.code == 2  # argparse's refusal, with the choices


class _Squashed(RangeSensor):
    """A residual the C++ kernel does not implement."""

    def squared_residual(self, field, z):
        return (field - z).tanh().square()


def test_cpp_refuses_a_sensor_it_does_not_serve_and_auto_takes_torch(monkeypatch):
    monkeypatch.setitem(SENSORS, "squashed", _Squashed)
    kw = dict(num_targets=2, sensor="squashed", grid_size=16, batch_size=(2,))
    with pytest.raises(ValueError, match="belief_kernel='cpp' serves the bearing and range"):
        ActiveLocalizationEnv(**kw, belief_kernel="cpp")
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # not a build failure: no warning
        assert ActiveLocalizationEnv(**kw, belief_kernel="auto").belief_kernel == "torch"


@pytest.mark.skipif(not torch.cuda.is_available(), reason="needs CUDA")
def test_cpp_refuses_cuda_and_auto_takes_torch_there():
    kw = dict(num_targets=2, grid_size=16, batch_size=(2,), device="cuda")
    with pytest.raises(ValueError, match="not a CPU env"):
        ActiveLocalizationEnv(**kw, belief_kernel="cpp")
    assert ActiveLocalizationEnv(**kw, belief_kernel="auto").belief_kernel == "torch"


# Run in a fresh process whose C++ build cannot succeed (see the test below).
_FAILED_BUILD = """
import json, warnings
import torch
from torch.utils import cpp_extension
from activeloc import ActiveLocalizationEnv, belief_cpu

attempts = []
build = cpp_extension.load
def counted(*args, **kwargs):
    attempts.append(1)
    return build(*args, **kwargs)
cpp_extension.load = counted

def roll(kernel):
    env = ActiveLocalizationEnv(
        num_targets=2, grid_size=16, batch_size=(3,), reward="belief", seed=1,
        belief_kernel=kernel,
    )
    torch.manual_seed(0)
    return env, env.rollout(5, break_when_any_done=False)

with warnings.catch_warnings(record=True) as caught:
    warnings.simplefilter("always")
    (a, ra), (b, rb) = roll("auto"), roll("auto")
    _, rt = roll("torch")
    try:
        roll("cpp")
        cpp = "built"
    except belief_cpu.BuildError as err:
        cpp = "BuildError: " + str(err)[:200]
built = [str(w.message) for w in caught if "C++ belief kernel" in str(w.message)]
same = all(
    torch.equal(r[k], rt[k]) for r in (ra, rb) for k in rt.keys(True, True)
) and set(ra.keys(True, True)) == set(rt.keys(True, True))
print(json.dumps({"warnings": built, "kernels": [a.belief_kernel, b.belief_kernel],
                  "same": same, "cpp": cpp, "attempts": len(attempts)}))
"""


def test_a_failed_cpp_build_is_tried_once_warns_once_and_auto_runs_the_torch_step(tmp_path):
    # CXX names the compiler torch.utils.cpp_extension calls; one that does not exist fails the
    # build, and an empty extension folder holds no earlier build to load instead.
    env = {**os.environ, "TORCH_EXTENSIONS_DIR": str(tmp_path), "CXX": "/nonexistent/c++"}
    run = subprocess.run(
        [sys.executable, "-c", _FAILED_BUILD],
        capture_output=True,
        text=True,
        env=env,
        cwd=ROOT,
        timeout=300,
    )
    assert run.returncode == 0, run.stderr[-3000:]
    out = json.loads(run.stdout.strip().splitlines()[-1])
    assert len(out["warnings"]) == 1, out["warnings"]
    assert "failed" in out["warnings"][0] and "runs in torch instead" in out["warnings"][0]
    assert out["kernels"] == ["torch", "torch"]
    assert out["same"]
    assert out["cpp"].startswith("BuildError: building the C++ belief kernel")
    assert out["attempts"] == 1  # a failed build is kept for the process, not retried per env
    assert len(out["warnings"][0]) < 2000  # the compiler's last lines, not the whole build log
    assert not list(tmp_path.rglob("*.so"))  # nothing was built


def _config(overrides=()):
    tiny = ["env.grid_size=16", "env.num_envs=2", "logger.backends=[csv]"]
    with initialize_config_dir(config_dir=str(ROOT / "recipes"), version_base=None):
        return compose(config_name="config_multimodal", overrides=[*tiny, *overrides])


def test_the_recipe_kernel_reaches_the_train_and_eval_envs_and_is_validated():
    cfg = _config(["env.belief_kernel=torch"])
    T.validate_config(cfg, obs="multimodal")
    assert T.env_kwargs(cfg)["belief_kernel"] == "torch"
    assert "belief_kernel" not in problem_kwargs(cfg)  # not an EnvParams field
    train = T.make_train_env(cfg, T.make_model_spec(cfg), "cpu")
    assert train.base_env.belief_kernel == "torch"
    evc = T.eval_config(cfg, episodes=2, seed=0, device="cpu")
    assert evc.belief_kernel == "torch" and (evc.env.num_targets, evc.env.grid_size) == (2, 16)
    assert ev.make_eval_env(evc).belief_kernel == "torch"
    assert _config().env.belief_kernel == "auto"  # the default
    with pytest.raises(T.ConfigError, match="env.belief_kernel must be one of"):
        T.validate_config(_config(["env.belief_kernel=fast"]), obs="multimodal")
    with pytest.raises(T.ConfigError, match="env.compile is no longer an option.*belief_kernel"):
        T.validate_config(_config(["+env.compile=true"]), obs="multimodal")


def _fake_checkpoint(path, config: dict):
    state = {
        "format": C.FORMAT,
        "version": C.VERSION,
        "model": {},
        "actor": {},
        "loss": {},
        "optim": {},
        "progress": {"frames": 0},
        "rng": {},
        "config": config,
    }
    C.save_checkpoint(state, path)
    return path


def test_resume_drops_an_older_runs_env_compile_with_a_warning(tmp_path):
    old = OmegaConf.to_container(_config(), resolve=True)
    del old["env"]["belief_kernel"]
    old["env"]["compile"] = True  # as a run of an earlier version saved it
    path = _fake_checkpoint(tmp_path / "old.pt", old)
    with pytest.warns(UserWarning, match=r"\['env.compile'\] are no longer options.*belief_kernel"):
        cfg, _ = C.resume_config(_config([f"resume={path}"]))
    assert "compile" not in cfg.env and cfg.env.belief_kernel == "auto"
    T.validate_config(cfg, obs="multimodal")
    assert "compile" not in T.env_kwargs(cfg)
    # An older config read directly (e.g. by benchmarks/time_to_quality.py) builds its env too.
    kw = T.env_kwargs(OmegaConf.create(old))
    assert "compile" not in kw and "belief_kernel" not in kw
    evc = T.eval_config(OmegaConf.create(old), episodes=2, seed=0, device="cpu")
    assert evc.belief_kernel == "auto"


def test_resume_takes_the_kernel_from_the_command_line(tmp_path):
    saved = OmegaConf.to_container(_config(["env.belief_kernel=cpp"]), resolve=True)
    path = _fake_checkpoint(tmp_path / "last.pt", saved)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        cfg, _ = C.resume_config(_config([f"resume={path}", "env.belief_kernel=torch"]))
    assert cfg.env.belief_kernel == "torch"  # how the step runs, like the device: run control
    assert not [w for w in caught if "keeping the checkpoint's values" in str(w.message)]
