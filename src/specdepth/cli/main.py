"""Entry point of the ``specdepth`` command.

User errors (:class:`specdepth.errors.InputError`) print one line and exit with code 2; no
traceback. Each sub-command lives in its own module with ``add_parser`` and ``run``;
``add_parser`` imports nothing heavy (``specdepth --help`` starts in a tenth of a second), ``run``
imports what the command needs.
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Callable

from specdepth import __version__
from specdepth.cli import (capture, complete, demo, eval_nets, evaluate, export_onnx, generate, material, sensor, show,
                           train, train_classifier)
from specdepth.errors import InputError

COMMANDS = (complete, capture, demo, generate, sensor, show, train, train_classifier, export_onnx, eval_nets, evaluate,
            material)


class CommandParser(argparse.ArgumentParser):
    """A parser whose options may be added on first use (``arguments``): for a command whose
    option defaults come from modules too heavy to import for every ``specdepth --help``."""

    def __init__(self, *args, arguments: Callable[[argparse.ArgumentParser], None] | None = None, **kwargs):
        super().__init__(*args, **kwargs)
        self._arguments = arguments

    def _add_arguments(self) -> None:
        if self._arguments is not None:
            add, self._arguments = self._arguments, None
            add(self)

    def parse_known_args(self, args=None, namespace=None):
        self._add_arguments()
        return super().parse_known_args(args, namespace)

    def format_usage(self) -> str:
        self._add_arguments()
        return super().format_usage()

    def format_help(self) -> str:
        self._add_arguments()
        return super().format_help()


def build_parser() -> argparse.ArgumentParser:
    parser = CommandParser(prog="specdepth", description=(
        "Correct and complete RGB-D depth on close-range shiny objects (Intel RealSense D435 first)."))
    parser.add_argument("--version", action="version", version=f"specdepth {__version__}")
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND", parser_class=CommandParser)
    for command in COMMANDS:
        command.add_parser(sub)
    return parser


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    try:
        return int(args.run(args) or 0)
    except InputError as err:
        print(f"specdepth: error: {err}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("specdepth: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
