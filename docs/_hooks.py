"""Build-time hooks of the documentation site (``hooks`` in mkdocs.yml).

* The API reference: one page per layer (``api/<name>.md``) with a mkdocstrings block per
  module found in the package's folders, so a new module appears without editing a page.
* ``<!-- readme: HEADING -->`` becomes that section of README.md (the home page's set-up, quick
  example and headline result are the README's, kept once).
* The environment pages: ``<!-- env-doc: ID -->`` becomes the class docstring of the registered
  environment ``ID`` (built from its ModelDescription), so the page says what the code says.
* Docstrings: the Sphinx roles (``:class:`~a.B```) become cross-references (mkdocs-autorefs)
  to the objects they name, resolved in the docstring's scope (:func:`crossrefs`).
* The package as installed (``baselines/`` and ``agents/`` as ``halfcar_gym.baselines`` and
  ``halfcar_gym.agents``) is laid out as a tree of links in ``build/api-src`` for mkdocstrings
  to read statically: nothing is imported.
* Links that leave ``docs/`` (``../experiments/README.md``): the repository file is copied into
  the site under ``repository/`` and the link pointed at the copy; links of a copied page are
  rewritten alike.  No text is kept twice in the repository.
"""

from __future__ import annotations

import inspect
import os
import re
from pathlib import Path

import griffe
from mkdocs.plugins import event_priority
from mkdocs.structure.files import File, InclusionLevel

ROOT = Path(__file__).resolve().parents[1]
DOCS = ROOT / "docs"
COPIES = "repository"          # where files outside docs/ appear in the site

#: the API pages, lowest layer first (architecture.md): page name -> (title, package, its folder)
API = {
    "support": ("Support: files, seeds, interrupts", "halfcar_gym.support", "halfcar_gym/support"),
    "physics": ("Physics: parameters, road, damper, kernels, simulator", "halfcar_gym.physics", "halfcar_gym/physics"),
    "analysis": ("Analysis: linear models, covariance, linearization, Monte-Carlo", "halfcar_gym.analysis",
                 "halfcar_gym/analysis"),
    "control": ("Control: H-infinity, equivalent currents, weights, MPC", "halfcar_gym.control",
                "halfcar_gym/control"),
    "envs": ("Environments", "halfcar_gym.envs", "halfcar_gym/envs"),
    "registry": ("Policy registry", "halfcar_gym.registry", None),
    "baselines": ("Reference controllers", "halfcar_gym.baselines", "baselines"),
    "agents": ("Learned agents", "halfcar_gym.agents", "agents"),
    "evaluation": ("Evaluation: rollouts, benchmark, bound, learning curves, pages", "halfcar_gym.evaluation",
                   "halfcar_gym/evaluation"),
    "paper": ("The paper's reproduction", "halfcar_gym.paper", "halfcar_gym/paper"),
    "cli": ("Command line", "halfcar_gym.cli", "halfcar_gym/cli"),
}
#: modules left out of the reference: the ``python -m`` shim
SKIP = ("halfcar_gym.cli.__main__",)
#: the folders pyproject.toml's package-dir maps into halfcar_gym: subpackage name -> folder
MAPPED = {"baselines": "baselines", "agents": "agents"}
SOURCE = ROOT / "build" / "api-src"     # mkdocs.yml: the python handler's ``paths``

ENV_DOC = re.compile(r"<!-- env-doc: (\S+) -->")
#: a section of README.md shown on a page (the home page's set-up, example and result): one text
README_SECTION = re.compile(r"<!-- readme: (.+?) -->")
ROLE = re.compile(r":(?:class|func|mod|meth|attr|data|obj):`~?([^`]+)`")
#: a Sphinx cross-reference role in a docstring: its target, with ``~`` for the last name only
XREF = re.compile(r":(?:class|func|mod|meth|attr|data|obj|exc):`(?P<short>~?)(?P<target>[^`]+)`")
#: a code span (kept) or a bracketed text that is no link (a unit, ``[m/s]``, or an interval)
BRACKETS = re.compile(r"(``.+?``|`[^`\n]+`)|(?<!\])\[([^\]\n]+)\](?![(\[:])")
LINK = re.compile(r"(\]\()([^)#\s]+)(#[^)\s]*)?(\))")


