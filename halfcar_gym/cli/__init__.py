"""The ``halfcar-gym`` command line: one module per subcommand in this package.

Each module ``halfcar_gym/cli/<name>.py`` defines ``register(subparsers)`` which adds its
parser and sets ``func`` (called with the parsed arguments; returns the exit code).
"""

from __future__ import annotations

import argparse
import importlib
import os
import pkgutil
import signal
import sys

#: the modules of the ``[rl]`` extra; a command that needs one says so in one line
RL_MODULES = ("torch", "stable_baselines3", "cma", "tensorboard")


class OneLineParser(argparse.ArgumentParser):
    """An argument parser whose errors are one line, ``halfcar-gym CMD: error: ...``, exit code 2."""

    def error(self, message: str):
        self.exit(2, f"{self.prog}: error: {message}\n")

    def parse_args(self, args=None, namespace=None):
        """As argparse's, but a stray argument is reported by the subcommand that was given it."""
        parsed, extras = self.parse_known_args(args, namespace)
        if extras:
            cmd = getattr(parsed, "command", None)
            self.exit(2, f"{self.prog}{f' {cmd}' if cmd else ''}: error: unrecognized arguments: {' '.join(extras)}\n")
        return parsed


def build_parser() -> argparse.ArgumentParser:
    """The top-level parser with every subcommand module found in this package."""
    parser = OneLineParser(
        prog="halfcar-gym",
        description="Nonlinear half car with MR dampers on a random road (SI units throughout).",
    )
    from halfcar_gym import __version__

    parser.add_argument("--version", action="version", version=f"halfcar-gym {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    for mod in sorted(m.name for m in pkgutil.iter_modules(__path__) if not m.name.startswith("_")):
        importlib.import_module(f"{__name__}.{mod}").register(sub)
    return parser


def main(argv: list[str] | None = None) -> int:
    """Entry point of the ``halfcar-gym`` script.

    SIGINT or SIGTERM stops a command with one line on stderr saying what is saved and how to
    resume, and exit code 130 or 143.
    """
    parser = build_parser()
    args = parser.parse_args(argv)
    if not getattr(args, "func", None):
        parser.print_help()
        return 2
    from halfcar_gym.support.interrupt import (
        GENERIC_RESUME,
        Interrupted,
        announce,
        close_progress_bars,
        exit_code,
        interruptible,
    )

    with interruptible(f"halfcar-gym {args.command}"):         # SIGTERM stops a command as Ctrl-C does
        try:
            return int(args.func(args) or 0)
        except ValueError as exc:     # bad input: one clear line, no traceback
            close_progress_bars()
            print(f"halfcar-gym {args.command}: error: {exc}", file=sys.stderr)
            return 2
        except ModuleNotFoundError as exc:
            if (exc.name or "").split(".")[0] not in RL_MODULES:
                raise
            close_progress_bars()
            print(f"halfcar-gym {args.command}: error: needs the [rl] extra ({exc.name} is not installed): "
                  f"pip install \"halfcar-gym[rl]\"", file=sys.stderr)
            return 2
        except KeyboardInterrupt as exc:      # one line saying how to resume, exit code 128 + signal
            close_progress_bars()
            announce(str(exc) if isinstance(exc, Interrupted) else GENERIC_RESUME)
            return exit_code()


def script() -> None:
    """The console script: :func:`main`, then exit.  After an interruption every result is
    already on disk (written whole, with signals held), so the process ends at once instead of
    tearing the interpreter down (torch alone takes seconds)."""
    code = main()
    if code in (128 + signal.SIGINT, 128 + signal.SIGTERM):
        sys.stdout.flush()
        sys.stderr.flush()
        os._exit(code)
    sys.exit(code)


if __name__ == "__main__":
    script()
