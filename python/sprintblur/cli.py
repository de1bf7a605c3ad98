"""The ``sprintblur`` command. Each module of ``sprintblur.commands`` adds one subcommand
through ``register(subparsers)``; its handler returns the exit code.

Exit codes: 0 success, 1 failure while working, 2 bad usage or bad input.
"""
from __future__ import annotations

import argparse
import importlib
import pkgutil
import sys

from . import __version__, commands

EXIT_OK, EXIT_FAILURE, EXIT_BAD_INPUT = 0, 1, 2


class _Parser(argparse.ArgumentParser):
    """Usage errors as one line on stderr (exit 2), like every other bad input."""

    def error(self, message):
        self.exit(EXIT_BAD_INPUT, f"{self.prog}: error: {message} (see '{self.prog} --help')\n")


def build_parser() -> argparse.ArgumentParser:
    parser = _Parser(
        prog="sprintblur",
        description="Remove sprint-induced motion blur from LiDAR point clouds of a runner.",
        epilog="Run 'sprintblur <command> --help' for a command's options and examples.")
    parser.add_argument("--version", action="version", version=f"sprintblur {__version__}")
    parser.add_argument("--traceback", action="store_true", help="show the full traceback on errors")
    sub = parser.add_subparsers(dest="command", metavar="<command>")
    for info in sorted(pkgutil.iter_modules(commands.__path__), key=lambda m: m.name):
        module = importlib.import_module(f"{commands.__name__}.{info.name}")
        register = getattr(module, "register", None)
        if register is not None:
            register(sub)
    return parser


def main(argv=None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    if not getattr(args, "func", None):
        parser.print_help()
        return EXIT_BAD_INPUT
    try:
        return int(args.func(args) or 0)
    except (ValueError, FileNotFoundError, FileExistsError, IsADirectoryError, NotADirectoryError,
            PermissionError) as e:
        if args.traceback:
            raise
        text = " ".join(str(e).split()) or type(e).__name__   # one line, whatever the message holds
        print(f"sprintblur {args.command}: error: {text}", file=sys.stderr)
        return EXIT_BAD_INPUT
    except KeyboardInterrupt:
        print(f"sprintblur {args.command}: interrupted", file=sys.stderr)
        return 130
    except Exception as e:  # a failure while working: one line unless asked for more
        if args.traceback:
            raise
        text = " ".join(str(e).split())
        print(f"sprintblur {args.command}: failed: {type(e).__name__}: {text}", file=sys.stderr)
        return EXIT_FAILURE


if __name__ == "__main__":
    sys.exit(main())
