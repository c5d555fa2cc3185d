"""Every benchmark command introduces itself as it is run: ``python -m benchmarks.<group>.<name>``."""

import ast
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PARSER_FILES = sorted(path for path in (ROOT / "benchmarks").rglob("*.py") if "ArgumentParser(" in path.read_text())


def parser_calls(path: Path) -> list[ast.Call]:
    calls = [node for node in ast.walk(ast.parse(path.read_text())) if isinstance(node, ast.Call)]
    return [call for call in calls if isinstance(call.func, ast.Attribute) and call.func.attr == "ArgumentParser"]


def test_the_benchmarks_have_commands():
    assert len(PARSER_FILES) >= 20


@pytest.mark.parametrize("path", PARSER_FILES, ids=lambda path: str(path.relative_to(ROOT)))
def test_every_parser_is_named_by_its_module_command(path):
    for call in parser_calls(path):
        assert "prog" in {keyword.arg for keyword in call.keywords}, f"{path.name}:{call.lineno} has no prog="


def test_help_shows_the_module_command():
    result = subprocess.run(
        [sys.executable, "-m", "benchmarks.runners.env_speed", "--help"], cwd=ROOT, capture_output=True, text=True
    )
    assert result.returncode == 0, result.stderr
    assert result.stdout.startswith("usage: python -m benchmarks.runners.env_speed ")
