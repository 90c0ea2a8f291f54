"""The wheel as a user gets it: one top-level import package holding every shipped policy file,
installed into a fresh virtual environment outside the repository, where the shipped policies
load and drive their own environments deterministically and the benchmark runs beside PyPI's
``baselines`` and ``agents`` packages.

The wheel is built from a copy of the git-tracked files (as a release would be, and without
writing build folders into the checkout).  The fresh environment gets the wheel with
``--no-deps``; its dependencies (numpy, gymnasium, torch, ...) come from the running
environment's site-packages through a ``.pth`` line, which adds that folder to ``sys.path``
without running its ``.pth`` files, so the development install's finder stays out.
"""

from __future__ import annotations

import hashlib
import importlib.util
import json
import os
import shutil
import subprocess
import sys
import sysconfig
import time
import zipfile
from pathlib import Path

import pytest
from conftest import ROOT

PACKAGE = "halfcar_gym"
HAVE_RL = importlib.util.find_spec("stable_baselines3") is not None
#: PyPI's projects that own the generic names of the repository's policy folders (pure sdists)
PYPI_NAMESAKES = ("baselines==0.1.5", "agents==1.4.0")
#: a folder of agents/policies holding config.json and one of these is a shipped policy
POLICY_MARKERS = ("model.zip", "law.json", "schedule.json", "average.json")

pytestmark = pytest.mark.skipif(shutil.which("git") is None or not (ROOT / ".git").exists(),
                                reason="needs a git checkout (the wheel is built from the tracked files)")


def _git_files(*paths: str) -> list[str]:
    out = subprocess.run(["git", "ls-files", "-z", "--", *paths], cwd=ROOT, capture_output=True, check=True)
    return [f for f in out.stdout.decode().split("\0") if f and (ROOT / f).is_file()]


def _sha256(data: bytes) -> str:
    return hashlib.sha256(data).hexdigest()


def _pip(*args: str, timeout: float = 600) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "pip", "--disable-pip-version-check", *args],
                          capture_output=True, text=True, timeout=timeout)


@pytest.fixture(scope="module")
def wheel(tmp_path_factory) -> Path:
    """The wheel built from the checkout's tracked files (working-tree contents)."""
    tmp = tmp_path_factory.mktemp("wheel")
    src = tmp / "src"
    for f in _git_files():
        (src / f).parent.mkdir(parents=True, exist_ok=True)
        shutil.copy2(ROOT / f, src / f)
    res = _pip("wheel", "--no-deps", "--no-build-isolation", str(src), "-w", str(tmp / "dist"))
    assert res.returncode == 0, res.stdout[-2000:] + res.stderr[-3000:]
    wheels = list((tmp / "dist").glob("*.whl"))
    assert len(wheels) == 1, wheels
    return wheels[0]


def test_wheel_has_one_top_level_package(wheel):
    with zipfile.ZipFile(wheel) as z:
        names = z.namelist()
        dist_info = {n.split("/")[0] for n in names if n.split("/")[0].endswith(".dist-info")}
        assert len(dist_info) == 1 and next(iter(dist_info)).startswith("halfcar_gym-"), dist_info
        (info,) = dist_info
        top_level = {n.split("/")[0] for n in names} - dist_info
        record = {line.split(",")[0] for line in z.read(f"{info}/RECORD").decode().splitlines() if line}
    assert top_level == {PACKAGE}, f"top-level names in the wheel: {sorted(top_level)}"
    assert record == set(names), "RECORD and the archive disagree: " + str(sorted(record ^ set(names))[:10])
    assert not [n for n in names if n.split("/")[0] in ("agents", "baselines")]


def test_wheel_holds_every_shipped_policy_file(wheel):
    """Every tracked file under agents/policies/ (members of schedules and averages included) is
    in the wheel under halfcar_gym/agents/policies/, with the same bytes."""
    tracked = _git_files("agents/policies")
    assert tracked, "no tracked policy files"
    with zipfile.ZipFile(wheel) as z:
        inside = set(z.namelist())
        missing = [f for f in tracked if f"{PACKAGE}/{f}" not in inside]
        assert not missing, f"{len(missing)} of {len(tracked)} policy files are not in the wheel: {missing}"
        differ = [f for f in tracked if _sha256(z.read(f"{PACKAGE}/{f}")) != _sha256((ROOT / f).read_bytes())]
    assert not differ, f"policy files whose bytes differ in the wheel: {differ}"


