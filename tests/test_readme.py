"""The README: its set-up commands are the ones CI runs, its examples run, its tables of
policies and subcommands are the registry's and the parser's, and it stays a short guide."""

import os
import re
import subprocess
import sys
from pathlib import Path

from conftest import SOURCE_LAYOUT_PRELUDE

ROOT = Path(__file__).resolve().parents[1]
README = ROOT / "README.md"
MAX_BYTES = 15_000          # the README is the user's guide and the package's long description
ENV_SHORT = {"halfcar_gym/HalfCarMR-v0": "MR", "halfcar_gym/HalfCarActive-v0": "Active"}


def readme_commands():
    text = README.read_text()
    return re.findall(r"```(?:bash|sh)\n(.*?)```", text, flags=re.S)


def table_after(heading: str) -> list[list[str]]:
    """The cells of the first Markdown table under ``## heading`` (header and rule left out)."""
    section = README.read_text().split(f"\n## {heading}\n", 1)[1].split("\n## ", 1)[0]
    rows = [line for line in section.splitlines() if line.startswith("|")][2:]
    return [[c.strip() for c in re.split(r"(?<!\\)\|", row)[1:-1]] for row in rows]


def test_ci_runs_the_readme_test_command_verbatim():
    blocks = [b.strip() for b in readme_commands()]
    test_cmds = [b for b in blocks if "pytest" in b and "\n" not in b]
    assert test_cmds, "README must give the test command in a one-line bash block"
    assert test_cmds[0] in (ROOT / ".ci" / "run").read_text()


def test_readme_is_short():
    size = len(README.read_bytes())
    assert size <= MAX_BYTES, f"README.md is {size} bytes, at most {MAX_BYTES}: move details to docs/"


def test_readme_python_examples_run():
    """Every python block of the README, in a fresh interpreter on this checkout."""
    blocks = re.findall(r"```python\n(.*?)```", README.read_text(), flags=re.S)
    assert blocks
    env = {**os.environ, "PYTHONPATH": str(ROOT), "MPLBACKEND": "Agg"}
    for code in blocks:
        res = subprocess.run([sys.executable, "-c", SOURCE_LAYOUT_PRELUDE + code], capture_output=True, text=True,
                             env=env, cwd=ROOT, timeout=600)
        assert res.returncode == 0, res.stderr[-2000:]
        assert res.stdout.strip(), "an example must print what it found"
    assert re.search(r"J = \d+\.\d\d over 10 s", res.stdout), res.stdout


def test_policy_table_is_the_registry():
    """One row per registered policy, each with its spec's environment, and [rl] exactly for the
    policies that need the rl extra's modules."""
    from halfcar_gym import registry

    rows = {r[0].strip("`"): r for r in table_after("Policies")}
    specs = registry.specs()
    assert sorted(rows) == sorted(specs), "README policy table differs from halfcar_gym.registry.names()"
    for name, (_, env, needs, law) in rows.items():
        assert env == ENV_SHORT[specs[name].env_id], name
        assert ("[rl]" in needs) == bool(specs[name].requires), name
        assert law, name


def test_command_table_is_the_parser():
    from halfcar_gym.cli import build_parser

    listed = [re.fullmatch(r"`halfcar-gym (\S+)`", r[0]).group(1) for r in table_after("Command line")]
    parser = build_parser()
    assert sorted(listed) == sorted(parser._subparsers._group_actions[0].choices)


def test_readme_links_resolve():
    for target in re.findall(r"\]\(([^)#\s]+)", README.read_text()):
        if "://" not in target:
            assert (ROOT / target).exists(), target
