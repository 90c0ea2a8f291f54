"""Interruption of long commands with real signals on a real process tree (Linux /proc).

SIGINT (to the process group, as Ctrl-C in a terminal) or SIGTERM (to the command) stops it within
seconds with one line saying how to resume and exit code 128 + signal; no pool worker outlives
its parent, also after ``kill -9``; the finished cells stay and a second run completes the grid.
"""

from __future__ import annotations

import json
import os
import pickle
import re
import signal
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import pytest

from halfcar_gym.evaluation.benchmark import run_grid
from halfcar_gym.support.interrupt import Interrupted, deferred, exit_code, interruptible

pytestmark = pytest.mark.skipif(not any(Path("/proc/self/task").glob("*/children")),
                                reason="needs Linux /proc/<pid>/task/<tid>/children")

STOP_LIMIT = 5.0     # [s] the target is 2 s; slack for a loaded 2-core machine
GRID = ["--policies", "soft,hard", "--speeds", "6,12", "--realizations", "2", "--duration", "30",
        "--transient", "0.2", "--workers", "2"]
CELLS = 4


def _start_time(pid: int) -> int | None:
    """Start time of a live (not zombie) process [clock ticks after boot], None if it is gone."""
    try:
        stat = Path(f"/proc/{pid}/stat").read_text()
    except OSError:
        return None
    fields = stat[stat.rindex(")") + 2:].split()     # after "pid (comm) "
    return None if fields[0] in "ZX" else int(fields[19])


def _children(pid: int) -> dict[int, int]:
    """The live children of ``pid``: pid -> start time (so that a reused pid is not mistaken)."""
    kids = set()
    for f in Path(f"/proc/{pid}/task").glob("*/children"):
        try:
            kids |= {int(x) for x in f.read_text().split()}
        except OSError:
            pass
    return {k: t for k in kids if (t := _start_time(k)) is not None}


def _alive(procs: dict[int, int]) -> list[int]:
    return [p for p, t in procs.items() if _start_time(p) == t]


def _wait_for(what: str, predicate, timeout: float, proc: subprocess.Popen | None = None) -> float:
    """Poll ``predicate`` until true; the time it took [s]; fails on timeout or if ``proc`` ends."""
    t0 = time.monotonic()
    while not predicate():
        if proc is not None and proc.poll() is not None:
            pytest.fail(f"the command ended before {what} (exit {proc.returncode}): {proc.stderr_path.read_text()}")
        if time.monotonic() - t0 > timeout:
            pytest.fail(f"{what}: not within {timeout} s")
        time.sleep(0.02)
    return time.monotonic() - t0


@pytest.fixture
def launch(tmp_path):
    """Start ``halfcar-gym ARGS`` in its own process group; the group is killed at teardown."""
    started = []

    def start(*args: str) -> subprocess.Popen:
        env = dict(os.environ, PYTHONPATH=str(Path(__file__).resolve().parents[1]), MPLBACKEND="Agg")
        err = tmp_path / f"stderr{len(started)}.txt"            # a file: workers may hold it open
        with err.open("w") as f:
            proc = subprocess.Popen([sys.executable, "-m", "halfcar_gym.cli", *args], stdout=subprocess.DEVNULL,
                                    stderr=f, env=env, start_new_session=True)
        proc.stderr_path = err
        started.append(proc)
        return proc

    yield start
    for proc in started:
        try:
            os.killpg(proc.pid, signal.SIGKILL)       # the command's own group: it and its workers
        except ProcessLookupError:
            pass
        proc.wait()


def _cells(out: Path) -> dict[str, str]:
    return {p.name: p.read_text() for p in (out / "cells").glob("*.json")}


def _stop(proc: subprocess.Popen, sig: int) -> tuple[float, str]:
    """Send ``sig`` (SIGINT to the group as a terminal does, others to the command); the time to
    exit [s] and its stderr."""
    t0 = time.monotonic()
    if sig == signal.SIGINT:
        os.killpg(proc.pid, sig)
    else:
        proc.send_signal(sig)
    try:
        proc.wait(timeout=60)
    except subprocess.TimeoutExpired:
        pytest.fail(f"signal {sig} did not stop the command within 60 s")
    return time.monotonic() - t0, proc.stderr_path.read_text()