def _shipped_policies() -> list[str]:
    """The shipped policies, read from the tracked files: folders of agents/policies/ with
    config.json and a model, law, schedule or average directly inside."""
    by_folder: dict[str, set[str]] = {}
    for f in _git_files("agents/policies"):
        parts = Path(f).parts
        if len(parts) == 4:
            by_folder.setdefault(parts[2], set()).add(parts[3])
    return sorted(n for n, files in by_folder.items() if "config.json" in files and files & set(POLICY_MARKERS))


class FreshVenv:
    """A virtual environment in a temporary folder with the wheel installed and the running
    environment's site-packages on its path."""

    def __init__(self, folder: Path, wheel: Path):
        self.folder = folder
        self.prefix = folder / "venv"
        subprocess.run([sys.executable, "-m", "venv", "--without-pip", str(self.prefix)], check=True, timeout=120)
        self.python = self.prefix / "bin" / "python"
        # install before the .pth exists, so that pip sees no halfcar-gym already installed
        self.pip("install", "--no-deps", "--no-index", str(wheel))
        purelib = self.query("import sysconfig; print(sysconfig.get_paths()['purelib'])").strip()
        self.site_packages = Path(purelib)
        ours = {sysconfig.get_paths()["purelib"], sysconfig.get_paths()["platlib"]}
        (self.site_packages / "_running_env_dependencies.pth").write_text("\n".join(sorted(ours)) + "\n")

    def env(self) -> dict[str, str]:
        env = {k: v for k, v in os.environ.items() if k not in ("PYTHONPATH", "VIRTUAL_ENV", "PYTHONHOME")}
        env["MPLBACKEND"] = "Agg"
        env["PATH"] = f"{self.prefix / 'bin'}{os.pathsep}{env.get('PATH', '')}"
        return env

    def pip(self, *args: str) -> subprocess.CompletedProcess:
        res = _pip("--python", str(self.python), *args)
        assert res.returncode == 0, res.stdout[-2000:] + res.stderr[-3000:]
        return res

    def run(self, *argv: str, timeout: float = 600) -> subprocess.CompletedProcess:
        return subprocess.run(list(argv), cwd=self.folder, env=self.env(), capture_output=True, text=True,
                              timeout=timeout)

    def query(self, code: str, timeout: float = 600) -> str:
        res = self.run(str(self.python), "-c", code, timeout=timeout)
        assert res.returncode == 0, res.stderr[-4000:]
        return res.stdout


@pytest.fixture(scope="module")
def venv(wheel, tmp_path_factory) -> FreshVenv:
    return FreshVenv(tmp_path_factory.mktemp("fresh"), wheel)


def test_fresh_venv_imports_the_wheel_not_the_checkout(venv):
    out = json.loads(venv.query(
        "import json, halfcar_gym, halfcar_gym.baselines, halfcar_gym.agents\n"
        "print(json.dumps([halfcar_gym.__file__, halfcar_gym.baselines.__file__, halfcar_gym.agents.__file__]))\n"))
    for f in out:
        assert Path(f).resolve().is_relative_to(venv.site_packages.resolve()), f"{f} is not from the fresh venv"
        assert not Path(f).resolve().is_relative_to(ROOT.resolve())


