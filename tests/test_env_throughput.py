"""benchmarks/env_throughput.py on a tiny case: every reference and impl gets a row whose ratios
are its own rate over the references' (the figures themselves are not checked)."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
ARGS = (
    "--batch 2 --targets 1 --sensor bearing --device cpu --impl default eager --steps 1 "
    "--repeats 1 --threads 1 --grid 16"
).split()


def _number(cell: str) -> float:
    return float(cell.replace(",", ""))


def test_a_tiny_case_prints_each_reference_and_impl_with_its_ratios():
    out = subprocess.run(
        [sys.executable, str(ROOT / "benchmarks" / "env_throughput.py"), *ARGS],
        env={**os.environ, "PYTHONPATH": str(ROOT)},
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert out.returncode == 0, out.stderr[-3000:]
    lines = out.stdout.splitlines()
    assert "G = 16, 1 steps x 1 repeats" in lines[0]
    header = lines[1].split()
    assert header[:6] == ["device", "sensor", "m", "B", "reward", "impl"]
    rows = {}
    for line in lines[2:]:
        cells = line.split()
        rows[cells[5]] = dict(zip(["steps/s", "x_authors", "x_numpy"], cells[6:9], strict=True))
    assert set(rows) == {"authors", "numpy", "floor", "default", "eager"}
    authors, numpy = _number(rows["authors"]["steps/s"]), _number(rows["numpy"]["steps/s"])
    assert _number(rows["authors"]["x_authors"]) == 1.0
    assert _number(rows["numpy"]["x_numpy"]) == 1.0
    for impl, row in rows.items():
        rate = _number(row["steps/s"])
        assert rate > 0, impl
        assert _number(row["x_authors"]) == pytest.approx(rate / authors, rel=0.06, abs=0.06)
        assert _number(row["x_numpy"]) == pytest.approx(rate / numpy, rel=0.06, abs=0.06)
