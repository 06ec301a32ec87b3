"""The docs: every ```python block runs (blocks of one page share a namespace), every shell
command of the README and Getting started parses against the recipe's Hydra config or the CLI's
argparse parser, the site builds with ``mkdocs build --strict``, and the console scripts resolve."""

import argparse
import importlib
import importlib.metadata
import os
import pathlib
import re
import shlex
import shutil
import subprocess
import sys

import pytest

ROOT = pathlib.Path(__file__).resolve().parents[1]
PAGES = sorted((ROOT / "docs").glob("*.md")) + [ROOT / "README.md"]
BLOCK = re.compile(r"^```python\n(.*?)^```", re.S | re.M)
SHELL = re.compile(r"^```bash\n(.*?)^```", re.S | re.M)
# Pages whose every command a newcomer copies: each one must parse.
COMMAND_PAGES = [ROOT / "README.md", ROOT / "docs" / "getting-started.md"]
# Set-up and tooling commands, not the project's own: not parsed.
NOT_OURS = ("python3 -m venv", ". .venv/bin/activate", "pip ", "python -m pytest", "tensorboard ")


def _blocks(page):
    return BLOCK.findall(page.read_text())


@pytest.mark.parametrize("page", [p for p in PAGES if _blocks(p)], ids=lambda p: p.name)
def test_code_blocks_run(page, monkeypatch, tmp_path):
    from activeloc.planners import PLANNERS
    from activeloc.rewards import REWARDS
    from activeloc.sensors import SENSORS

    # The extension examples register new parts; keep them out of the other tests' registries.
    registries = (SENSORS, REWARDS, PLANNERS)
    before = {id(r): set(r) for r in registries}
    monkeypatch.chdir(tmp_path)
    namespace = {"__name__": f"docs_{page.stem}"}
    for i, code in enumerate(_blocks(page)):
        try:
            exec(compile(code, f"{page.name}[block {i}]", "exec"), namespace)
        except Exception as err:  # pragma: no cover - the message is the point
            raise AssertionError(f"{page.name} block {i} failed: {err!r}\n{code}") from err
        finally:
            for registry in registries:
                for key in set(registry) - before[id(registry)]:
                    del registry[key]


def test_every_page_is_in_the_nav():
    nav = (ROOT / "mkdocs.yml").read_text()
    for page in (ROOT / "docs").glob("*.md"):
        assert page.name in nav, f"{page.name} missing from mkdocs.yml nav"


def test_readme_is_short():
    lines = (ROOT / "README.md").read_text().splitlines()
    assert len(lines) <= 100, f"README.md has {len(lines)} lines; keep it to 100"


def shell_commands(page):
    """Every command of the page's ```bash blocks: continuations joined, comments dropped,
    ``a && b`` split into its commands."""
    commands = []
    for block in SHELL.findall(page.read_text()):
        for line in block.replace("\\\n", " ").splitlines():
            line = line.split(" #", 1)[0].strip()
            if line and not line.startswith("#"):
                commands += [c.strip() for c in line.split("&&")]
    return commands


class _Parsed(Exception):
    """Raised by the patched parse_args once the arguments parsed, so nothing runs."""


def _parse_cli(module, argv, monkeypatch):
    original = argparse.ArgumentParser.parse_args

    def parse_only(self, args=None, namespace=None):
        raise _Parsed(original(self, args, namespace))

    monkeypatch.setattr(argparse.ArgumentParser, "parse_args", parse_only)
    try:
        importlib.import_module(module).main(argv)
    except _Parsed:
        return
    except SystemExit as err:  # argparse's exit on an unknown or bad argument
        raise AssertionError(f"{module} refused {argv}: exit {err.code}") from None
    finally:
        monkeypatch.setattr(argparse.ArgumentParser, "parse_args", original)
    raise AssertionError(f"{module}.main({argv}) did not parse its arguments")


def _compose_recipe(script, args):
    """Compose the recipe's Hydra config with the command's overrides, as the recipe would."""
    from hydra import compose, initialize_config_dir

    source = (ROOT / script).read_text()
    match = re.search(r"@hydra\.main\([^)]*config_name=\"([^\"]+)\"", source)
    assert match, f"{script} has no @hydra.main(config_name=...)"
    name, overrides = match.group(1), []
    args = list(args)
    while args:
        arg = args.pop(0)
        if arg in ("--config-name", "-cn"):
            name = args.pop(0)
        elif arg.startswith("--config-name="):
            name = arg.split("=", 1)[1]
        else:
            assert not arg.startswith("-"), f"{script}: flag {arg} is not checked here"
            overrides.append(arg)
    with initialize_config_dir(config_dir=str((ROOT / script).parent), version_base=None):
        return compose(config_name=name, overrides=overrides)