#: run in the fresh venv: every shipped policy, listed and loaded, drives its own env twice from
#: the same seed; prints the list, the policy folder and per policy its env id and whether the two
#: action sequences are equal (or the error that stopped it)
DRIVE = """
import json, traceback
import numpy as np
import halfcar_gym.agents as agents
from halfcar_gym import registry
STEPS = 6
out = {"available": agents.available(), "policy_dir": str(agents.POLICY_DIR), "runs": {}}
for name in agents.available():
    try:
        s = registry.spec(name)
        runs = []
        for _ in range(2):
            env = s.make_env()
            policy = registry.make(name, env)          # loaded from its files, checked against env
            obs, _ = env.reset(seed=7)
            getattr(policy, "reset", lambda: None)()
            acts = []
            for _ in range(STEPS):
                a = np.asarray(policy.act(obs))
                acts.append(a.copy())
                obs, _, term, trunc, _ = env.step(a)
                assert not (term or trunc)
            env.close()
            runs.append(np.array(acts))
        same = runs[0].shape == runs[1].shape and bool(np.array_equal(runs[0], runs[1]))
        out["runs"][name] = {"env_id": s.env_id, "same": same, "shape": list(runs[0].shape),
                             "finite": bool(np.isfinite(runs[0]).all())}
    except Exception as exc:
        out["runs"][name] = {"error": f"{type(exc).__name__}: {exc}",
                             "where": traceback.format_exc().splitlines()[-3:]}
print(json.dumps(out))
"""


@pytest.mark.slow
@pytest.mark.rl
@pytest.mark.skipif(not HAVE_RL, reason="the learned policies need the [rl] extra")
def test_shipped_policies_load_and_drive_their_env_deterministically(venv):
    """The same policy files, env and seed give the same actions, computed twice in one process
    with the same shapes (so bit-equality is guaranteed by construction)."""
    out = json.loads(venv.query(DRIVE).strip().splitlines()[-1])
    assert Path(out["policy_dir"]).resolve().is_relative_to(venv.site_packages.resolve())
    assert out["available"] == _shipped_policies()
    assert set(out["runs"]) == set(out["available"])
    failed = {n: r for n, r in out["runs"].items() if "error" in r}
    assert not failed, f"{len(failed)} of {len(out['runs'])} shipped policies fail in the fresh venv:\n" + \
        "\n".join(f"  {n}: {r['error']}" for n, r in failed.items())
    for name, r in out["runs"].items():
        assert r["env_id"].startswith("halfcar_gym/"), (name, r)
        assert r["shape"][0] == 6 and r["finite"], (name, r)
        assert r["same"], f"{name}: two runs from the same seed gave different actions"


@pytest.mark.slow
def test_benchmark_runs_beside_pypi_baselines_and_agents(venv, tmp_path):
    """PyPI's ``baselines`` (OpenAI) and ``agents`` (TensorFlow Agents) installed ``--no-deps``
    into the same environment take the top-level names; ``halfcar-gym benchmark`` still runs."""
    downloads = tmp_path / "pypi"
    res = _pip("download", "--no-deps", *PYPI_NAMESAKES, "-d", str(downloads), timeout=300)
    if res.returncode != 0:
        pytest.skip(f"package index unreachable for {PYPI_NAMESAKES}: {res.stderr.strip().splitlines()[-1:]}")
    venv.pip("install", "--no-deps", "--no-index", "--no-build-isolation", *map(str, sorted(downloads.iterdir())))
    origins = json.loads(venv.query(
        "import importlib.util, json\n"
        "print(json.dumps({n: importlib.util.find_spec(n).origin for n in "
        "('baselines', 'agents', 'halfcar_gym.baselines', 'halfcar_gym.agents')}))\n"))
    for name in ("baselines", "agents"):            # the namesakes are really there, and are not ours
        assert Path(origins[name]).resolve().is_relative_to(venv.site_packages.resolve()), origins
        assert Path(origins[name]).parent.name == name and origins[name] != origins[f"halfcar_gym.{name}"]
    out = tmp_path / "bench"
    start = time.perf_counter()
    res = venv.run(str(venv.prefix / "bin" / "halfcar-gym"), "benchmark", "--policies", "soft,skyhook",
                   "--speeds", "10", "--realizations", "2", "--duration", "0.5", "--transient", "0.1",
                   "--out", str(out))
    elapsed = time.perf_counter() - start
    assert res.returncode == 0, res.stdout[-2000:] + res.stderr[-4000:]
    header, *rows = [line.split(",") for line in (out / "benchmark.csv").read_text().splitlines()]
    assert header[:3] == ["policy", "speed", "roads"]
    assert sorted(r[:3] for r in rows) == [["skyhook", "10", "2"], ["soft", "10", "2"]]
    print(f"halfcar-gym benchmark in the fresh venv: {elapsed:.1f} s")
