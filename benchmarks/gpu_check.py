"""GPU readiness in one call: CUDA tests, CUDA throughput with a host-device copy check, TD3 image.

    python benchmarks/gpu_check.py OUT            # under 8 minutes on an H100
    python benchmarks/gpu_check.py OUT --quick    # smallest settings (a CPU-only machine: seconds)

Writes ``OUT/gpu_check.json`` (every figure and status) and ``OUT/gpu_check.log`` (what was run,
with the output of the test and recipe subprocesses). Three parts, each ``ok``, ``failed``,
``error`` (it crashed; traceback in the log) or ``skipped`` with a reason:

1. ``cuda_tests``: pytest ``-k cuda`` on the test files under ``tests/`` that mention CUDA.
2. ``throughput``: the CUDA rows of ``benchmarks/env_throughput.py`` (its ``Ours`` and
   ``Floor``), bearing, m = 4, G = 200, rewards ``error`` and ``belief``, the belief kernels
   ``torch`` and ``compile`` (the env's ``belief_kernel``; ``kernel`` in a row is the one that
   ran, ``torch`` where compiling failed), for B = 256, 1024, 4096 and then doubling up to
   ``--max-batch`` (16384) until the env's memory check refuses a batch, the GPU runs out of
   memory or the next B would end past ``--bench-budget-s`` (checked before every B, the first
   three included). Each variant is built alone (the others freed), so the largest B is the one
   a single env fits. Each row gives env-steps/s, its ratio to the floor (``x_floor``: an
   in-place add over a tensor of the beliefs' size) and the memory bandwidth it uses: a step
   reads and writes the belief, ``2 * 4 * m * G**2`` bytes per env-step (1.28 MB here), so
   ``bandwidth_gbps`` is env-steps/s times that, ``of_copy`` its fraction of the device-to-device
   copy bandwidth measured in the same run (``y.copy_(x)`` over 1 GiB, read plus write) and
   ``of_nominal`` its fraction of the datasheet peak where the device is one of
   :data:`NOMINAL_BANDWIDTH_GBPS` (else None). After timing, a few steady-state steps run (a) under
   ``torch.cuda.set_sync_debug_mode("error")``, which raises at the first operation that waits
   for the GPU (``.item()``, ``if tensor:``, a copy to the host, ...), and (b) under
   ``torch.profiler``, counting ``Memcpy HtoD`` / ``Memcpy DtoH`` events and ``.item()`` calls.
3. ``td3_image``: ``recipes/td3_image.py --config-name config_image_paper`` (ResNet-34, 200 x 200
   grid, 64 px image, 32 envs, batch 100, one update per frame) on ``cuda`` for ``--td3-frames``
   frames with the evaluation cut to one episode, in a temporary run folder. frames/s come from
   the run's CSV log (``train/fps`` per collector batch: collection-only batches, and updating
   batches whose time includes their collection), updates/s from the updating batches, checked
   against the update count in the final checkpoint.

``goals`` in the JSON checks issue 11's targets: >= 1,000,000 env-steps/s at B = 4096 and no
host-device copy or synchronization inside the step. On a machine without CUDA every part is
skipped with that reason and the exit status is 0; otherwise it is 1 if a part failed or
crashed (goals not met do not change it).
"""

from __future__ import annotations

import argparse
import contextlib
import datetime as dt
import gc
import json
import os
import platform
import re
import statistics
import subprocess
import sys
import tempfile
import time
import traceback
import warnings
import xml.etree.ElementTree as ET
from pathlib import Path

import torch
from env_throughput import Floor, Ours  # benchmarks/ is sys.path[0] when run as a script

import activeloc

