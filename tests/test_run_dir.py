"""A run's folder: a non-empty one is refused unless resumed or overwritten, and a live run's
lock keeps every other run out of it."""

from __future__ import annotations

import subprocess
import sys
import textwrap
from pathlib import Path

import pytest
from hydra import compose, initialize_config_dir

from activeloc.training import run as R
from activeloc.training.config import ConfigError

RECIPES = Path(__file__).resolve().parents[1] / "recipes"
RECIPE = "td3_multimodal"

# Tries run_dir's lock from another process: exit 0 if it got it, 1 if a live run holds it.
PROBE = textwrap.dedent(
    """
    import fcntl, sys
    with open(sys.argv[1], "a+") as f:
        try:
            fcntl.flock(f.fileno(), fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            sys.exit(1)
    """
)
# Holds run_dir's lock as a live run does (its pid in the file) until its stdin closes.
HOLDER = textwrap.dedent(
    """
    import fcntl, os, sys
    f = open(sys.argv[1], "a+")
    fcntl.flock(f.fileno(), fcntl.LOCK_EX | fcntl.LOCK_NB)
    f.seek(0); f.truncate(); f.write(f"{os.getpid()}\\n"); f.flush()
    print("locked", flush=True)
    sys.stdin.read()
    """
)

posix_only = pytest.mark.skipif(sys.platform == "win32", reason="the helpers use fcntl")


def config(*overrides):
    with initialize_config_dir(config_dir=str(RECIPES), version_base=None):
        return compose(config_name="config_multimodal", overrides=list(overrides))


def a_finished_run(run_dir: Path) -> dict[str, bytes]:
    """The files a finished run leaves (contents are placeholders); returns path -> bytes."""
    files = {
        "checkpoints/last.pt": b"weights",
        "csv/scalars/eval/final_error_mean.csv": b"80,0.5\n",
        "results.json": b"{}",
        "plots/training_curves.png": b"png",
    }
    for rel, data in files.items():
        (run_dir / rel).parent.mkdir(parents=True, exist_ok=True)
        (run_dir / rel).write_bytes(data)
    return files


def listing(run_dir: Path) -> dict[str, bytes]:
    return {str(p.relative_to(run_dir)): p.read_bytes() for p in run_dir.rglob("*") if p.is_file()}


@pytest.fixture
def held(tmp_path):
    """Another live process holding ``tmp_path / "run"``'s lock; yields (run_dir, its pid)."""
    run_dir = tmp_path / "run"
    a_finished_run(run_dir)
    holder = subprocess.Popen(
        [sys.executable, "-c", HOLDER, str(run_dir / R.LOCK_FILE)],
        stdin=subprocess.PIPE,
        stdout=subprocess.PIPE,
        text=True,
    )
    try:
        assert holder.stdout.readline().strip() == "locked"
        yield run_dir, holder
    finally:
        holder.kill()
        holder.wait()


def test_a_non_empty_run_dir_is_refused_before_anything_is_written(tmp_path):
    a_finished_run(tmp_path)
    before = listing(tmp_path)
    with pytest.raises(ConfigError) as err:
        R.make_run_dir(config(f"run_dir={tmp_path}"), RECIPE)
    message = str(err.value)
    assert "\n" not in message
    assert f"resume={tmp_path / 'checkpoints' / 'last.pt'}" in message
    assert "overwrite=true" in message and "another run_dir" in message
    assert listing(tmp_path) == before  # no lock file, nothing replaced


def test_the_recipes_guard_prints_the_refusal_as_one_line_and_exits_2(tmp_path, capsys):
    a_finished_run(tmp_path)

    def train(cfg):  # a recipe's first step
        R.start_run(cfg, RECIPE, "multimodal")
        raise AssertionError("start_run accepted a non-empty run_dir")

    with pytest.raises(SystemExit) as exit_:
        R.run_or_exit(train, config(f"run_dir={tmp_path}", "logger.backends=[csv]"))
    assert exit_.value.code == 2
    (line,) = capsys.readouterr().err.splitlines()
    assert line.startswith("error: run_dir=") and "resume=" in line and "overwrite=true" in line
    assert not (tmp_path / "csv" / "scalars" / "train").exists()  # no logger was made


def test_overwrite_deletes_the_previous_runs_outputs_and_nothing_else(tmp_path):
    a_finished_run(tmp_path)
    (tmp_path / "notes.txt").write_text("mine")
    run_dir = R.make_run_dir(config(f"run_dir={tmp_path}", "overwrite=true"), RECIPE)
    try:
        assert run_dir == tmp_path
        assert set(listing(tmp_path)) == {"notes.txt", R.LOCK_FILE}
        assert (tmp_path / "checkpoints").is_dir() and (tmp_path / "plots").is_dir()
    finally:
        R.release_run_dir(run_dir)


