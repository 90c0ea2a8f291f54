"""The package's structure: imports run one way along the layers, in no circle; every subpackage
imports alone; ``import halfcar_gym`` stays light; the policy registry builds every policy on its
own environment and takes policies from other packages.

The import graph is read from the source with :mod:`ast` (module-level and function-local
imports, relative ones resolved; imports under ``if TYPE_CHECKING:`` are exempt), so it is the
tree's graph, not what one run happens to import.  Imports by computed name
(``importlib.import_module(f"...")``) are not followed.
"""

from __future__ import annotations

import ast
import importlib.util
import json
import os
import subprocess
import sys
from collections import defaultdict
from dataclasses import dataclass
from pathlib import Path

import pytest
from conftest import MAPPED, ROOT, SOURCE_LAYOUT_PRELUDE

from halfcar_gym import ENV_IDS

PACKAGE = "halfcar_gym"
#: repository folder -> import name (pyproject.toml's [tool.setuptools.package-dir])
SOURCE_DIRS = {PACKAGE: PACKAGE, **{folder: name for name, folder in MAPPED.items()}}

#: The layers, lowest first: a module may import from its own layer or lower ones only.  The
#: longest matching prefix decides; the root package ``halfcar_gym/__init__.py`` is layer 0.
LAYERS: dict[str, int] = {
    "halfcar_gym": 0,
    "halfcar_gym.support": 0,
    "halfcar_gym.physics": 1,
    "halfcar_gym.analysis": 2,
    "halfcar_gym.control": 3,
    "halfcar_gym.envs": 4,
    # the rollout of a policy object on the environments, below the policies so that training can
    # measure held-out J; the benchmark and the bound, which build policies by name, sit above them
    "halfcar_gym.evaluation.evaluate": 5,
    "halfcar_gym.registry": 5,
    "halfcar_gym.baselines": 6,
    "halfcar_gym.agents": 7,
    "halfcar_gym.evaluation": 8,
    "halfcar_gym.evaluation.pages": 8,     # the stored results pages, rewritten from their cells
    "halfcar_gym.paper": 9,
    "halfcar_gym.cli": 10,
    "halfcar_gym.__main__": 10,      # python -m halfcar_gym: the command line
}
#: the generic names the policy folders must never be imported as (both are taken on the index)
FOREIGN_NAMES = ("baselines", "agents")
#: what ``import halfcar_gym`` and making and stepping an environment must leave unimported
HEAVY = ("torch", "stable_baselines3", "halfcar_gym.agents", "halfcar_gym.baselines")


@dataclass(frozen=True)
class Import:
    importer: str       # module name
    target: str         # imported module name (the deepest one that exists)
    file: Path
    line: int


def module_files() -> dict[str, Path]:
    """Module name -> source file, for the project's own modules."""
    found = {}
    for folder, name in SOURCE_DIRS.items():
        base = ROOT / folder
        for path in sorted(base.rglob("*.py")):
            parts = list(path.relative_to(base).with_suffix("").parts)
            if parts[-1] == "__init__":
                parts.pop()
            found[".".join([name, *parts])] = path
    return found


def layer_of(module: str) -> int | None:
    """The layer of ``module`` (longest prefix in :data:`LAYERS`), None if it has none."""
    parts = module.split(".")
    for n in range(len(parts), 0, -1):
        prefix = ".".join(parts[:n])
        if prefix in LAYERS and (n > 1 or module == PACKAGE):
            return LAYERS[prefix]
    return None


def _type_checking_nodes(tree: ast.AST) -> set[int]:
    """ids of the nodes under ``if TYPE_CHECKING:`` (or ``typing.TYPE_CHECKING``)."""
    exempt = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.If):
            test = node.test
            name = test.id if isinstance(test, ast.Name) else test.attr if isinstance(test, ast.Attribute) else None
            if name == "TYPE_CHECKING":
                for stmt in node.body:
                    exempt.update(id(n) for n in ast.walk(stmt))
    return exempt