ROOT = Path(__file__).resolve().parents[1]
# The subprocesses import the same activeloc as this process (a worktree, not the installed one).
SOURCE_ROOT = Path(activeloc.__file__).resolve().parents[1]
GOAL_RATE, GOAL_BATCH = 1_000_000, 4096
# The paper config's frames_per_batch (32 envs x 10 steps). The buffer reaches learning_starts
# in the third batch, so two batches only collect; the medians leave out the first batch of each
# kind, so a run needs at least five.
TD3_FRAMES_PER_BATCH, TD3_LEARNING_STARTS = 320, 960
TD3_UTD = 1.0  # the paper config's one update per frame, pinned: updates/s depend on it
TD3_MIN_FRAMES = TD3_LEARNING_STARTS + 2 * TD3_FRAMES_PER_BATCH
SENSOR, TARGETS, GRID = "bearing", 4, 200
REWARDS, IMPLS = ("error", "belief"), ("torch", "compile")
BYTES_PER_ENV_STEP = 2 * 4 * TARGETS * GRID**2  # one read and one write of a float32 belief
# Datasheet memory bandwidth (GB/s, 1e9 bytes) of the devices this check knows, by a piece of
# torch.cuda.get_device_name(), matched in this order (case-insensitive, at the start of a word:
# :func:`nominal_bandwidth`), from NVIDIA's datasheets: H200, H100
# (SXM5 80GB HBM3, NVL 94GB, PCIe 80GB HBM2e) and A100 (80GB SXM4 / PCIe, 40GB) datasheets.
NOMINAL_BANDWIDTH_GBPS = {
    "H200": 4800.0,
    "H100 NVL": 3900.0,
    "H100 PCIe": 2000.0,
    "H100 80GB HBM3": 3350.0,
    "H100 SXM": 3350.0,
    "A100-SXM4-80GB": 2039.0,
    "A100 80GB PCIe": 1935.0,
    "A100-SXM4-40GB": 1555.0,
    "A100-PCIE-40GB": 1555.0,
}
COPY_BYTES = 2**30  # the tensor of the copy-bandwidth measurement
NO_CUDA = "CUDA is not available on this machine (torch.cuda.is_available() is False)"


class Log:
    """Lines to stdout and to the log file, flushed at once (a killed run keeps its log)."""

    def __init__(self, path: Path):
        self.file = open(path, "w")  # noqa: SIM115 - closed in main()

    def __call__(self, text: str = "") -> None:
        stamp = dt.datetime.now().strftime("%H:%M:%S")
        for line in str(text).splitlines() or [""]:
            print(f"[{stamp}] {line}", flush=True)
            self.file.write(f"[{stamp}] {line}\n")
        self.file.flush()

    def block(self, title: str, text: str) -> None:
        """A subprocess's output, verbatim, between markers."""
        self.file.write(f"----- {title} -----\n{text.rstrip()}\n----- end of {title} -----\n")
        self.file.flush()


def _skipped(reason: str, log: Log, part: str) -> dict:
    log(f"{part}: SKIPPED: {reason}")
    return {"status": "skipped", "reason": reason}


def _subprocess_env() -> dict:
    path = os.pathsep.join(filter(None, [str(SOURCE_ROOT), os.environ.get("PYTHONPATH")]))
    return {**os.environ, "PYTHONPATH": path}


# ------------------------------------------------------------------------------ 1. CUDA tests
def cuda_test_files() -> list[str]:
    """Test files (relative to the repository) whose text mentions CUDA, this script's aside."""
    files = sorted((ROOT / "tests").glob("test_*.py"))
    return [
        str(f.relative_to(ROOT))
        for f in files
        if f.name != "test_gpu_check.py" and "cuda" in f.read_text().lower()
    ]


