"""Tests run against the checkout they live in.

The repository folders ``baselines/`` and ``agents/`` install as ``halfcar_gym.baselines`` and
``halfcar_gym.agents`` (``[tool.setuptools.package-dir]`` in pyproject.toml).  With
``PYTHONPATH=<checkout>``, ``halfcar_gym`` itself comes from the checkout, but the two mapped
subpackages would be found by the development install's finder, which may point at another
checkout.  :func:`install_source_layout` puts a finder first that maps them to this checkout's
folders; :data:`SOURCE_LAYOUT_PRELUDE` does the same in a subprocess (``python -c PRELUDE + code``).
"""

from __future__ import annotations

import importlib.util
import os
import sys
import tempfile
from importlib.abc import MetaPathFinder
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
#: import package -> repository folder, for the subpackages that do not live under halfcar_gym/
MAPPED = {"halfcar_gym.baselines": "baselines", "halfcar_gym.agents": "agents"}


class SourceLayoutFinder(MetaPathFinder):
    """Finds the mapped subpackages in the checkout at ``root``."""

    def __init__(self, root: Path):
        self.root = Path(root)

    def find_spec(self, fullname, path=None, target=None):
        folder = MAPPED.get(fullname)
        if folder is None:
            return None
        init = self.root / folder / "__init__.py"
        return importlib.util.spec_from_file_location(fullname, init, submodule_search_locations=[str(init.parent)])


def install_source_layout(root: Path = ROOT) -> None:
    """Put a :class:`SourceLayoutFinder` of ``root`` first on ``sys.meta_path`` (once)."""
    if not any(isinstance(f, SourceLayoutFinder) for f in sys.meta_path):
        sys.meta_path.insert(0, SourceLayoutFinder(root))


#: Python source that makes a fresh interpreter import the mapped subpackages from this checkout
#: (imports nothing of the project).
SOURCE_LAYOUT_PRELUDE = (
    f"import sys; sys.path.insert(0, {str(ROOT / 'tests')!r}); "
    f"from conftest import install_source_layout; install_source_layout(); sys.path.pop(0)\n"
)

install_source_layout()

# stable-baselines3 makes a new folder under the temporary directory for every model that logs
# nowhere; the tests' models share one
os.environ.setdefault("SB3_LOGDIR", os.path.join(tempfile.gettempdir(), "halfcar-gym-tests-sb3"))

# pytest-xdist runs one worker per core, so each worker computes on one thread, as the benchmark's
# worker processes do; the threaded kernel is tested on its own (test_reproducibility.py, -m slow)
if os.environ.get("PYTEST_XDIST_WORKER"):
    import numba

    numba.set_num_threads(1)


#: test files that spend minutes in fresh processes with empty caches on a new checkout (numba
#: compiling the kernels there): collected first, so that the workers run them beside the rest
#: instead of after it
STARTED_FIRST = ("test_reproducibility.py", "test_interrupt.py", "test_benchmark_scripts.py")


def pytest_collection_modifyitems(session, config, items):
    rank = {name: i for i, name in enumerate(STARTED_FIRST)}
    items.sort(key=lambda item: rank.get(item.path.name, len(rank)))      # stable: the rest keep their order
