"""The README's set-up commands are the ones CI runs."""

import re
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def readme_commands():
    text = (ROOT / "README.md").read_text()
    return re.findall(r"```(?:bash|sh)\n(.*?)```", text, flags=re.S)


def test_ci_runs_the_readme_test_command_verbatim():
    blocks = [b.strip() for b in readme_commands()]
    test_cmds = [b for b in blocks if "pytest" in b and "\n" not in b]
    assert test_cmds, "README must give the test command in a one-line bash block"
    assert test_cmds[0] in (ROOT / ".ci" / "run").read_text()