def imports_of(module: str, path: Path, modules: set[str]) -> tuple[list[Import], list[Import]]:
    """(imports of project modules, imports of :data:`FOREIGN_NAMES`) in one file."""
    tree = ast.parse(path.read_text(), filename=str(path))
    exempt = _type_checking_nodes(tree)
    package = module if path.name == "__init__.py" else module.rpartition(".")[0]
    own, foreign = [], []

    def add(name: str, line: int, names=()):
        top = name.split(".")[0]
        if top in FOREIGN_NAMES:
            foreign.append(Import(module, name, path, line))
        if top != PACKAGE:
            return
        subs = [f"{name}.{n}" for n in names if f"{name}.{n}" in modules]
        if subs:                                   # from pkg import submodule
            own.extend(Import(module, s, path, line) for s in subs)
            if len(subs) == len(names):
                return
        target = name
        while target not in modules and "." in target:
            target = target.rpartition(".")[0]
        own.append(Import(module, target, path, line))

    for node in ast.walk(tree):
        if id(node) in exempt:
            continue
        if isinstance(node, ast.Import):
            for alias in node.names:
                add(alias.name, node.lineno)
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = package.split(".")
                base = base[:len(base) - (node.level - 1)]
                name = ".".join(base + ([node.module] if node.module else []))
            else:
                name = node.module
            add(name, node.lineno, [a.name for a in node.names if a.name != "*"])
    return own, foreign


@pytest.fixture(scope="module")
def graph():
    files = module_files()
    edges, foreign = [], []
    for module, path in files.items():
        own, bad = imports_of(module, path, set(files))
        edges += [e for e in own if e.target != e.importer]
        foreign += bad
    return files, edges, foreign


def _where(e: Import) -> str:
    return f"{e.file.relative_to(ROOT)}:{e.line}"


def cycles(nodes, edges: list[Import]) -> list[tuple[list[str], list[str]]]:
    """The strongly connected components with more than one module (Tarjan), each as (its
    modules, a shortest cycle from the first of them back to it)."""
    succ = defaultdict(set)
    for e in edges:
        succ[e.importer].add(e.target)
    index, low, stack, on, comps = {}, {}, [], set(), []

    def visit(v):                                 # recursive: the graph has a few hundred modules
        index[v] = low[v] = len(index)
        stack.append(v)
        on.add(v)
        for w in sorted(succ[v]):
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            comp = []
            while True:
                w = stack.pop()
                on.discard(w)
                comp.append(w)
                if w == v:
                    break
            if len(comp) > 1:
                comps.append(sorted(comp))

    sys.setrecursionlimit(max(sys.getrecursionlimit(), 10_000))
    for v in sorted(nodes):
        if v not in index:
            visit(v)
    out = []
    for comp in comps:                             # a shortest cycle through comp[0] (BFS)
        members, start = set(comp), comp[0]
        prev, frontier = {start: None}, [start]
        while frontier and start not in [w for v in frontier for w in succ[v]]:
            nxt = []
            for v in frontier:
                for w in sorted(succ[v] & members):
                    if w not in prev:
                        prev[w] = v
                        nxt.append(w)
            frontier = nxt
        last = next(v for v in frontier if start in succ[v])
        path = [last]
        while prev[path[-1]] is not None:
            path.append(prev[path[-1]])
        out.append((comp, path[::-1] + [start]))
    return out


# ---------------------------------------------------------------- the import graph, from the source


def test_source_map_matches_pyproject():
    """The folders walked here are the ones pyproject.toml installs under halfcar_gym."""
    tomllib = pytest.importorskip("tomllib")
    config = tomllib.loads((ROOT / "pyproject.toml").read_text())["tool"]["setuptools"]
    assert {n: f for n, f in config["package-dir"].items() if n != PACKAGE} == MAPPED
    assert config["package-dir"].get(PACKAGE, PACKAGE) == PACKAGE


def test_every_importable_folder_is_a_listed_package():
    """setuptools warns ("absent from the packages configuration") about a folder with an
    importable name under an installed package that ``packages`` does not list; data folders too."""
    import subprocess

    tomllib = pytest.importorskip("tomllib")
    listed = set(tomllib.loads((ROOT / "pyproject.toml").read_text())["tool"]["setuptools"]["packages"])
    tracked = subprocess.run(["git", "ls-files"], cwd=ROOT, capture_output=True, text=True).stdout.split()
    if not tracked:
        pytest.skip("not a git checkout")
    found = set()
    for path in map(Path, tracked):
        parts = path.parts[:-1]
        if parts and parts[0] in SOURCE_DIRS:
            for depth in range(1, len(parts) + 1):
                if not all(x.isidentifier() for x in parts[:depth]):
                    break
                found.add(".".join((SOURCE_DIRS[parts[0]], *parts[1:depth])))
    assert found - listed == set()


