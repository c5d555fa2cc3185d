"""The README's Python API example runs as written (with a smaller training budget)."""

import re
from pathlib import Path

README = Path(__file__).resolve().parents[1] / "README.md"


def api_example() -> str:
    text = README.read_text()
    section = text[text.index("## Python API") :]
    return re.search(r"```python\n(.*?)```", section, re.S).group(1)


def test_the_api_example_runs_as_written(tmp_path, monkeypatch, capsys):
    code = api_example()
    assert "team.learn(300_000, progress_bar=True)" in code
    monkeypatch.chdir(tmp_path)  # it saves a team folder
    exec(compile(code.replace("team.learn(300_000,", "team.learn(2_048,"), "README.md", "exec"), {})
    first, second = capsys.readouterr().out.split()[-2:]
    assert first == second  # one seed: the same episodes on one copy and on 16 side by side
    assert (tmp_path / "teams" / "grid_meet" / "manifest.json").exists()