@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM], ids=["SIGINT", "SIGTERM"])
def test_a_signal_stops_the_benchmark_and_its_workers_at_once(launch, tmp_path, sig):
    out = tmp_path / "bench"
    proc = launch("benchmark", *GRID, "--out", str(out))
    _wait_for("a first cell", lambda: _cells(out), 120, proc)
    workers = _children(proc.pid)
    assert len(workers) >= 2, "both pool workers run"
    elapsed, err = _stop(proc, sig)
    print(f"\n{signal.Signals(sig).name}: the benchmark stopped {elapsed:.2f} s after the signal")
    assert proc.returncode == 128 + sig
    assert elapsed < STOP_LIMIT
    assert not _alive(workers), "no worker outlives the command"
    assert "Traceback" not in err
    lines = [line for line in err.splitlines() if "resume" in line]
    assert len(lines) == 1, err
    saved = _cells(out)
    assert re.fullmatch(rf"halfcar-gym benchmark: interrupted; {len(saved)} of {CELLS} cells saved in "
                        rf"{re.escape(str(out))}; run the same command again to resume", lines[0]), lines[0]
    assert 1 <= len(saved) < CELLS, "interrupted mid-run"
    for text in saved.values():
        json.loads(text)                                             # complete files only
    assert not list((out / "cells").glob(".*")), "no temporary file left"


def test_signals_that_arrive_together_print_the_one_line(launch, tmp_path):
    """``timeout -s INT`` signals the command and then its group, a fast double Ctrl-C does the
    same: the two are one interruption, with its one resume line and exit code 130."""
    out = tmp_path / "bench"
    proc = launch("benchmark", *GRID, "--out", str(out))
    _wait_for("a first cell", lambda: _cells(out), 120, proc)
    proc.send_signal(signal.SIGINT)
    elapsed, err = _stop(proc, signal.SIGINT)
    assert proc.returncode == 130 and elapsed < STOP_LIMIT
    assert "Traceback" not in err
    lines = [line for line in err.splitlines() if "resume" in line]
    assert len(lines) == 1, err
    assert re.fullmatch(rf"halfcar-gym benchmark: interrupted; {len(_cells(out))} of {CELLS} cells saved in "
                        rf"{re.escape(str(out))}; run the same command again to resume", lines[0]), lines[0]


def test_a_late_second_signal_ends_the_process_with_the_one_line(monkeypatch, capsys):
    """In-process: a signal after COALESCE s while the first is still handled ends the process
    at once (os._exit), after the line of the innermost on_interrupt block."""
    from halfcar_gym.support import interrupt

    exits = []
    monkeypatch.setattr(interrupt.os, "_exit", lambda code: exits.append(code))
    monkeypatch.setattr(interrupt, "COALESCE", 0.0)
    with interruptible("halfcar-gym test"):
        with pytest.raises(Interrupted):
            with interrupt.on_interrupt(lambda: "3 of 4 cells saved; run the same command again to resume"):
                try:
                    os.kill(os.getpid(), signal.SIGINT)
                    time.sleep(0.05)
                finally:                              # the first is being handled: a second arrives
                    os.kill(os.getpid(), signal.SIGINT)
                    time.sleep(0.05)
        interrupt.announce(interrupt.GENERIC_RESUME)         # the command line's own line: not repeated
    assert exits == [130]
    assert capsys.readouterr().err == ("halfcar-gym test: interrupted; 3 of 4 cells saved; run the same command "
                                       "again to resume\n")


def test_workers_exit_by_themselves_after_kill_9_and_the_run_resumes(launch, tmp_path):
    out = tmp_path / "bench"
    proc = launch("benchmark", *GRID, "--out", str(out))
    _wait_for("a first cell", lambda: _cells(out), 120, proc)
    workers = _children(proc.pid)
    assert len(workers) >= 2 and len(_alive(workers)) == len(workers)
    proc.kill()
    proc.wait()
    gone = _wait_for("the workers' exit", lambda: not _alive(workers), 5.0)
    print(f"\nkill -9: {len(workers)} workers alive before, all gone {gone:.2f} s after their parent")
    saved = _cells(out)
    assert 1 <= len(saved) < CELLS
    env = dict(os.environ, PYTHONPATH=str(Path(__file__).resolve().parents[1]), MPLBACKEND="Agg")
    again = subprocess.run([sys.executable, "-m", "halfcar_gym.cli", "benchmark", *GRID, "--out", str(out),
                            "--json"], capture_output=True, text=True, env=env, timeout=300)
    assert again.returncode == 0, again.stderr
    records = json.loads(again.stdout)
    assert len(records) == CELLS and len(_cells(out)) == CELLS
    assert {k: v for k, v in _cells(out).items() if k in saved} == saved, "finished cells are kept as they were"