def test_walker_sees_local_relative_and_from_imports(tmp_path):
    """The walker on a small known file: function-local, relative and ``from pkg import module``
    imports are found, TYPE_CHECKING ones are not."""
    src = tmp_path / "mod.py"
    src.write_text("from typing import TYPE_CHECKING\n"
                   "from . import kernels\n"
                   "from ..analysis.linear import x\n"
                   "if TYPE_CHECKING:\n"
                   "    from halfcar_gym.cli import _args\n"
                   "def f():\n"
                   "    import halfcar_gym.envs.base\n"
                   "    from halfcar_gym import registry\n")
    modules = {"halfcar_gym", "halfcar_gym.physics", "halfcar_gym.physics.kernels", "halfcar_gym.analysis.linear",
               "halfcar_gym.envs.base", "halfcar_gym.registry", "halfcar_gym.cli._args"}
    own, _ = imports_of("halfcar_gym.physics.mod", src, modules)
    assert {(e.target, e.line) for e in own} == {("halfcar_gym.physics.kernels", 2),
                                                 ("halfcar_gym.analysis.linear", 3),
                                                 ("halfcar_gym.envs.base", 7), ("halfcar_gym.registry", 8)}


def test_cycle_finder_on_a_known_graph():
    """a -> b -> c -> a is one cycle, d -> a is none."""
    e = [Import(a, b, Path(), 0) for a, b in [("a", "b"), ("b", "c"), ("c", "a"), ("d", "a")]]
    assert cycles("abcd", e) == [(["a", "b", "c"], ["a", "b", "c", "a"])]


def test_every_module_has_a_layer(graph):
    files, _, _ = graph
    missing = sorted(m for m in files if layer_of(m) is None)
    assert not missing, f"modules outside the layers (add them to LAYERS in {Path(__file__).name}): {missing}"


def test_no_import_cycle(graph):
    files, edges, _ = graph
    found = cycles(files, edges)
    where = {(e.importer, e.target): _where(e) for e in edges}
    lines = [f"{len(comp)} modules in a circle: {', '.join(comp)}\n    e.g. " + " -> ".join(c) + "\n      ("
             + ", ".join(where[a, b] for a, b in zip(c, c[1:])) + ")" for comp, c in found]
    assert not found, f"{len(found)} import cycle(s):\n  " + "\n  ".join(lines)


def test_imports_follow_the_layers(graph):
    files, edges, _ = graph
    bad = [f"{_where(e)}: {e.importer} (layer {layer_of(e.importer)}) imports {e.target} "
           f"(layer {layer_of(e.target)})"
           for e in edges if None not in (layer_of(e.importer), layer_of(e.target))
           and layer_of(e.target) > layer_of(e.importer)]
    assert not bad, f"{len(bad)} import(s) against the layer order:\n  " + "\n  ".join(bad)


def test_root_imports_only_layer_zero(graph):
    """``halfcar_gym/__init__.py`` registers the environments by name and imports nothing above
    layer 0, so that ``import halfcar_gym`` stays light."""
    _, edges, _ = graph
    bad = [f"{_where(e)}: {e.target} (layer {layer_of(e.target)})" for e in edges
           if e.importer == PACKAGE and layer_of(e.target) != 0]
    assert not bad, "the root package imports " + ", ".join(bad)


def test_policy_folders_never_imported_by_their_folder_names(graph):
    """``import baselines`` / ``import agents`` would load PyPI's packages of those names."""
    _, _, foreign = graph
    assert not foreign, "imports of the generic names: " + ", ".join(f"{_where(e)}: {e.target}" for e in foreign)


# ---------------------------------------------------------------- fresh interpreters


def _run(code: str, timeout: float = 240) -> subprocess.CompletedProcess:
    env = dict(os.environ)
    env.update(PYTHONPATH=str(ROOT), MPLBACKEND="Agg")
    return subprocess.run([sys.executable, "-c", SOURCE_LAYOUT_PRELUDE + code], cwd=ROOT, env=env,
                          capture_output=True, text=True, timeout=timeout)