def escape_brackets(text: str) -> str:
    """``text`` with the brackets of units and intervals escaped, so that Markdown (and the
    cross-reference plugin) do not read ``[m/s]`` as a link; code spans are left alone."""
    return BRACKETS.sub(lambda m: m.group(1) or f"\\[{m.group(2)}\\]", text)


def resolve_target(obj, target: str, collection) -> str | None:
    """The full path of the object a docstring of ``obj`` names as ``target`` (absolute, relative
    to the package ``halfcar_gym``, or a name in ``obj``'s scope followed by attributes), None if
    there is none."""
    target = target.strip().rstrip("()")
    module = obj if obj.is_module else obj.module
    candidates = []
    if target.startswith("."):
        base = module.path.split(".")
        up = len(target) - len(target.lstrip("."))
        candidates.append(".".join(base[:len(base) - up + (1 if module.is_package else 0)] + [target.lstrip(".")]))
    else:
        head, _, rest = target.partition(".")
        for scope in (obj, module):
            try:
                found = scope.resolve(head)
            except Exception:            # griffe's NameResolutionError, or an alias it cannot follow
                continue
            candidates.append(f"{found}.{rest}" if rest else found)
            break
        candidates += [target, f"halfcar_gym.{target}"]
    for path in candidates:
        try:
            found = collection.get_member(path)
        except Exception:
            continue
        try:
            return found.final_target.path if found.is_alias else found.path
        except Exception:
            return found.path
    return None


def crossrefs(text: str, obj, collection) -> str:
    """``text`` with its Sphinx roles (``:class:`~a.B```) as cross-references the site resolves
    (mkdocs-autorefs, optional: an object the reference does not show stays code, unlinked)."""
    def link(m):
        target = m.group("target")
        shown = target.rsplit(".", 1)[-1] if m.group("short") else target.lstrip(".")
        path = resolve_target(obj, target, collection)
        code = f"<code>{shown}</code>"
        return code if path is None else f'<autoref identifier="{path}" optional>{code}</autoref>'

    return XREF.sub(link, text)


class UnitBrackets(griffe.Extension):
    """Griffe extension (mkdocs.yml): :func:`escape_brackets` on every docstring, then, once the
    package is loaded, its Sphinx roles as cross-references (:func:`crossrefs`)."""

    def on_instance(self, *, obj, **kwargs) -> None:
        if obj.docstring is not None:
            obj.docstring.value = escape_brackets(obj.docstring.value)

    def on_package(self, *, pkg, loader, **kwargs) -> None:
        collection = loader.modules_collection
        seen = set()

        def visit(obj):
            if obj.path in seen:
                return
            seen.add(obj.path)
            if obj.docstring is not None:
                obj.docstring.value = crossrefs(obj.docstring.value, obj, collection)
            for member in obj.members.values():
                if not member.is_alias:
                    visit(member)

        visit(pkg)


def modules(package: str, folder: str | None) -> list[str]:
    """The modules of ``package`` (its folder's ``.py`` files, subpackages included), sorted."""
    if folder is None:
        return [package]
    found = []
    for path in sorted((ROOT / folder).rglob("*.py")):
        parts = list(path.relative_to(ROOT / folder).with_suffix("").parts)
        if parts[-1] == "__init__":
            parts.pop()
        name = ".".join([package, *parts])
        if name not in SKIP and not any(p.startswith("_") and p != "__init__" for p in parts):
            found.append(name)
    return found


def api_page(name: str) -> str:
    title, package, folder = API[name]
    blocks = [f"::: {m}" for m in modules(package, folder)]
    return f"# {title}\n\n" + "\n\n".join(blocks) + "\n"