def _check_command(command, monkeypatch):
    argv = shlex.split(command)
    if argv[:2] == ["python", "-m"] and argv[2] in ("activeloc.evaluate", "activeloc.demo"):
        return _parse_cli(argv[2], argv[3:], monkeypatch)
    if argv[0] == "activeloc-evaluate":
        return _parse_cli("activeloc.evaluate", argv[1:], monkeypatch)
    if argv[0] == "activeloc-demo":
        return _parse_cli("activeloc.demo", argv[1:], monkeypatch)
    if argv[0] == "python" and argv[1].startswith("recipes/"):
        return _compose_recipe(argv[1], argv[2:])
    raise AssertionError(f"no parser known for {command!r}: add one to tests/test_docs.py")


@pytest.mark.parametrize("page", COMMAND_PAGES, ids=lambda p: p.name)
def test_every_shell_command_parses(page, monkeypatch):
    commands = [c for c in shell_commands(page) if not c.startswith(NOT_OURS)]
    assert commands, f"{page.name} has no commands of its own"
    for command in commands:
        try:
            _check_command(command, monkeypatch)
        except Exception as err:
            raise AssertionError(f"{page.name}: {command!r} does not parse: {err}") from err


def test_a_bad_command_is_caught(monkeypatch):
    with pytest.raises(AssertionError, match="refused"):
        _check_command("activeloc-evaluate --no-such-flag 1", monkeypatch)
    with pytest.raises(Exception, match="no_such_key"):
        _check_command("python recipes/td3_multimodal.py no_such_key=1", monkeypatch)


def test_console_scripts_resolve_to_the_cli_mains():
    scripts = {ep.name: ep for ep in importlib.metadata.entry_points(group="console_scripts")}
    for name, module in (
        ("activeloc-evaluate", "activeloc.evaluate"),
        ("activeloc-demo", "activeloc.demo"),
    ):
        assert name in scripts, f"{name} is not installed (pip install -e . after pyproject edits)"
        assert scripts[name].value == f"{module}:main"
        assert scripts[name].load() is importlib.import_module(module).main


def test_current_defaults_table_is_the_table_builders_output():
    """The rows between the results page's learned_table markers are rows that
    ``python benchmarks/learned_table.py`` prints from docs/data/learned."""
    from test_recipes import benchmark

    page = (ROOT / "docs" / "results.md").read_text()
    match = re.search(r"<!-- learned_table:.*?-->\n(.*?)<!-- /learned_table -->", page, re.S)
    assert match, "docs/results.md lost its learned_table markers"
    lt = benchmark("learned_table")
    built = lt.table(lt.load(ROOT / "docs" / "data" / "learned")).splitlines()
    rows = match.group(1).strip().splitlines()
    assert rows[:2] == built[:2], "the table's header differs from learned_table.py's"
    assert len(rows) > 2, "no rows between the markers"
    for row in rows[2:]:
        assert row in built, f"not what learned_table.py prints now: {row}"


@pytest.mark.slow
def test_console_script_help_runs():
    beside = pathlib.Path(sys.executable).parent / "activeloc-evaluate"
    exe = str(beside) if beside.exists() else shutil.which("activeloc-evaluate")
    if exe is None:
        pytest.skip("activeloc-evaluate is not on PATH (the package is not installed here)")
    out = subprocess.run([exe, "--help"], capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stderr
    assert "--checkpoint" in out.stdout


@pytest.mark.slow
def test_mkdocs_build_strict(tmp_path):
    pytest.importorskip("mkdocs")
    pytest.importorskip("mkdocstrings")
    env = dict(os.environ, NO_MKDOCS_2_WARNING="1")
    build = [sys.executable, "-m", "mkdocs", "build", "-d", str(tmp_path / "site")]
    out = subprocess.run(
        [*build, "--strict", "-q"], cwd=ROOT, capture_output=True, text=True, env=env, timeout=600
    )
    assert out.returncode == 0, out.stdout + out.stderr
    # -q hides warnings from --strict; a plain build shows them. Broken links and anchors
    # (mkdocs.yml: validation) fail here; griffe's notes on source docstrings are not the docs'.
    out = subprocess.run(build, cwd=ROOT, capture_output=True, text=True, env=env, timeout=600)
    warnings = [
        line
        for line in (out.stdout + out.stderr).splitlines()
        if line.startswith("WARNING") and "griffe:" not in line
    ]
    assert not warnings, "\n".join(warnings)