def _packages() -> list[str]:
    return sorted(m for m, p in module_files().items() if p.name == "__init__.py")


@pytest.mark.parametrize("package", _packages())
def test_subpackage_imports_alone(package):
    if package == "halfcar_gym.agents" and importlib.util.find_spec("stable_baselines3") is None:
        pytest.skip("halfcar_gym.agents needs the [rl] extra")
    res = _run(f"import {package}\nprint({package}.__file__)")
    assert res.returncode == 0, f"import {package} in a fresh interpreter failed:\n{res.stderr[-3000:]}"
    assert Path(res.stdout.strip().splitlines()[-1]).resolve().is_relative_to(ROOT), "imported from elsewhere"


def test_import_and_step_stay_light():
    """``import halfcar_gym``, ``gymnasium.make`` of both environments and a step import neither
    torch, stable-baselines3 nor a policy package."""
    res = _run(
        "import json\n"
        "import halfcar_gym, gymnasium as gym\n"
        "seen = {}\n"
        f"heavy = {HEAVY!r}\n"
        "loaded = lambda: [m for m in heavy if m in sys.modules]\n"
        "seen['import halfcar_gym'] = loaded()\n"
        "for env_id in halfcar_gym.ENV_IDS:\n"
        "    env = gym.make(env_id)\n"
        "    env.reset(seed=0)\n"
        "    env.step(env.action_space.sample())\n"
        "    env.close()\n"
        "    seen[f'make and step {env_id}'] = loaded()\n"
        "print(json.dumps(seen))\n")
    assert res.returncode == 0, res.stderr[-3000:]
    seen = json.loads(res.stdout.strip().splitlines()[-1])
    assert len(seen) == 1 + len(ENV_IDS)
    assert all(not v for v in seen.values()), f"heavy modules imported: {seen}"


# ---------------------------------------------------------------- the policy registry

HAVE_RL = importlib.util.find_spec("stable_baselines3") is not None


def _registered() -> list[tuple[str, bool]]:
    from halfcar_gym import registry

    return [(n, s.source == "halfcar_gym.agents") for n, s in registry.specs().items()]


@pytest.fixture
def folder_names_blocked(monkeypatch):
    """``import agents`` / ``import baselines`` fail during the test, as in an installation
    (where those names are PyPI's projects); in the repository the folders are importable by
    their own names and would hide, e.g., a stored model that pickled a class of ``agents.x``."""
    for name in FOREIGN_NAMES:
        for mod in [m for m in sys.modules if m.startswith(name + ".")]:
            monkeypatch.delitem(sys.modules, mod)
        monkeypatch.setitem(sys.modules, name, None)


@pytest.mark.parametrize("name", [pytest.param(n, marks=[pytest.mark.rl] if learned else []) for n, learned in
                                  _registered()])
def test_every_registered_policy_builds_on_its_own_env_and_acts(name, folder_names_blocked):
    """``registry.make(name)`` builds the policy on the environment of its spec (importing
    nothing by a folder name), and on that environment's first observation the policy returns
    an action inside the action space."""
    import numpy as np

    from halfcar_gym import registry

    s = registry.spec(name)
    if s.source == "halfcar_gym.agents" and not HAVE_RL:
        pytest.skip("learned policies need the [rl] extra")
    env = s.make_env()
    try:
        s.check_env(env)                       # its own env passes its own check
        policy = registry.make(name, env)
        obs, _ = env.reset(seed=0)
        getattr(policy, "reset", lambda: None)()
        action = np.asarray(policy.act(obs), dtype=np.float64)
        assert action.shape == env.action_space.shape
        assert np.all(np.isfinite(action))
        assert env.action_space.contains(action.astype(env.action_space.dtype)), action
    finally:
        env.close()