def test_overwrite_must_be_a_boolean(tmp_path):
    with pytest.raises(ConfigError, match="overwrite must be true or false, got 'yes'"):
        R.make_run_dir(config(f"run_dir={tmp_path}", "overwrite=yes"), RECIPE)


@pytest.mark.parametrize("leftover", ["nothing", "empty sub-folders", "a killed run's lock"])
def test_an_existing_folder_without_files_is_used(tmp_path, leftover):
    if leftover == "empty sub-folders":  # what a start that failed early leaves
        (tmp_path / "checkpoints").mkdir()
        (tmp_path / "csv" / "scalars").mkdir(parents=True)
    elif leftover == "a killed run's lock":
        (tmp_path / R.LOCK_FILE).write_text("99999999\n")
    run_dir = R.make_run_dir(config(f"run_dir={tmp_path}"), RECIPE)
    R.release_run_dir(run_dir)
    assert (tmp_path / "checkpoints").is_dir() and (tmp_path / "plots").is_dir()


def test_a_resumed_run_reuses_its_own_folder_but_no_other(tmp_path):
    mine, other = tmp_path / "mine", tmp_path / "other"
    files = a_finished_run(mine)
    a_finished_run(other)
    resume = f"resume={mine / 'checkpoints' / 'last.pt'}"
    run_dir = R.make_run_dir(config(resume, f"run_dir={mine}"), RECIPE)
    R.release_run_dir(run_dir)
    assert run_dir == mine
    assert {k: v for k, v in listing(mine).items() if k != R.LOCK_FILE} == files  # all kept
    with pytest.raises(ConfigError, match="already holds a run's files"):
        R.make_run_dir(config(resume, f"run_dir={other}"), RECIPE)


def test_runs_without_a_run_dir_get_folders_of_their_own(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    first = R.make_run_dir(config(), RECIPE)
    second = R.make_run_dir(config(), RECIPE)  # most likely in the same second
    try:
        assert first != second
        assert first.parent == second.parent == Path("runs")
        assert second.name.startswith(f"{RECIPE}-")
        assert all((d / sub).is_dir() for d in (first, second) for sub in ("checkpoints", "plots"))
    finally:
        R.release_run_dir()


@posix_only
@pytest.mark.parametrize(
    "how",
    [(), ("overwrite=true",), ("resume={run_dir}/checkpoints/last.pt",)],
    ids=["plain", "overwrite", "resume"],
)
def test_a_folder_a_live_run_holds_is_refused_in_every_case(held, how):
    run_dir, holder = held
    before = listing(run_dir)
    overrides = [o.format(run_dir=run_dir) for o in how]
    with pytest.raises(ConfigError) as err:
        R.make_run_dir(config(f"run_dir={run_dir}", *overrides), RECIPE)
    assert str(err.value) == (
        f"run_dir={run_dir} is in use by a live run (process {holder.pid}); wait for it to end "
        "or choose another run_dir"
    )
    assert listing(run_dir) == before  # overwrite deleted nothing


@posix_only
def test_a_killed_runs_lock_does_not_block_its_resume(held):
    run_dir, holder = held
    holder.kill()  # the lock file stays; the OS drops the lock with the process
    holder.wait()
    assert (run_dir / R.LOCK_FILE).exists()
    resume = f"resume={run_dir / 'checkpoints' / 'last.pt'}"
    assert R.make_run_dir(config(resume, f"run_dir={run_dir}"), RECIPE) == run_dir
    R.release_run_dir(run_dir)


def probe(run_dir: Path) -> int:
    cmd = [sys.executable, "-c", PROBE, str(run_dir / R.LOCK_FILE)]
    return subprocess.run(cmd, timeout=60).returncode


@posix_only
def test_the_lock_is_held_from_the_start_until_finish_run(tmp_path):
    cfg = config(
        f"run_dir={tmp_path}",
        "logger.backends=[csv]",
        "eval.final_episodes=0",
        "num_threads=1",
    )
    cfg, _, device, run_dir, logger = R.start_run(cfg, RECIPE, "multimodal")
    try:
        assert probe(run_dir) == 1  # another process cannot take it
        assert (run_dir / R.LOCK_FILE).read_text().strip().isdigit()
        R.finish_run(cfg, run_dir, run_dir / "checkpoints" / "last.pt", logger, device, {})
        assert probe(run_dir) == 0
    finally:
        R.release_run_dir()
