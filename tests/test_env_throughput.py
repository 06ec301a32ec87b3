"""benchmarks/env_throughput.py on tiny cases: every reference and impl gets a row whose ratios
are its own rate over the references', the load lines frame the run, and the headline is printed
or refused by the load (the load source is replaced; the figures themselves are not checked)."""

from __future__ import annotations

import importlib.util
import os
import re
from pathlib import Path

import pytest
import torch

ROOT = Path(__file__).resolve().parents[1]
TINY = {"device": "cpu", "sensor": "bearing", "m": 2, "B": 2, "G": 16}
ARGS = "--batch 2 --targets 2 --sensor bearing --grid 16 --steps 1 --repeats 1".split()


@pytest.fixture
def bench(monkeypatch):
    spec = importlib.util.spec_from_file_location(
        "env_throughput_under_test", ROOT / "benchmarks" / "env_throughput.py"
    )
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    monkeypatch.setattr(module, "HEADLINE", TINY)  # the tiny case stands in for the headline
    threads = torch.get_num_threads()
    yield module
    assert torch.get_num_threads() == threads  # main() restores the thread count


def _number(cell: str) -> float:
    return float(cell.replace(",", ""))


def _tables(lines: list[str]) -> dict[int, dict]:
    """{torch threads: {(impl, reward): cells}} from the printed tables."""
    tables, rows = {}, None
    for line in lines:
        if m := re.fullmatch(r"torch threads (\d+):", line):
            rows = tables[int(m[1])] = {}
        elif rows is not None and line.split()[:1] == ["cpu"]:
            cells = line.split()
            names = ["rate", "x_authors", "x_numpy", "x_floor", "x_copy"]
            rows[(cells[5], cells[4])] = dict(zip(names, cells[6:11], strict=False))
    return tables


def _run(bench, monkeypatch, capsys, load: float, *extra: str) -> list[str]:
    monkeypatch.setattr(bench, "_load", lambda: load)
    assert bench.main([*ARGS, *extra]) == 0
    return capsys.readouterr().out.splitlines()


def test_a_tiny_case_prints_every_row_the_load_and_the_headline(bench, monkeypatch, capsys):
    lines = _run(bench, monkeypatch, capsys, 0.0, "--threads", "1", "--impl", "auto", "torch")
    assert "G = 16, 1 steps x 1 repeats" in lines[0]
    cores = os.cpu_count()
    assert lines[1] == f"load at start: 0.00 (1-minute average), {cores} cores"
    assert f"load at end: 0.00 (1-minute average), {cores} cores" in lines
    header = lines[lines.index("torch threads 1:") + 1].split()
    assert header[:6] == ["device", "sensor", "m", "B", "reward", "impl"]
    assert "/ copy" in " ".join(header)
    rows = _tables(lines)[1]
    auto = next(impl for impl, _ in rows if impl.startswith("auto->"))
    assert auto in ("auto->cpp", "auto->torch")
    # The headline case adds the error reward to every impl.
    assert set(rows) == {
        ("authors", "-"),
        ("numpy", "belief"),
        ("floor", "-"),
        ("copy", "-"),
        *((impl, reward) for impl in (auto, "torch") for reward in ("belief", "error")),
    }
    rate = {key: _number(row["rate"]) for key, row in rows.items()}
    authors, floor, copy = rate[("authors", "-")], rate[("floor", "-")], rate[("copy", "-")]
    assert _number(rows[("floor", "-")]["x_floor"]) == 1.0
    assert _number(rows[("copy", "-")]["x_copy"]) == 1.0
    for key, row in rows.items():
        assert rate[key] > 0, key
        assert _number(row["x_authors"]) == pytest.approx(rate[key] / authors, rel=0.06, abs=0.06)
        if key[0] not in ("authors", "numpy"):
            assert _number(row["x_floor"]) == pytest.approx(rate[key] / floor, rel=0.01, abs=2e-3)
            assert _number(row["x_copy"]) == pytest.approx(rate[key] / copy, rel=0.01, abs=2e-3)
    headline = [line for line in lines if line.startswith("headline")]
    assert len(headline) == 2  # one per reward, after the table
    assert lines.index(headline[0]) > lines.index(
        f"load at end: 0.00 (1-minute average), {cores} cores"
    )
    for line, reward in zip(headline, ("belief", "error"), strict=True):
        row = rows[(auto, reward)]
        assert f"torch threads 1), {reward} reward: {auto} {row['rate']} env-steps/s" in line
        assert (
            f"= {row['x_authors']}x authors, {row['x_floor']} / floor, {row['x_copy']} / copy"
            in line
        )


