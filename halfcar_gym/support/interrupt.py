"""Clean interruption of long runs: SIGINT or SIGTERM stops them at once, no worker outlives them.

The long commands (benchmark, reproduce, weights, train) save finished results atomically as they
go.  Stopping one must keep those and drop what is in flight, fast, and say how to resume:

* :func:`interruptible` (entered by the command line) turns SIGTERM into the same
  KeyboardInterrupt as SIGINT; :func:`exit_code` is then 128 + the signal's number (130, 143).
  Signals that arrive together (``timeout`` signals the process and then its group; a fast
  double Ctrl-C) count as one; a signal more than :data:`COALESCE` s after the first ends the
  process at once, after the one line of :func:`announce`.
* :func:`on_interrupt` turns a KeyboardInterrupt in a long loop into :class:`Interrupted`,
  whose text says what is saved and how to resume.
* :func:`announce` prints that line once, however many signals arrive.
* :func:`deferred` holds the signals while a result is written, so that a file set is either
  written completely or not at all (each file itself is written through a rename).
* :class:`WorkerPool` is a process pool whose workers ignore SIGINT (the parent handles it) and
  exit by themselves when the parent dies, even by ``kill -9``; leaving its ``with`` block by an
  exception cancels the queued cells and terminates the workers instead of waiting for them.
"""

from __future__ import annotations

import ctypes
import os
import signal
import sys
import threading
import time
from collections.abc import Callable, Iterator
from concurrent.futures import ProcessPoolExecutor
from contextlib import contextmanager

__all__ = ["Interrupted", "interruptible", "exit_code", "on_interrupt", "announce", "deferred", "WorkerPool",
           "close_progress_bars"]

SIGNALS = (signal.SIGINT, signal.SIGTERM)
PARENT_POLL = 0.2          # [s] period at which a worker checks that its parent lives
COALESCE = 1.0             # [s] signals this close to the first one are the same interruption
GENERIC_RESUME = "run the same command again to resume"

_received: list[int] = []      # the signals received since interruptible() was entered
_first_at: list[float] = []    # when the first one arrived (time.monotonic)
_name: list[str] = []          # the command interruptible() was entered for
_describers: list[Callable[[], str]] = []    # what the open on_interrupt blocks would say
_described: list[str] = []     # what the last on_interrupt block said
_announced: list[bool] = []    # announce() has printed its line


class Interrupted(KeyboardInterrupt):
    """A long run stopped by SIGINT or SIGTERM; its text says what is saved and how to resume."""


def _describe() -> str:
    """What is saved and how to resume, as the innermost open :func:`on_interrupt` says it."""
    if _described:
        return _described[-1]
    try:
        return _describers[-1]() if _describers else GENERIC_RESUME
    except Exception:          # noqa: BLE001 - a last word must not fail
        return GENERIC_RESUME


def announce(text: str | None = None) -> None:
    """Print ``<command>: interrupted; <text>`` on stderr, once per :func:`interruptible` block
    (``text`` default: what the innermost :func:`on_interrupt` block says)."""
    if _announced:
        return
    _announced.append(True)
    name = _name[-1] if _name else "halfcar-gym"
    sys.stderr.write(f"{name}: interrupted; {text if text is not None else _describe()}\n")
    sys.stderr.flush()


def _raise_interrupt(signum, frame) -> None:
    if _received:
        if time.monotonic() - _first_at[0] < COALESCE:
            return                     # the same interruption, delivered twice
        close_progress_bars()
        announce()                     # a second interruption while the first is handled: stop now
        os._exit(128 + _received[0])
    _received.append(signum)
    _first_at.append(time.monotonic())
    raise KeyboardInterrupt


@contextmanager
def interruptible(name: str = "halfcar-gym") -> Iterator[None]:
    """SIGINT and SIGTERM raise KeyboardInterrupt in the block (see the module docstring for
    signals that follow); ``name`` begins the line of :func:`announce`.

    Only the main thread can set signal handlers; elsewhere the block runs unchanged.
    """
    for state in (_received, _first_at, _name, _described, _announced):
        state.clear()
    _name.append(name)
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    previous = {s: signal.signal(s, _raise_interrupt) for s in SIGNALS}
    try:
        yield
    finally:
        for s, handler in previous.items():
            signal.signal(s, signal.SIG_DFL if handler is None else handler)


def exit_code() -> int:
    """The conventional exit code after an interruption: 128 + the signal (130 SIGINT, 143 SIGTERM)."""
    return 128 + (_received[0] if _received else signal.SIGINT)


