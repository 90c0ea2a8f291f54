"""The documentation site's sources: every page is in the navigation, the API reference covers
every module, and the environment pages are the classes' docstrings (docs/_hooks.py).

``mkdocs build --strict`` (in .ci/run) checks links and anchors; these checks need only the hooks.
"""

import importlib.util
import re
from pathlib import Path

import pytest

pytest.importorskip("mkdocs")
griffe = pytest.importorskip("griffe")
yaml = pytest.importorskip("yaml")

from conftest import MAPPED  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]


def _hooks():
    spec = importlib.util.spec_from_file_location("docs_hooks", ROOT / "docs" / "_hooks.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def _nav_files(nav) -> list[str]:
    out = []
    for item in nav:
        value = next(iter(item.values())) if isinstance(item, dict) else item
        out += _nav_files(value) if isinstance(value, list) else [value]
    return out


def test_every_page_is_in_the_navigation():
    config = yaml.load((ROOT / "mkdocs.yml").read_text(), Loader=yaml.BaseLoader)     # !!python tags not needed
    nav = _nav_files(config["nav"])
    hooks = _hooks()
    generated = {f"api/{name}.md" for name in hooks.API}
    pages = {p.relative_to(ROOT / "docs").as_posix() for p in (ROOT / "docs").rglob("*.md")}
    assert set(nav) <= pages | generated, sorted(set(nav) - pages - generated)
    assert generated <= set(nav)
    assert {p for p in pages if not p.startswith("results/")} <= set(nav)


def test_api_reference_covers_every_module():
    hooks = _hooks()
    listed = {m for _, package, folder in hooks.API.values() for m in hooks.modules(package, folder)}
    folders = {"halfcar_gym": ROOT / "halfcar_gym", **{name: ROOT / folder for name, folder in MAPPED.items()}}
    found = set()
    for package, base in folders.items():
        for path in base.rglob("*.py"):
            parts = list(path.relative_to(base).with_suffix("").parts)
            if parts[-1] == "__init__":
                parts.pop()
            found.add(".".join([package, *parts]))
    public = {m for m in found if m.count(".") >= 1 and not any(p.startswith("_") for p in m.split(".")[1:])}
    assert public - set(hooks.SKIP) <= listed, sorted(public - set(hooks.SKIP) - listed)


def test_environment_pages_are_the_class_docstrings():
    import gymnasium as gym

    import halfcar_gym  # noqa: F401

    hooks = _hooks()
    for page in (ROOT / "docs" / "envs").glob("*.md"):
        env_id = re.search(r"<!-- env-doc: (\S+) -->", page.read_text()).group(1)
        cls = gym.envs.registration.load_env_creator(gym.spec(env_id).entry_point)
        text = hooks._env_doc(env_id)
        assert "## Observation Space" in text and "## Action Space" in text
        for line in cls.__doc__.splitlines():          # every table row of the docstring is on the page
            if line.strip().startswith("| ") and "[" not in line and ":" not in line:
                assert line.strip() in text, line


def test_unit_brackets_are_escaped_outside_code():
    esc = _hooks().escape_brackets
    assert esc("speed [m/s]") == r"speed \[m/s\]"
    assert esc("``x = [0, 1]`` and `[a]`") == "``x = [0, 1]`` and `[a]`"
    assert esc("[link](page.md) and [name][]") == "[link](page.md) and [name][]"


def test_sphinx_roles_become_cross_references_to_the_objects_they_name():
    """Absolute, package-relative and in-scope names (an imported one included) resolve to the
    object's own path; a name that is nothing stays code, with no role text left."""
    hooks = _hooks()
    hooks.on_config({})                       # the installed layout under build/api-src
    loader = griffe.GriffeLoader(search_paths=[str(hooks.SOURCE)])
    pkg = loader.load("halfcar_gym")
    coll = loader.modules_collection
    tables = pkg["evaluation.tables"]
    cases = {
        ":class:`~halfcar_gym.envs.config.EnvConfig`": ("halfcar_gym.envs.config.EnvConfig", "EnvConfig"),
        ":func:`read_cell`": ("halfcar_gym.evaluation.cells.read_cell", "read_cell"),          # an imported name
        ":func:`share_table`": ("halfcar_gym.evaluation.tables.share_table", "share_table"),
        ":mod:`physics.damper`": ("halfcar_gym.physics.damper", "physics.damper"),
    }
    for role, (path, shown) in cases.items():
        out = hooks.crossrefs(role, tables, coll)
        assert f'identifier="{path}"' in out and f"<code>{shown}</code>" in out, (role, out)
    out = hooks.crossrefs(":func:`no_such_function`", tables, coll)
    assert out == "<code>no_such_function</code>"


def test_citation_file_names_this_version():
    import halfcar_gym

    cff = yaml.safe_load((ROOT / "CITATION.cff").read_text())
    assert cff["cff-version"] == "1.2.0" and cff["type"] == "software"
    assert str(cff["version"]) == halfcar_gym.__version__ and cff["license"] == "MIT"


def test_the_home_page_shows_the_readme_sections_it_names():
    hooks = _hooks()
    text = (ROOT / "docs" / "index.md").read_text()
    for heading in re.findall(r"<!-- readme: (.+?) -->", text):
        body = hooks.readme_section(heading)
        assert body.strip() and "](docs/" not in body
    with pytest.raises(ValueError, match="no section"):
        hooks.readme_section("No such heading")