def run_cuda_tests(args, log: Log) -> dict:
    if not torch.cuda.is_available():
        return _skipped(NO_CUDA, log, "cuda_tests")
    files = cuda_test_files()
    if not files:
        return {"status": "failed", "reason": "no test file under tests/ mentions cuda"}
    with tempfile.TemporaryDirectory() as tmp:
        junit = Path(tmp) / "junit.xml"
        cmd = [sys.executable, "-m", "pytest", "-q", "-rs", "-k", "cuda", *files]
        cmd += [f"--junitxml={junit}", "-p", "no:cacheprovider"]
        log(f"cuda_tests: {' '.join(cmd[2:])}")
        start = time.perf_counter()
        try:
            out = subprocess.run(
                cmd,
                cwd=ROOT,
                env=_subprocess_env(),
                stdin=subprocess.DEVNULL,
                capture_output=True,
                text=True,
                timeout=args.tests_timeout_s,
            )
        except subprocess.TimeoutExpired as err:
            log.block("pytest (timed out)", (err.stdout or b"").decode(errors="replace"))
            return {"status": "failed", "reason": f"timed out after {args.tests_timeout_s} s"}
        log.block("pytest", out.stdout + out.stderr)
        counts = {"tests": 0, "failures": 0, "errors": 0, "skipped": 0}
        if junit.is_file():
            suite = ET.parse(junit).getroot()
            suite = suite if suite.tag == "testsuite" else suite.find("testsuite")
            counts = {k: int(suite.get(k, 0)) for k in counts}
    result = {
        "files": files,
        "returncode": out.returncode,
        "wall_s": round(time.perf_counter() - start, 1),
        "passed": counts["tests"] - counts["failures"] - counts["errors"] - counts["skipped"],
        "failed": counts["failures"] + counts["errors"],
        "skipped": counts["skipped"],
    }
    ok = out.returncode == 0 and result["failed"] == 0 and result["passed"] > 0
    result["status"] = "ok" if ok else "failed"
    if result["passed"] == 0 and out.returncode in (0, 5):
        result["reason"] = "no CUDA test ran (all deselected or skipped)"
    log(
        f"cuda_tests: {result['status']}: {result['passed']} passed, {result['failed']} failed, "
        f"{result['skipped']} skipped in {result['wall_s']} s"
    )
    return result


# ------------------------------------------------------------------------------ 2. throughput
def _fresh_episode(bench: Ours, steps: int) -> None:
    """Room for ``steps`` more steps in the current episode (resets stay outside the check)."""
    if bench.t + steps > bench.env.params.max_steps:
        bench.td, bench.t = bench.env.reset(), 0
        bench._advance(2)


def _where(err: BaseException) -> str:
    """The innermost frames of ``err`` outside torch itself: where the sync was asked for."""
    frames = [f for f in traceback.extract_tb(err.__traceback__) if "/torch/" not in f.filename]
    return " <- ".join(f"{Path(f.filename).name}:{f.lineno} {f.name}" for f in frames[::-1][:4])


def host_device_check(bench: Ours, steps: int) -> dict:
    """Steady-state steps under the sync debug mode, then under the profiler (memcpy events).

    The debug mode stops at the first synchronizing call (reported with where it came from);
    the profiler counts every copy. ``clean`` is True only when both found nothing.
    """
    result = {"steps": steps}
    try:
        result["sync"] = _sync_debug_steps(bench, steps)
    except Exception as err:  # the check itself failed: say so, do not call the step clean
        result["sync"] = f"check failed: {err!r}"
    try:
        result.update(_profiled_steps(bench, steps))
    except Exception as err:
        result["profiler"] = f"check failed: {err!r}"
    counts = [result.get(k) for k in ("memcpy_htod", "memcpy_dtoh", "item_calls")]
    result["clean"] = result["sync"] == "none" and counts == [0, 0, 0]
    return result


def _sync_debug_steps(bench: Ours, steps: int) -> str:
    _fresh_episode(bench, steps)
    torch.cuda.synchronize()
    previous = torch.cuda.get_sync_debug_mode()
    torch.cuda.set_sync_debug_mode("error")
    try:
        bench._advance(steps)
        found = "none"
    except RuntimeError as err:
        found = f"{str(err).splitlines()[0]} at {_where(err)}"
        bench.td, bench.t = bench.env.reset(), 0  # the interrupted step left no usable state
    finally:
        torch.cuda.set_sync_debug_mode(previous)
        torch.cuda.synchronize()
    return found


