"""A one-line notice on stderr while numba compiles a kernel, once per process.

The compiled kernels are cached on disk (numba's ``cache=True``): after an installation the first
call of each one compiles it (seconds to a minute), later processes load it in a fraction of a
second.  :func:`first_call` runs such a call and, if it is still running after
:data:`NOTICE_AFTER` seconds, says why the program waits, once per process; later calls of a
dispatcher already used cost one set look-up.
"""

from __future__ import annotations

import sys
import threading
from collections.abc import Callable
from typing import Any

__all__ = ["NOTICE_AFTER", "NOTICE", "first_call", "ready"]

NOTICE_AFTER = 2.0      # [s] a first call that takes longer is compiling
NOTICE = ("halfcar-gym: compiling the half-car kernels, once per installation (up to a minute or two); "
          "later runs load them from numba's cache")

_ready: set[int] = set()       # id() of the dispatchers called in this process
_said = threading.Event()


def ready(kernel: Callable) -> bool:
    """Whether ``kernel`` has been called in this process (its code is compiled or loaded)."""
    return id(kernel) in _ready


def _say() -> None:
    if not _said.is_set():
        _said.set()
        sys.stderr.write(NOTICE + "\n")
        sys.stderr.flush()


def first_call(kernel: Callable, *args) -> Any:
    """``kernel(*args)``, with the notice on stderr if it takes longer than :data:`NOTICE_AFTER` s."""
    timer = threading.Timer(NOTICE_AFTER, _say)
    timer.daemon = True
    timer.start()
    try:
        return kernel(*args)
    finally:
        timer.cancel()
        _ready.add(id(kernel))