@contextmanager
def on_interrupt(describe: str | Callable[[], str]) -> Iterator[None]:
    """A KeyboardInterrupt in the block becomes :class:`Interrupted` with ``describe``'s text
    (what is saved, how to resume), computed when it happens; also usable as a decorator."""
    _describers.append(lambda: describe if isinstance(describe, str) else describe())
    try:
        yield
    except Interrupted:
        raise
    except KeyboardInterrupt as exc:
        _described.append(_describers[-1]())
        raise Interrupted(_described[-1]) from exc
    finally:
        _describers.pop()


@contextmanager
def deferred() -> Iterator[None]:
    """Hold SIGINT and SIGTERM until the block ends, then deliver the first one received.

    For writing a set of result files that must be complete together.  Outside the main thread,
    or over a handler not set from Python, the block runs unchanged.
    """
    if threading.current_thread() is not threading.main_thread() or None in map(signal.getsignal, SIGNALS):
        yield
        return
    held: list[int] = []
    previous = {s: signal.signal(s, lambda signum, frame: held.append(signum)) for s in SIGNALS}
    try:
        yield
    finally:
        for s, handler in previous.items():
            signal.signal(s, handler)
        if held:
            signal.raise_signal(held[0])


def _killed_with_parent() -> None:
    """Linux: the kernel kills this process when its parent dies (``prctl(PR_SET_PDEATHSIG)``)."""
    if sys.platform.startswith("linux"):
        try:
            ctypes.CDLL(None, use_errno=True).prctl(1, int(signal.SIGKILL))      # 1 = PR_SET_PDEATHSIG
        except (OSError, AttributeError):
            pass


def _one_thread() -> None:
    """A pool worker computes on one thread: the workers themselves use the cores (numba's
    kernels, torch and BLAS would otherwise each start one thread per core in every worker)."""
    os.environ.update(OMP_NUM_THREADS="1", OPENBLAS_NUM_THREADS="1", MKL_NUM_THREADS="1")
    numba = sys.modules.get("numba")
    if numba is not None:
        numba.set_num_threads(1)
    torch = sys.modules.get("torch")
    if torch is not None:
        torch.set_num_threads(1)


def _die_with_parent(creator: int) -> None:
    """Pool initializer: ignore SIGINT, and exit as soon as the parent process is gone.

    On Linux the kernel kills the worker when its parent dies (:func:`_killed_with_parent`); on
    every POSIX system a daemon thread also polls the parent every :data:`PARENT_POLL` s (it
    needs the GIL, which the stepping loops give back at every step).
    """
    signal.signal(signal.SIGINT, signal.SIG_IGN)       # Ctrl-C reaches the whole group: the parent acts
    signal.signal(signal.SIGTERM, signal.SIG_DFL)      # a forked worker inherits the parent's handler
    _one_thread()
    if os.name != "posix":
        return
    _killed_with_parent()
    parent = os.getppid()             # the creator, or a fork server that exits with it

    def alive() -> bool:
        if os.getppid() != parent:
            return False
        try:
            os.kill(creator, 0)
        except ProcessLookupError:
            return False
        except PermissionError:
            pass
        return True

    def watch() -> None:
        while alive():
            time.sleep(PARENT_POLL)
        os._exit(1)

    if not alive():
        os._exit(1)
    threading.Thread(target=watch, name="parent-watch", daemon=True).start()


class WorkerPool(ProcessPoolExecutor):
    """A process pool for long runs (see the module docstring); use it in a ``with`` block."""

    def __init__(self, max_workers: int):
        super().__init__(max_workers=max_workers, initializer=_die_with_parent, initargs=(os.getpid(),))

    def stop(self, timeout: float = 1.0) -> None:
        """Cancel the queued work and terminate the workers without waiting for running tasks."""
        processes = list((self._processes or {}).values())
        self.shutdown(wait=False, cancel_futures=True)
        for p in processes:
            p.terminate()
        for p in processes:
            p.join(timeout)
            if p.is_alive():
                p.kill()
                p.join()

    def __exit__(self, exc_type, exc, tb):
        if exc_type is None:
            self.shutdown(wait=True)
        else:
            self.stop()
        return False


def close_progress_bars() -> None:
    """Close the open tqdm bars, so that a message after an interruption starts on its own line."""
    tqdm = sys.modules.get("tqdm")
    for bar in list(getattr(getattr(tqdm, "tqdm", None), "_instances", ())):
        bar.close()
