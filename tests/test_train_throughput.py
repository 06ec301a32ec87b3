"""benchmarks/train_throughput.py on a toy config: its interleaved mode builds every impl,
times their batches in turn and reports per-phase figures (no speed is asserted)."""

import torch
from test_recipes import benchmark

TOY = [
    "env.grid_size=16",
    "env.num_envs=2",
    "collector.frames_per_batch=20",
    "optim.batch_size=8",
    "optim.utd_ratio=0.5",
    "model.hidden=[16,16]",
    "replay_buffer.size=1000",
]


def test_interleaved_runs_report_every_impl_and_phase():
    tt = benchmark("train_throughput")
    out = tt.run_interleaved(
        "multimodal", ["eager", "eager@optim.batch_size=4"], TOY, n_batches=2, warmup=2
    )
    assert list(out) == ["eager", "eager@optim.batch_size=4"]
    for r in out.values():
        assert set(r["ms"]) == set(tt.PHASES) and r["fps"] > 0
        assert r["updates_per_batch"] == 10  # utd 0.5 of 20 frames
        assert abs(sum(r["share"].values()) - 1) < 1e-9
        assert r["ms"]["update"] > 0 and r["ms"]["collect"] > 0


def test_an_impls_own_num_threads_applies_to_its_batches_alone():
    tt = benchmark("train_throughput")
    before = torch.get_num_threads()
    torch.set_num_threads(1)
    try:
        out = tt.run_interleaved(
            "multimodal", ["eager@num_threads=2", "eager"], TOY, n_batches=2, warmup=1
        )
        assert out["eager@num_threads=2"]["threads"] == 2
        assert out["eager"]["threads"] == 1  # the caller's count, though built after the other
        assert torch.get_num_threads() == 1  # given back after the run
    finally:
        torch.set_num_threads(before)