def test_the_parent_watch_alone_ends_orphaned_workers(tmp_path):
    """Without the Linux parent-death signal, the polling thread ends the workers of a killed parent."""
    script = textwrap.dedent("""
        import os, signal, sys, time
        from halfcar_gym.support import interrupt
        interrupt._killed_with_parent = lambda: None          # only the portable watch remains

        def busy(seconds):
            end = time.monotonic() + seconds
            while time.monotonic() < end:
                sum(range(1000))

        pool = interrupt.WorkerPool(2)
        futures = [pool.submit(busy, 60.0) for _ in range(2)]
        time.sleep(0.5)
        print(*pool._processes, flush=True)
        os.kill(os.getpid(), signal.SIGKILL)
    """)
    env = dict(os.environ, PYTHONPATH=str(Path(__file__).resolve().parents[1]))
    proc = subprocess.Popen([sys.executable, "-c", script], stdout=subprocess.PIPE, text=True, env=env,
                            start_new_session=True)
    try:
        pids = [int(x) for x in proc.stdout.readline().split()]
        workers = {p: t for p in pids if (t := _start_time(p)) is not None}
        proc.wait(timeout=30)
        assert proc.returncode == -signal.SIGKILL and len(pids) == 2
        gone = _wait_for("the workers' exit", lambda: not _alive(workers), 3.0)
        print(f"\nparent watch: workers gone {gone:.2f} s after their parent (poll period 0.2 s)")
    finally:
        try:
            os.killpg(proc.pid, signal.SIGKILL)
        except ProcessLookupError:
            pass
        proc.wait()


def test_weights_stops_after_a_whole_checkpoint_and_says_so(launch, tmp_path):
    out = tmp_path / "weights"
    proc = launch("weights", "--population", "8", "--generations", "30", "--preview-distance", "0",
                  "--out", str(out))
    ck = out / "checkpoint.pkl"
    _wait_for("a first checkpoint", ck.exists, 120, proc)
    elapsed, err = _stop(proc, signal.SIGTERM)
    print(f"\nSIGTERM: weights stopped {elapsed:.2f} s after the signal")
    assert proc.returncode == 143 and elapsed < STOP_LIMIT
    assert "Traceback" not in err
    lines = [line for line in err.splitlines() if "resume" in line]
    assert len(lines) == 1, err
    m = re.fullmatch(rf"halfcar-gym weights: interrupted; (\d+) of 30 generations saved in {re.escape(str(ck))}; "
                     r"run the same command again to resume", lines[0])
    assert m, lines[0]
    with open(ck, "rb") as f:
        saved = pickle.load(f)
    assert saved["algorithm"].n_gen - 1 == int(m.group(1)) >= 1     # the checkpoint holds what the line says
    assert not (out / "checkpoint.pkl.tmp").exists()


def test_a_signal_inside_deferred_arrives_after_the_block():
    """In-process: SIGTERM becomes KeyboardInterrupt, held until a file set is written."""
    written = []
    with interruptible():
        with pytest.raises(KeyboardInterrupt):
            with deferred():
                os.kill(os.getpid(), signal.SIGTERM)
                time.sleep(0.05)                       # the handler has run: it only held the signal
                written.append(True)
        assert written and exit_code() == 128 + signal.SIGTERM
    assert signal.getsignal(signal.SIGTERM) == signal.SIG_DFL


def test_an_interrupt_cancels_the_dask_futures(tmp_path):
    """KeyboardInterrupt after the first cell (as a signal held while it was written): the cell
    stays, the other cells' tasks leave the scheduler although the traceback still holds them."""
    distributed = pytest.importorskip("distributed")

    def interrupt(rec):
        raise KeyboardInterrupt

    with distributed.LocalCluster(n_workers=1, threads_per_worker=1, processes=False,
                                  dashboard_address=None) as cluster, distributed.Client(cluster) as client:
        saved = rf"^1 of 4 cells saved in {re.escape(str(tmp_path))}; run the same command again to resume$"
        with pytest.raises(Interrupted, match=saved) as caught:
            run_grid(["soft", "hard"], [6.0, 12.0], tmp_path, realizations=2, duration=3.0, transient=0.2,
                     scheduler=client, progress=False, on_done=interrupt)
        assert caught.tb is not None                   # the frames, and so the futures, are still held
        _wait_for("the scheduler's release of the tasks", lambda: not cluster.scheduler.tasks, 10.0)
    assert len(_cells(tmp_path)) == 1
