"""The ``stereoviz`` command line: argument parsing and error reporting only.

Each subcommand lives in ``stereoviz/commands/<name>.py`` and provides ``HELP`` (one line),
``add_arguments(parser)`` and ``run(args) -> int``. Those modules import nothing heavy at module
level, so ``stereoviz --help`` and ``stereoviz SUB --help`` stay instant; the heavy imports happen
inside ``run``.
"""

from __future__ import annotations

import argparse
import importlib
import sys
import warnings
from collections.abc import Sequence
from typing import NoReturn

from stereoviz import __version__
from stereoviz.errors import StereovizError

# Order is the order ``--help`` lists them in.
COMMANDS: tuple[str, ...] = (
    "info",
    "view",
    "process",
    "export",
    "simulate",
    "detect",
    "evaluate",
    "evaluate_detector",
    "calibrate",
    "train_detector",
    "quantize_detector",
    "average_detector",
)


def _available_commands() -> list[tuple[str, object]]:
    found = []
    for name in COMMANDS:
        try:
            module = importlib.import_module(f"stereoviz.commands.{name}")
        except ModuleNotFoundError as exc:
            if exc.name == f"stereoviz.commands.{name}":
                continue  # not built yet
            raise
        found.append((name.replace("_", "-"), module))
    return found


class _Parser(argparse.ArgumentParser):
    """argparse with stereoviz's error contract: a bad argument is one line on stderr naming the
    command and the argument, and exit code 1 like every other stereoviz error (argparse's own
    default is the usage text and exit code 2)."""

    def error(self, message: str) -> NoReturn:
        self.exit(1, f"{self.prog}: error: {message} (see {self.prog} --help)\n")


def build_parser() -> argparse.ArgumentParser:
    parser = _Parser(
        prog="stereoviz",
        description=(
            "Stereo-camera obstacles beside 2-D LiDAR: read ROS 2 MCAP recordings, detect and "
            "size objects, build nav2 costmaps, and browse it all in a web viewer."
        ),
    )
    parser.add_argument("--version", action="version", version=f"stereoviz {__version__}")
    parser.add_argument(
        "--debug", action="store_true", help="show full tracebacks instead of one-line errors"
    )
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    for name, module in _available_commands():
        p = sub.add_parser(name, help=module.HELP, description=module.HELP)  # type: ignore[attr-defined]
        module.add_arguments(p)  # type: ignore[attr-defined]
        p.set_defaults(_run=module.run)  # type: ignore[attr-defined]
    return parser


def _format_warning(message, category, filename, lineno, line=None) -> str:  # noqa: ANN001
    return f"stereoviz: warning: {message}\n"


def main(argv: Sequence[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    if not getattr(args, "command", None):
        parser.print_help()
        return 2
    if not args.debug:
        warnings.formatwarning = _format_warning
    try:
        return int(args._run(args) or 0)
    except StereovizError as exc:
        if args.debug:
            raise
        print(f"stereoviz: error: {exc}", file=sys.stderr)
        return 1
    except KeyboardInterrupt:
        print("stereoviz: interrupted", file=sys.stderr)
        return 130
    except BrokenPipeError:
        return 0


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
