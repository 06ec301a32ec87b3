"""benchmarks/gpu_check.py: one JSON and one log, CUDA parts skipped with a reason on a CPU."""

from __future__ import annotations

import importlib.util
import json
import sys
from pathlib import Path

import pytest
import torch

ROOT = Path(__file__).resolve().parents[1]
PARTS = ("cuda_tests", "throughput", "td3_image")


@pytest.fixture(scope="module")
def gpu_check():
    sys.path.insert(0, str(ROOT / "benchmarks"))  # gpu_check imports env_throughput from there
    try:
        spec = importlib.util.spec_from_file_location("gpu_check", ROOT / "benchmarks/gpu_check.py")
        module = importlib.util.module_from_spec(spec)
        spec.loader.exec_module(module)
        yield module
    finally:
        sys.path.remove(str(ROOT / "benchmarks"))


@pytest.mark.slow
@pytest.mark.skipif(torch.cuda.is_available(), reason="the CPU-only behaviour")
def test_quick_run_on_a_cpu_skips_every_cuda_part_with_a_reason(gpu_check, tmp_path, capsys):
    out = tmp_path / "out"
    assert gpu_check.main([str(out), "--quick"]) == 0
    assert sorted(p.name for p in out.iterdir()) == ["gpu_check.json", "gpu_check.log"]
    report = json.loads((out / "gpu_check.json").read_text())
    assert set(report) == {
        "started",
        "command",
        "quick",
        "environment",
        *PARTS,
        "goals",
        "wall_s",
    }
    assert report["quick"] is True and report["command"].endswith("--quick")
    assert report["environment"]["cuda_available"] is False
    log = (out / "gpu_check.log").read_text()
    for name in (*PARTS, "goals"):
        assert report[name]["status"] == "skipped"
        assert "CUDA is not available" in report[name]["reason"]
    for name in PARTS:
        assert f"{name}: SKIPPED: CUDA is not available" in log
    # What would have run is recorded all the same.
    bench = report["throughput"]["config"]
    assert (bench["sensor"], bench["m"], bench["G"]) == ("bearing", 4, 200)
    assert bench["rewards"] == ["error", "belief"] and bench["impls"] == ["torch", "compile"]
    assert bench["required_batches"] == [256]  # --quick
    td3 = report["td3_image"]["config"]
    assert td3["config_name"] == "config_image_paper" and "device=cuda" in td3["overrides"]
    assert "SKIPPED" in capsys.readouterr().out  # the log goes to stdout too


def test_default_plan_and_bad_flags(gpu_check):
    args = gpu_check.parse_args(["out"])
    assert args.batch == [256, 1024, 4096] and args.max_batch >= 8192
    assert (args.td3_frames - gpu_check.TD3_LEARNING_STARTS) % gpu_check.TD3_FRAMES_PER_BATCH == 0
    with pytest.raises(SystemExit):
        gpu_check.parse_args(["out", "--td3-frames", "1000"])
    with pytest.raises(SystemExit):
        gpu_check.parse_args(["out", "--steps", "0"])


def test_td3_rates_from_the_csv_log(gpu_check, tmp_path):
    # The layout TorchRL's CSVLogger writes for "train/fps": one "frames,value" line per batch.
    fps = tmp_path / "csv" / "scalars" / "train" / "fps.csv"
    fps.parent.mkdir(parents=True)
    # 2 collecting batches (the first is warm-up), then 3 updating ones (the first is warm-up).
    fps.write_text("320,900.0\n640,1000.0\n960,40.0\n1280,64.0\n1600,66.0\n")
    rates = gpu_check.td3_rates(tmp_path, frames_per_batch=320, learning_starts=960, utd=1.0)
    assert rates["batches_logged"] == 5 and rates["frames_logged"] == 1600
    assert rates["collect_frames_per_s"] == 1000.0
    assert rates["train_frames_per_s"] == 65.0
    assert rates["updates_per_batch"] == 320 and rates["updates_per_s"] == 65.0
    half = gpu_check.td3_rates(tmp_path, frames_per_batch=320, learning_starts=960, utd=0.5)
    assert half["updates_per_batch"] == 160 and half["updates_per_s"] == 32.5
    empty = gpu_check.td3_rates(tmp_path / "missing", 320, 960, 1.0)
    assert empty["batches_logged"] == 0 and empty["updates_per_s"] is None


def test_cuda_test_files_are_found_by_grep(gpu_check):
    files = gpu_check.cuda_test_files()
    assert "tests/test_planners.py" in files  # test_planners_run_on_cuda
    assert "tests/test_gym.py" not in files and "tests/test_gpu_check.py" not in files


def test_the_batch_sweep_stops_at_memory_or_the_time_budget(gpu_check, monkeypatch):
    # The sweep's own logic, with the CUDA work replaced: its Floor and variants are faked.
    class FakeFloor:
        def __init__(self, device, m, B, G, steps):
            self.B = B

        def measure(self):
            return 10.0 * self.B

    clock = {"now": 0.0}
    made = []

    def fake_variant(args, B, reward, impl, log):
        if B >= 8192:
            raise ValueError(f"batch_size=({B},) needs about 31.00 GiB for the beliefs")
        clock["now"] += 1.0 + B / 1024  # 1 s of first call, the rest grows with B
        made.append((B, reward, impl))
        return {"B": B, "reward": reward, "impl": impl, "rate": 5.0 * B, "first_call_s": 1.0}

    monkeypatch.setattr(gpu_check.torch.cuda, "is_available", lambda: True)
    monkeypatch.setattr(gpu_check.time, "perf_counter", lambda: clock["now"])
    monkeypatch.setattr(gpu_check, "Floor", FakeFloor)
    monkeypatch.setattr(gpu_check, "measure_variant", fake_variant)
    monkeypatch.setattr(gpu_check, "_free", lambda: None)
    log = lambda text="": None  # noqa: E731

    args = gpu_check.parse_args(["out"])
    result = gpu_check.run_throughput(args, log)
    assert result["status"] == "ok" and result["stopped"].startswith("memory at B = 8192")
    assert sorted({r["B"] for r in result["rows"]}) == [256, 1024, 4096]
    assert len(made) == 12 and {r["x_floor"] for r in result["rows"]} == {0.5}
    assert result["largest_batch"] == 4096  # the floor fitted at 8192 too, the env did not
    assert set(result["floor"]) == {"256", "1024", "4096", "8192"}

    # B = 1024 took 4 x (1 + 1) s; B = 4096 would take about 4 x 1 + 4 x 4 = 20 s more.
    clock["now"], made[:] = 0.0, []
    args = gpu_check.parse_args(["out", "--bench-budget-s", "25"])
    result = gpu_check.run_throughput(args, log)
    assert result["stopped"].startswith("time budget: B = 4096")
    assert sorted({r["B"] for r in result["rows"]}) == [256, 1024]