def _profiled_steps(bench: Ours, steps: int) -> dict:
    _fresh_episode(bench, steps)
    torch.cuda.synchronize()
    activities = [torch.profiler.ProfilerActivity.CPU, torch.profiler.ProfilerActivity.CUDA]
    with torch.profiler.profile(activities=activities) as prof:
        bench._advance(steps)
    counts = {"Memcpy HtoD": 0, "Memcpy DtoH": 0, "aten::_local_scalar_dense": 0}
    for event in prof.key_averages():
        for name in counts:
            if name in event.key:
                counts[name] += event.count
    return {
        "memcpy_htod": counts["Memcpy HtoD"],
        "memcpy_dtoh": counts["Memcpy DtoH"],
        "item_calls": counts["aten::_local_scalar_dense"],  # .item(), bool(tensor), ...
    }


def _free() -> None:
    gc.collect()
    torch.cuda.empty_cache()


def _out_of_memory(err: BaseException) -> bool:
    # The env refuses a batch its beliefs cannot fit (ValueError naming the GiB) before
    # allocating; the allocator raises OutOfMemoryError when the estimate was too optimistic.
    return isinstance(err, torch.cuda.OutOfMemoryError) or (
        isinstance(err, ValueError) and "GiB" in str(err)
    )


def measure_variant(args, B: int, reward: str, impl: str, log: Log) -> dict:
    row = {"B": B, "reward": reward, "impl": impl}
    torch.compiler.reset()  # compile time and recompile limits per variant, as env_throughput
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        bench = Ours("cuda", SENSOR, TARGETS, B, GRID, reward, impl, args.steps)
        rates = [bench.measure() for _ in range(args.repeats)]
    # The compile kernel falls back to the torch step with a warning: the row says which ran.
    row["kernel"] = bench.env.belief_kernel
    row["warnings"] = sorted({str(w.message).splitlines()[0] for w in caught})[:5]
    row["rate"] = statistics.median(rates)
    row["spread"] = (max(rates) - min(rates)) / row["rate"]
    row["first_call_s"] = bench.first_call
    row["host_device"] = host_device_check(bench, args.check_steps)
    del bench
    _free()
    hd = row["host_device"]
    log(
        f"  B={B:>6} {reward:>6} {impl:>8} (ran {row['kernel']}): {row['rate']:>12,.0f} "
        f"env-steps/s (spread {row['spread']:.0%}, first call {row['first_call_s']:.1f} s); sync: "
        f"{hd['sync']}; memcpy HtoD {hd['memcpy_htod']}, DtoH {hd['memcpy_dtoh']}, "
        f".item() {hd['item_calls']} in {hd['steps']} steps"
        + (f"; warnings: {row['warnings']}" if row["warnings"] else "")
    )
    return row


def nominal_bandwidth(device_name: str) -> float | None:
    """The datasheet bandwidth (GB/s) of ``device_name`` from :data:`NOMINAL_BANDWIDTH_GBPS`."""
    name = device_name.lower()
    for key, gbps in NOMINAL_BANDWIDTH_GBPS.items():
        # A key starts a word: "H200" is not the GH200's (another memory, another figure).
        if re.search(r"(?<![a-z0-9])" + re.escape(key.lower()), name):
            return gbps
    return None


