"""
Every code block of README.md and the documentation runs (python blocks as written, with smaller budgets; the zoo's
command lines of bash blocks from a folder outside the repository, with small budgets), and the README's headline
table and the results pages are what the result files give.

A bash line that is not a zoo command must match one of ``NOT_RUN`` (installing, make targets, a PostgreSQL server
that CI's own test covers), so a new kind of line cannot slip through unrun.
"""

import re
import shlex
import shutil
import subprocess
import sys
from pathlib import Path

import pytest
from helpers import benchmark_module

ROOT = Path(__file__).resolve().parents[1]
PAGES = [ROOT / "README.md", *sorted((ROOT / "docs").rglob("*.md")), ROOT / "zoo" / "README.md"]
PAGES += [ROOT / "notebooks" / "README.md"]
SMALLER = {  # text in a python block: what the test runs instead
    "team.learn(300_000, progress_bar=True)": "team.learn(2_048, progress_bar=True)",
    "team.learn(1_000_000)": "team.learn(512)",
    "n_episodes=100": "n_episodes=4",
}
NOT_RUN = {  # a bash line's start: why the test does not run it
    "make ": "a Makefile target (CI runs make test and make docs-check)",
    "pip install": "an install command",
    "source .venv": "activating the environment",
    "python -m benchmarks.runners.centralized_references": "tests/test_references.py runs it on a tiny budget, resumed",
    "ray start": "starting a Ray node (.ci/ray.sh starts a two-node cluster for tests/test_ray_pool.py)",
    "python -m benchmarks.runners.communication": "tests/test_ray_pool.py runs it with --ray, tiny, beside a sequential run",
    "python -m benchmarks.runners.privacy_study": "tests/test_privacy_study.py runs a tiny study, then resumes it",
}
WHOLE_BLOCK = 'python -c "import sys, nbformat'  # clears notebook outputs in place (tests/test_notebooks.py checks them)
POSTGRES = "--storage postgresql"  # tests/test_optuna_postgres.py runs such studies against a real server
RAY = "--ray-address"  # tests/test_ray_engine.py trains, evaluates and resumes a zoo run on the two-node cluster


def blocks(language: str) -> list[tuple[str, str]]:
    found = []
    for page in PAGES:
        text = page.read_text()
        for match in re.finditer(rf"```{language}\n(.*?)```", text, re.S):
            line = text[: match.start()].count("\n") + 1
            found.append((f"{page.relative_to(ROOT)}:{line}", match.group(1)))
    return found


def zoo_commands() -> list[tuple[str, str]]:
    commands = []
    for where, code in blocks("bash"):
        if code.startswith(WHOLE_BLOCK):
            continue
        for line in code.replace("\\\n", " ").splitlines():
            command = line.split("  #")[0].split(" # ")[0].strip()
            if not command or command.startswith("#"):
                continue
            if command.startswith("python -m zoo."):
                commands.append((where, command))
                continue
            assert any(command.startswith(start) for start in NOT_RUN), f"{where}: a bash line no test runs: {command}"
    return commands


def small(command: str) -> list[str]:
    words = shlex.split(command.replace("$RANDOM", "7"))
    args = [sys.executable, *words[1:]]
    if "zoo.train" in words[2] and "--list" not in words and "--resume" not in words:
        args += ["-n", "512", "--eval-freq", "256", "--eval-episodes", "2", "--save-freq", "256"]
        if "--optimize" in words:
            args += ["--n-trials", "2", "--n-evaluations", "1"]
    if "zoo.enjoy" in words[2]:
        args += ["--n-episodes", "2"]
        if "--n-envs" in words:
            args += ["--n-envs", "2"]
    return args


def test_every_python_block_runs(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)  # blocks save team folders
    code_blocks = blocks("python")
    assert len(code_blocks) >= 3
    for where, code in code_blocks:
        for text, instead in SMALLER.items():
            code = code.replace(text, instead)
        exec(compile(code, where, "exec"), {})


def test_the_api_example_evaluates_one_and_sixteen_copies_alike(tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)
    (where, code), *_ = blocks("python")
    assert where.startswith("README.md") and "team.learn(300_000, progress_bar=True)" in code
    exec(compile(code.replace("team.learn(300_000,", "team.learn(2_048,"), where, "exec"), {})
    first, second = capsys.readouterr().out.split()[-2:]
    assert first == second  # one seed: the same episodes on one copy and on 16 side by side
    assert (tmp_path / "teams" / "grid_meet" / "manifest.json").exists()


def _pages_with_zoo_commands() -> list[str]:
    return sorted({where.rsplit(":", 1)[0] for where, _ in zoo_commands()})


def test_the_zoo_commands_include_a_resume():
    assert any("--resume" in command for _, command in zoo_commands())


@pytest.mark.expensive
@pytest.mark.parametrize("page", _pages_with_zoo_commands())
def test_every_zoo_command_runs_from_another_folder(tmp_path, page):
    commands = [(where, command) for where, command in zoo_commands() if where.rsplit(":", 1)[0] == page]
    for where, command in commands:  # in page order: a resume or enjoy follows the train that made its run folder
        if POSTGRES in command or RAY in command:
            continue
        if "--resume" in command:  # a killed run: its checkpoints are there, its final team is not
            shutil.rmtree(tmp_path / shlex.split(command)[-1] / "team")
        result = subprocess.run(small(command), cwd=tmp_path, capture_output=True, text=True, timeout=900)
        assert result.returncode == 0, f"{where}: {command}\n{result.stderr[-3000:]}"


def test_the_result_pages_are_what_the_files_give():
    with benchmark_module("reports.results_report") as report:
        for path, text in report.pages().items():
            assert path.read_text() == text, f"{path.name} is stale: run python -m benchmarks.reports.results_report"
