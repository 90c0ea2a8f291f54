"""Clean interruption of long runs: SIGINT or SIGTERM stops them at once, no worker outlives them.

The long commands (benchmark, reproduce, weights, train) save finished results atomically as they
go.  Stopping one must keep those and drop what is in flight, fast, and say how to resume:

* :func:`interruptible` (entered by the command line) turns SIGTERM into the same
  KeyboardInterrupt as SIGINT; :func:`exit_code` is then 128 + the signal's number (130, 143).
* :func:`on_interrupt` turns a KeyboardInterrupt in a long loop into :class:`Interrupted`,
  whose text says what is saved and how to resume.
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

__all__ = ["Interrupted", "interruptible", "exit_code", "on_interrupt", "deferred", "WorkerPool",
           "close_progress_bars"]

SIGNALS = (signal.SIGINT, signal.SIGTERM)
PARENT_POLL = 0.2          # [s] period at which a worker checks that its parent lives

_received: list[int] = []      # the signals received since interruptible() was entered


class Interrupted(KeyboardInterrupt):
    """A long run stopped by SIGINT or SIGTERM; its text says what is saved and how to resume."""


def _raise_interrupt(signum, frame) -> None:
    if _received:                      # a second signal while the first is handled: stop now
        os._exit(128 + signum)
    _received.append(signum)
    raise KeyboardInterrupt


@contextmanager
def interruptible() -> Iterator[None]:
    """SIGINT and SIGTERM raise KeyboardInterrupt in the block (a second one ends the process at once).

    Only the main thread can set signal handlers; elsewhere the block runs unchanged.
    """
    _received.clear()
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
    try:
        yield
    except Interrupted:
        raise
    except KeyboardInterrupt as exc:
        raise Interrupted(describe if isinstance(describe, str) else describe()) from exc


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


def _die_with_parent(creator: int) -> None:
    """Pool initializer: ignore SIGINT, and exit as soon as the parent process is gone.

    On Linux the kernel kills the worker when its parent dies (:func:`_killed_with_parent`); on
    every POSIX system a daemon thread also polls the parent every :data:`PARENT_POLL` s (it
    needs the GIL, which the stepping loops give back at every step).
    """
    signal.signal(signal.SIGINT, signal.SIG_IGN)       # Ctrl-C reaches the whole group: the parent acts
    signal.signal(signal.SIGTERM, signal.SIG_DFL)      # a forked worker inherits the parent's handler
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