@pytest.mark.parametrize("name, env_id, env_kwargs, says", [
    ("hinf-active", "halfcar_gym/HalfCarMR-v0", {}, "HalfCarActive"),
    ("soft", "halfcar_gym/HalfCarActive-v0", {}, "HalfCarMR"),
    ("mpc-preview", "halfcar_gym/HalfCarMR-v0", {"preview_distance": 0.0, "preview_points": 0}, "preview"),
    ("sac-preview", "halfcar_gym/HalfCarMR-v0", {}, "20 ms"),                       # decides every 20 ms
    ("sac-force-preview-memory", "halfcar_gym/HalfCarMR-v0", {}, "observation"),    # 45 entries, default 23
])
def test_a_policy_refuses_an_env_it_was_not_made_for(name, env_id, env_kwargs, says):
    """The check runs before the policy is built, so it needs no torch for the learned ones."""
    import gymnasium as gym

    from halfcar_gym import registry

    if name not in registry.names():
        pytest.skip(f"{name!r} is not registered in this installation")
    env = gym.make(env_id, **env_kwargs)
    try:
        with pytest.raises(ValueError, match=says):
            registry.make(name, env)
    finally:
        env.close()


def _plugin_spec(name: str):
    """A third-party policy: the maximum current on both MR dampers (normalised action 1), on the
    default MR env; it has only the interface the evaluation needs (``predict``, ``reset``)."""
    from halfcar_gym.registry import PolicySpec

    class FullCurrent:
        def __init__(self, env):
            self.shape = env.action_space.shape[-1:]

        def reset(self):
            pass

        def predict(self, observation, state=None, episode_start=None, deterministic=True):
            import numpy as np

            obs = np.asarray(observation)
            return np.ones(obs.shape[:-1] + self.shape, dtype=np.float32), state

        def act(self, observation):
            return self.predict(observation)[0]

    return PolicySpec(name=name, factory=FullCurrent, env_id="halfcar_gym/HalfCarMR-v0", source="plugin-test")


@pytest.fixture
def fresh_registry(monkeypatch):
    """The registry's caches emptied for the test and restored after it."""
    from halfcar_gym import registry

    monkeypatch.setattr(registry, "_SPECS", None)
    monkeypatch.setattr(registry, "_EXTRA", {})
    return registry


def test_a_registered_policy_reaches_the_benchmark(fresh_registry):
    """A policy added with ``registry.register`` is among the benchmark's default policies, and a
    benchmark cell of it equals the one of ``hard`` (the same maximum currents, the same roads)."""
    import numpy as np

    from halfcar_gym.cli.benchmark import default_policies
    from halfcar_gym.evaluation.benchmark import run_cell
    from halfcar_gym.evaluation.cells import Cell

    fresh_registry.register(_plugin_spec("plugin-full-current"))
    assert "plugin-full-current" in default_policies()
    with pytest.raises(ValueError, match="already registered"):
        fresh_registry.register(_plugin_spec("plugin-full-current"))
    cell = {"speed": 10.0, "speed_index": 0, "realizations": 2, "duration": 0.2, "transient": 0.05, "seed": 3}
    plugin, hard = (run_cell(Cell(policy=p, **cell)) for p in ("plugin-full-current", "hard"))
    assert plugin["env_id"] == hard["env_id"] and np.isfinite(plugin["J"])
    np.testing.assert_allclose(plugin["J_per_road"], hard["J_per_road"], rtol=1e-12)


def test_an_entry_point_of_another_package_reaches_the_benchmark(fresh_registry, monkeypatch, tmp_path):
    """A package that declares ``[project.entry-points."halfcar_gym.policies"]`` (simulated: an
    extra entry point of the group, naming a module on sys.path) adds its policies to the
    benchmark's defaults, after the project's own."""
    from importlib.metadata import EntryPoint

    from halfcar_gym.cli.benchmark import default_policies

    (tmp_path / "halfcar_plugin_demo.py").write_text(
        "import test_structure\n"
        "def policy_specs():\n"
        "    return [test_structure._plugin_spec('plugin-entry-point')]\n")
    monkeypatch.syspath_prepend(str(tmp_path))
    monkeypatch.syspath_prepend(str(Path(__file__).parent))
    real = fresh_registry.entry_points

    def entry_points(group=None, **kw):
        found = list(real(group=group, **kw))
        if group == fresh_registry.ENTRY_POINT_GROUP:
            found.append(EntryPoint("demo", "halfcar_plugin_demo:policy_specs", group))
        return found

    monkeypatch.setattr(fresh_registry, "entry_points", entry_points)
    policies = default_policies()
    assert policies[-1] == "plugin-entry-point"
    assert set(policies) >= {"soft", "skyhook", "hinf-active"}
    assert fresh_registry.spec("plugin-entry-point").source == "plugin-test"