def _links(path: Path) -> list[Path]:
    """The repository files that the Markdown file ``path`` links to (relative links only)."""
    out = []
    for m in LINK.finditer(path.read_text()):
        target = m.group(2)
        if "://" in target or target.startswith(("mailto:", "/")):
            continue
        real = (path.parent / target).resolve()
        if real.is_file() and real.is_relative_to(ROOT):
            out.append(real)
    return out


def _outside_files() -> list[Path]:
    """Files outside docs/ linked from the pages, and from those files in turn."""
    todo, seen = list(DOCS.rglob("*.md")), set()
    while todo:
        for real in _links(todo.pop()):
            if not real.is_relative_to(DOCS) and real not in seen:
                seen.add(real)
                if real.suffix == ".md":
                    todo.append(real)
    return sorted(seen)


@event_priority(100)            # before mkdocstrings reads its paths
def on_config(config):
    """Lay out ``halfcar_gym`` as installed under :data:`SOURCE` (links to the repository's files);
    the checkout itself leaves the import path (``python -m mkdocs``, PYTHONPATH), where its
    ``halfcar_gym`` without ``baselines`` and ``agents`` would shadow the layout."""
    import sys

    sys.path[:] = [p for p in sys.path if Path(p or ".").resolve() != ROOT]
    package = SOURCE / "halfcar_gym"
    package.mkdir(parents=True, exist_ok=True)
    links = {p.name: p for p in (ROOT / "halfcar_gym").iterdir() if p.name != "__pycache__"}
    links.update({name: ROOT / folder for name, folder in MAPPED.items()})
    for name, target in links.items():
        link = package / name
        if link.is_symlink() or link.exists():
            if link.is_symlink() and link.resolve() == target.resolve():
                continue
            link.unlink()
        link.symlink_to(target)
    return config


def on_files(files, config):
    for name in API:
        files.append(File.generated(config, f"api/{name}.md", content=api_page(name)))
    for real in _outside_files():
        files.append(File.generated(config, f"{COPIES}/{real.relative_to(ROOT).as_posix()}", abs_src_path=str(real),
                                    inclusion=InclusionLevel.NOT_IN_NAV))
    return files


def _env_doc(env_id: str) -> str:
    import sys

    import gymnasium as gym

    sys.path.insert(0, str(ROOT))          # this checkout's package, not another installed one
    try:
        import halfcar_gym  # noqa: F401  (registers the environments)

        cls = gym.envs.registration.load_env_creator(gym.spec(env_id).entry_point)
    finally:
        sys.path.remove(str(ROOT))
    return escape_brackets(ROLE.sub(r"`\1`", inspect.cleandoc(cls.__doc__ or "")))


def readme_section(heading: str) -> str:
    """The body of README.md's ``## heading`` section, its links into ``docs/`` made relative to
    the documentation's root."""
    text = (ROOT / "README.md").read_text()
    m = re.search(rf"^## {re.escape(heading)}\n(.*?)(?=^## |\Z)", text, re.M | re.S)
    if m is None:
        raise ValueError(f"README.md has no section '## {heading}' (<!-- readme: {heading} -->)")
    return re.sub(r"(\]\()docs/", r"\1", m.group(1)).strip() + "\n"


def on_page_markdown(markdown, page, config, files):
    markdown = ENV_DOC.sub(lambda m: _env_doc(m.group(1)), markdown)
    markdown = README_SECTION.sub(lambda m: readme_section(m.group(1)), markdown)
    src = Path(page.file.abs_src_path) if page.file.abs_src_path else None
    if src is None:
        return markdown
    copy, here = not src.is_relative_to(DOCS), Path(page.file.src_uri).parent

    def relink(m):
        target = m.group(2)
        if "://" in target or target.startswith(("mailto:", "/")):
            return m.group(0)
        real = (src.parent / target).resolve()
        if not real.is_relative_to(ROOT) or (real.is_relative_to(DOCS) and not copy):
            return m.group(0)
        site = real.relative_to(DOCS) if real.is_relative_to(DOCS) else Path(COPIES) / real.relative_to(ROOT)
        return m.group(1) + Path(os.path.relpath(site, here)).as_posix() + (m.group(3) or "") + m.group(4)

    return LINK.sub(relink, markdown)