def test_the_headline_is_refused_under_load(bench, monkeypatch, capsys):
    cores = os.cpu_count()
    lines = _run(
        bench, monkeypatch, capsys, cores + 0.5, "--impl", "auto", "--threads-list", "1", "2"
    )
    tables = _tables(lines)
    assert set(tables) == {1, 2}  # the whole table once per thread count
    for rows in tables.values():
        assert {impl for impl, _ in rows} >= {"authors", "numpy", "floor", "copy"}
    assert f"load at start: {cores + 0.5:.2f} (1-minute average), {cores} cores" in lines
    headline = [line for line in lines if line.startswith("headline")]
    assert len(headline) == 1
    assert "not reported" in headline[0] and f"above the {cores} cores" in headline[0]
    assert "x authors read 3x too high" in headline[0] and "env-steps/s" not in headline[0]


def test_the_switch_point_is_where_cpp_wins_at_every_larger_size(bench):
    def rows(*pairs):
        return [{"cells": c, "ratio": r} for c, r in pairs]

    assert bench.switch_point(rows((10, 0.9), (100, 1.1), (1000, 1.5))) == 100
    assert bench.switch_point(rows((10, 1.2), (100, 0.9), (1000, 1.5))) == 1000
    assert bench.switch_point(rows((10, 1.2), (100, 1.1), (1000, 1.5))) == 10
    assert bench.switch_point(rows((10, 1.2), (1000, 0.8))) is None
    # Two sizes with the same cells: both must win.
    assert bench.switch_point(rows((10, 1.2), (100, 1.1), (100, 0.9), (1000, 2.0))) == 1000


def test_kernel_sizes_times_cpp_against_torch_per_size(bench, monkeypatch, capsys):
    from activeloc import belief_cpu

    if not belief_cpu.available():
        pytest.skip("the C++ kernel cannot be built here")
    sizes = {"sensor": ("bearing", "range"), "m": (1,), "G": (8,), "B": (1, 2, 4)}
    monkeypatch.setattr(bench, "KERNEL_SIZES", sizes)
    monkeypatch.setattr(bench, "KERNEL_MAX_CELLS", 128)  # B = 4 (256 cells) is left out
    monkeypatch.setattr(bench, "KERNEL_REPEATS", 1)
    lines = _run(bench, monkeypatch, capsys, 0.0, "--kernel-sizes", "--threads", "1")
    start = lines.index(next(line for line in lines if line.startswith("torch threads 1:")))
    assert lines[start + 1].split() == [
        "sensor",
        "m",
        "G",
        "B",
        "cells",
        "cpp",
        "torch",
        "cpp/torch",
    ]
    table = [line.split() for line in lines[start + 2 : start + 6]]
    assert [row[:5] for row in table] == [
        [s, "1", "8", str(b), str(64 * b)] for s in ("bearing", "range") for b in (1, 2)
    ]
    for row in table:
        cpp, torch_rate, ratio = map(_number, row[5:])
        assert cpp > 0 and torch_rate > 0
        assert ratio == pytest.approx(cpp / torch_rate, rel=0.01, abs=0.01)
    summary = [line for line in lines if line.startswith("cpp faster at every larger size")]
    assert [line.split(",")[1].split(":")[0].strip() for line in summary] == [
        "bearing",
        "range",
        "both sensors",
    ]
    assert any(line.startswith("auto picks cpp at every size") for line in lines)
    assert any(line.startswith("load at end:") for line in lines)


def test_env_options_reach_every_row_and_hold_back_the_headline(bench, monkeypatch, capsys):
    made = []
    real = bench.ActiveLocalizationEnv

    def recording(*args, **kwargs):
        made.append(kwargs)
        return real(*args, **kwargs)

    monkeypatch.setattr(bench, "ActiveLocalizationEnv", recording)
    env = ["--env", "belief_statistics=True", "target_motion=brownian", "predict=True"]
    lines = _run(bench, monkeypatch, capsys, 0.0, "--threads", "1", "--impl", "auto", *env)
    with_options = [k for k in made if "predict" in k]
    empty = [k for k in made if "predict" not in k]  # the same case without the options
    assert with_options and all(
        (k["belief_statistics"], k["target_motion"], k["predict"]) == (True, "brownian", True)
        for k in with_options
    )
    assert len(empty) == len(with_options) and all(k["belief_kernel"] == "auto" for k in empty)
    assert "env belief_statistics=True target_motion='brownian' predict=True" in lines[0]
    ratios = [line for line in lines if "x the empty world's" in line]
    assert len(ratios) == len(with_options) and all("one reset of the batch" in r for r in ratios)
    assert any(line.startswith("headline") and "not reported for an env" in line for line in lines)
    with pytest.raises(SystemExit):
        bench.parse_args(["--env", "no_value"])
