"""Entry point of the ``specdepth`` command.

User errors (:class:`specdepth.errors.InputError`) print one line and exit with code 2; no
traceback. Each sub-command lives in its own module with ``add_parser`` and ``run``.
"""

from __future__ import annotations

import argparse
import sys

from specdepth import __version__
from specdepth.cli import capture, complete, demo, eval_nets, evaluate, generate, material, sensor, show, train
from specdepth.errors import InputError

COMMANDS = (complete, capture, demo, generate, sensor, show, train, eval_nets, evaluate, material)


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="specdepth", description=(
        "Correct and complete RGB-D depth on close-range shiny objects (Intel RealSense D435 first)."))
    parser.add_argument("--version", action="version", version=f"specdepth {__version__}")
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")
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