def copy_bandwidth(nbytes: int = COPY_BYTES, repeats: int = 20) -> float:
    """Device-to-device copy bandwidth in GB/s: ``y.copy_(x)`` over ``nbytes``, timed with CUDA
    events, counting the read and the write (2 * nbytes per copy); the best of three rounds."""
    x = torch.ones(nbytes // 4, device="cuda")
    y = torch.empty_like(x)
    y.copy_(x)
    best = 0.0
    for _ in range(3):
        begin, end = torch.cuda.Event(enable_timing=True), torch.cuda.Event(enable_timing=True)
        begin.record()
        for _ in range(repeats):
            y.copy_(x)
        end.record()
        end.synchronize()
        best = max(best, 2 * nbytes * repeats / (begin.elapsed_time(end) / 1e3) / 1e9)
    del x, y
    _free()
    return best


def _bandwidth(rate: float, reference: dict) -> dict:
    """The bandwidth of ``rate`` env-steps/s and its fractions of the copy and nominal peaks."""
    gbps = rate * BYTES_PER_ENV_STEP / 1e9
    copy, nominal = reference.get("copy_gbps"), reference.get("nominal_gbps")
    return {
        "bandwidth_gbps": gbps,
        "of_copy": gbps / copy if copy else None,
        "of_nominal": gbps / nominal if nominal else None,
    }


def _fraction(value: float | None) -> str:
    return "n/a" if value is None else f"{value:.0%}"


def run_throughput(args, log: Log) -> dict:
    config = {
        "sensor": SENSOR,
        "m": TARGETS,
        "G": GRID,
        "rewards": list(REWARDS),
        "impls": list(IMPLS),
        "steps": args.steps,
        "repeats": args.repeats,
        "check_steps": args.check_steps,
        "required_batches": list(args.batch),
        "max_batch": args.max_batch,
        "budget_s": args.bench_budget_s,
        "bytes_per_env_step": BYTES_PER_ENV_STEP,
    }
    if not torch.cuda.is_available():
        return {**_skipped(NO_CUDA, log, "throughput"), "config": config}
    log(f"throughput: {SENSOR}, m = {TARGETS}, G = {GRID}, {args.steps} steps x {args.repeats}")
    reference = {"device": None, "nominal_gbps": None, "copy_gbps": None}
    try:
        reference["device"] = torch.cuda.get_device_name()
        reference["nominal_gbps"] = nominal_bandwidth(reference["device"])
        reference["copy_gbps"] = copy_bandwidth()
    except Exception as err:  # the fractions are then left out, the rates are still measured
        reference["error"] = f"bandwidth reference failed: {err!r}"
        with contextlib.suppress(Exception):
            _free()
    log(
        f"throughput: {reference['device']}: device-to-device copy "
        f"{reference['copy_gbps'] or 0:,.0f} GB/s (read + write), nominal "
        f"{reference['nominal_gbps'] or 'unknown'} GB/s; a step moves {BYTES_PER_ENV_STEP:,} "
        f"bytes per env" + (f"; {reference['error']}" if "error" in reference else "")
    )
    plan = list(args.batch)
    while plan[-1] * 2 <= args.max_batch:
        plan.append(plan[-1] * 2)
    rows, floors, stopped = [], {}, f"reached --max-batch {args.max_batch}"
    start, last = time.perf_counter(), None
    for B in plan:
        elapsed = time.perf_counter() - start
        # The first calls (compiling, for the compiled variants) cost about the same at any B;
        # the rest of a batch's time grows with B.
        estimate = 0.0 if last is None else last[1] + last[2] * B / last[0]
        if elapsed + estimate > args.bench_budget_s:
            stopped = f"time budget: B = {B} would end near {elapsed + estimate:.0f} s"
            break
        t0 = time.perf_counter()
        try:
            floor = Floor("cuda", TARGETS, B, GRID, args.steps)
            floors[B] = statistics.median(floor.measure() for _ in range(args.repeats))
            del floor
            _free()
            for reward in REWARDS:
                for impl in IMPLS:
                    row = measure_variant(args, B, reward, impl, log)
                    row["x_floor"] = row["rate"] / floors[B]
                    row.update(_bandwidth(row["rate"], reference))
                    log(
                        f"  B={B:>6} {reward:>6} {impl:>8}: {row['x_floor']:.2f} x floor, "
                        f"{row['bandwidth_gbps']:,.0f} GB/s = {_fraction(row['of_copy'])} of "
                        f"the copy, {_fraction(row['of_nominal'])} of nominal"
                    )
                    rows.append(row)
        except Exception as err:
            if not _out_of_memory(err):
                raise
            stopped = f"memory at B = {B}: {str(err).splitlines()[0]}"
            break  # the failed variant is freed below, once the exception no longer holds it
        took = time.perf_counter() - t0
        floor_bw = _bandwidth(floors[B], reference)
        log(
            f"  B={B:>6} floor: {floors[B]:>12,.0f} ({floor_bw['bandwidth_gbps']:,.0f} GB/s = "
            f"{_fraction(floor_bw['of_copy'])} of the copy; B done in {took:.0f} s)"
        )
        first_calls = sum(r["first_call_s"] for r in rows if r["B"] == B)
        last = (B, first_calls, max(0.0, took - first_calls))
    _free()
    log(f"throughput: stopped: {stopped}")
    log("throughput:      B  reward  kernel   env-steps/s  x floor    GB/s  of copy  of nominal")
    for r in rows:
        log(
            f"throughput: {r['B']:>6}  {r['reward']:>6}  {r.get('kernel', r['impl']):>7}  "
            f"{r['rate']:>12,.0f}  {r['x_floor']:>7.2f}  {r['bandwidth_gbps']:>6,.0f}  "
            f"{_fraction(r['of_copy']):>7}  {_fraction(r['of_nominal']):>10}"
        )
    return {
        "status": "ok",
        "config": config,
        "rows": rows,
        "floor": {str(B): rate for B, rate in floors.items()},
        "bandwidth": {
            **reference,
            "floor": {str(B): _bandwidth(rate, reference) for B, rate in floors.items()},
        },
        "stopped": stopped,
        "largest_batch": max((r["B"] for r in rows), default=None),
        "wall_s": round(time.perf_counter() - start, 1),
    }


# ------------------------------------------------------------------------------- 3. TD3 image
def read_scalar_csv(path: Path) -> list[tuple[int, float]]:
    """A TorchRL ``CSVLogger`` scalar file: one ``step,value`` line per log call."""
    if not path.is_file():
        return []
    rows = []
    for line in path.read_text().splitlines():
        step, value = line.split(",")
        rows.append((int(float(step)), float(value)))
    return rows


def td3_rates(run_dir: Path, frames_per_batch: int, learning_starts: int, utd: float) -> dict:
    """frames/s and updates/s of a TD3 run from its ``train/fps`` CSV log.

    ``train/fps`` is one value per collector batch, logged at the cumulative frame count, and
    covers the batch's collection and its updates. A batch that ends with fewer than
    ``learning_starts`` transitions in the buffer only collects (with random headings); each
    later one also runs ``round(utd * frames_per_batch)`` updates, so its updates/s is that many
    times its fps / frames_per_batch. The first batch (CUDA and cuDNN warm-up) and the first
    updating one (optimizer state, autotuning) are left out of the medians.
    """
    fps = read_scalar_csv(run_dir / "csv" / "scalars" / "train" / "fps.csv")
    collect = [v for step, v in fps if step < learning_starts][1:]
    train = [v for step, v in fps if step >= learning_starts][1:]
    per_batch = max(1, round(utd * frames_per_batch))
    out = {
        "batches_logged": len(fps),
        "frames_logged": fps[-1][0] if fps else 0,
        "collect_frames_per_s": statistics.median(collect) if collect else None,
        "train_frames_per_s": statistics.median(train) if train else None,
        "updates_per_batch": per_batch,
    }
    out["updates_per_s"] = (
        out["train_frames_per_s"] * per_batch / frames_per_batch if train else None
    )
    return out


def run_td3_image(args, log: Log) -> dict:
    fpb, learn, frames = TD3_FRAMES_PER_BATCH, TD3_LEARNING_STARTS, args.td3_frames
    overrides = [
        "device=cuda",
        f"collector.total_frames={frames}",
        f"collector.frames_per_batch={fpb}",
        f"collector.init_random_frames={learn}",
        f"optim.learning_starts={learn}",
        f"optim.utd_ratio={TD3_UTD}",
        f"replay_buffer.size={frames}",
        f"eval.every_frames={10 * frames}",
        "eval.episodes=1",
        "eval.final_episodes=0",
        f"checkpoint.every_frames={10 * frames}",
        "logger.backends=[csv]",
        "logger.progress_bar=false",
        "logger.episode_figures=false",
    ]
    config = {"config_name": "config_image_paper", "overrides": overrides}
    if not torch.cuda.is_available():
        return {**_skipped(NO_CUDA, log, "td3_image"), "config": config}
    with tempfile.TemporaryDirectory() as tmp:
        run_dir = Path(tmp) / "run"
        cmd = [sys.executable, str(ROOT / "recipes" / "td3_image.py")]
        cmd += ["--config-name", "config_image_paper", *overrides, f"run_dir={run_dir}"]
        log(f"td3_image: {' '.join(cmd[1:])}")
        start = time.perf_counter()
        try:
            out = subprocess.run(
                cmd,
                cwd=ROOT,
                env=_subprocess_env(),
                stdin=subprocess.DEVNULL,
                capture_output=True,
                text=True,
                timeout=args.td3_timeout_s,
            )
            returncode, text = out.returncode, out.stdout + out.stderr
        except subprocess.TimeoutExpired as err:
            returncode = None
            text = b"".join(filter(None, [err.stdout, err.stderr])).decode(errors="replace")
        wall = time.perf_counter() - start
        log.block("td3_image.py", text)
        result = {"config": config, "returncode": returncode, "wall_s": round(wall, 1)}
        result.update(td3_rates(run_dir, fpb, learn, utd=TD3_UTD))
        ckpt = run_dir / "checkpoints" / "last.pt"
        if ckpt.is_file():
            from activeloc.checkpoint import load_checkpoint

            result["progress"] = dict(load_checkpoint(ckpt)["progress"])
            updating = sum(1 for _ in range(learn, frames + 1, fpb))
            # The updates/s above assume this count; the run's own counter must agree.
            result["updates_count_matches"] = (
                result["progress"].get("updates") == updating * result["updates_per_batch"]
            )
    if returncode is None:
        result["status"], result["reason"] = "failed", f"timed out after {args.td3_timeout_s} s"
    elif returncode != 0:
        result["status"], result["reason"] = "failed", f"exit status {returncode} (see the log)"
    else:
        result["status"] = "ok"
    log(
        f"td3_image: {result['status']}: {result['frames_logged']} frames in {wall:.0f} s; "
        f"collecting {result['collect_frames_per_s']} frames/s, training "
        f"{result['train_frames_per_s']} frames/s, {result['updates_per_s']} updates/s"
    )
    return result


# ------------------------------------------------------------------------------------ summary
def goals(throughput: dict) -> dict:
    if throughput["status"] != "ok":
        reason = throughput.get("reason", "throughput did not run")
        return {"status": "skipped", "reason": reason}
    rows = throughput["rows"]
    at_goal = {f"{r['impl']}/{r['reward']}": r["rate"] for r in rows if r["B"] == GOAL_BATCH}
    best = max(at_goal.values(), default=None)
    dirty = [f"B={r['B']} {r['impl']}/{r['reward']}" for r in rows if not r["host_device"]["clean"]]
    return {
        "status": "ok",
        f"rate_at_B{GOAL_BATCH}": at_goal,
        f"best_rate_at_B{GOAL_BATCH}": best,
        f"ge_{GOAL_RATE}_steps_per_s_at_B{GOAL_BATCH}": None if best is None else best >= GOAL_RATE,
        "no_host_device_copies_in_step": not dirty if rows else None,
        "variants_with_copies_or_syncs": dirty,
    }


def environment() -> dict:
    import torchrl

    info = {
        "python": platform.python_version(),
        "torch": torch.__version__,
        "torchrl": torchrl.__version__,
        "activeloc": str(SOURCE_ROOT),
        "cpu_count": os.cpu_count(),
        "cuda_available": torch.cuda.is_available(),
    }
    if torch.cuda.is_available():
        free, total = torch.cuda.mem_get_info()
        info.update(
            cuda_device=torch.cuda.get_device_name(),
            cuda_version=torch.version.cuda,
            gpu_memory_gib=round(total / 2**30, 1),
            gpu_free_gib=round(free / 2**30, 1),
        )
    return info


def parse_args(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("out", type=Path, help="folder for gpu_check.json and gpu_check.log")
    ap.add_argument(
        "--quick",
        action="store_true",
        help=f"smallest settings: B = 256 only, 3 steps x 1 repeat, {TD3_MIN_FRAMES} TD3 frames",
    )
    ap.add_argument(
        "--batch",
        type=int,
        nargs="+",
        default=[256, 1024, 4096],
        help="B values first (the budget and the memory still stop them)",
    )
    ap.add_argument("--max-batch", type=int, default=16384, help="doubling stops here")
    ap.add_argument("--steps", type=int, default=20, help="timed env steps per repeat")
    ap.add_argument("--repeats", type=int, default=3, help="timed rounds; medians reported")
    ap.add_argument("--check-steps", type=int, default=5, help="steps under the copy checks")
    ap.add_argument("--bench-budget-s", type=float, default=200.0, help="throughput time budget")
    ap.add_argument("--tests-timeout-s", type=float, default=120.0)
    ap.add_argument(
        "--td3-frames",
        type=int,
        default=3200,
        help=f"frames of the TD3 image run, a multiple of {TD3_FRAMES_PER_BATCH}, "
        f">= {TD3_MIN_FRAMES}",
    )
    ap.add_argument("--td3-timeout-s", type=float, default=180.0)
    args = ap.parse_args(argv)
    if args.quick:
        args.batch, args.max_batch, args.steps, args.repeats = [256], 256, 3, 1
        args.check_steps, args.td3_frames = 2, TD3_MIN_FRAMES
    if args.td3_frames < TD3_MIN_FRAMES or args.td3_frames % TD3_FRAMES_PER_BATCH:
        ap.error(
            f"--td3-frames must be a multiple of {TD3_FRAMES_PER_BATCH} and >= {TD3_MIN_FRAMES} "
            f"(two collecting and three updating batches), got {args.td3_frames}"
        )
    for name in ("steps", "repeats", "check_steps"):
        if getattr(args, name) < 1:
            ap.error(f"--{name.replace('_', '-')} must be >= 1, got {getattr(args, name)}")
    if min(args.batch) < 1 or args.max_batch < 1:
        ap.error("--batch and --max-batch must be >= 1")
    return args


def main(argv=None) -> int:
    argv = sys.argv[1:] if argv is None else list(argv)
    args = parse_args(argv)
    args.out.mkdir(parents=True, exist_ok=True)
    log = Log(args.out / "gpu_check.log")
    started = time.perf_counter()
    report = {
        "started": dt.datetime.now().isoformat(timespec="seconds"),
        "command": " ".join(["benchmarks/gpu_check.py", *map(str, argv)]),
        "quick": args.quick,
        "environment": environment(),
    }
    log(f"gpu_check: {json.dumps(report['environment'])}")
    parts = (
        ("cuda_tests", run_cuda_tests),
        ("throughput", run_throughput),
        ("td3_image", run_td3_image),
    )
    for name, part in parts:
        try:
            report[name] = part(args, log)
        except Exception as err:  # one broken part must not hide the others' figures
            log(f"{name}: ERROR: {err!r}\n{traceback.format_exc()}")
            report[name] = {"status": "error", "reason": repr(err)}
            with contextlib.suppress(Exception):
                _free()
    report["goals"] = goals(report["throughput"])
    report["wall_s"] = round(time.perf_counter() - started, 1)
    log(f"goals: {json.dumps(report['goals'])}")
    (args.out / "gpu_check.json").write_text(json.dumps(report, indent=2) + "\n")
    log(f"wrote {args.out / 'gpu_check.json'} in {report['wall_s']} s")
    log.file.close()
    return 1 if any(report[name]["status"] in ("failed", "error") for name, _ in parts) else 0


if __name__ == "__main__":
    sys.exit(main())
