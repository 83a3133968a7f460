"""What every command's options share: the deprecated spellings and the one resolution parser
(the check that an optional extra is installed: :mod:`specdepth.extras`). Argparse-level only:
nothing here imports numpy."""

from __future__ import annotations

import argparse
import re
import sys

from specdepth.errors import InputError



def warn_deprecated(old: str, new: str) -> None:
    print(f"specdepth: warning: {old} is deprecated and goes in the next release; use {new}", file=sys.stderr)


def deprecated(parser: argparse.ArgumentParser, action: argparse.Action, *old: str) -> None:
    """Accept the option strings ``old`` as hidden spellings of ``action`` (what ``add_argument``
    returned): left out of --help, they do what it does after a one-line warning on stderr."""
    base = type(action)
    new = "/".join(action.option_strings)

    class Deprecated(base):  # type: ignore[valid-type, misc]
        def __call__(self, parser, namespace, values, option_string=None):
            warn_deprecated(option_string, new)
            super().__call__(parser, namespace, values, option_string)

    # flags (store_true and the like: nargs 0) take none of these keywords
    same = {} if action.nargs == 0 else {k: getattr(action, k) for k in ("nargs", "const", "type", "choices", "metavar")}
    parser.add_argument(*old, dest=action.dest, default=argparse.SUPPRESS, help=argparse.SUPPRESS,
                        action=Deprecated, **same)


def deprecated_positional(parser: argparse.ArgumentParser, action: argparse.Action, metavar: str) -> None:
    """Accept a positional argument as the hidden old spelling of the option ``action``."""
    new = f"{'/'.join(action.option_strings)} {metavar}"

    class Positional(argparse.Action):
        def __call__(self, parser, namespace, values, option_string=None):
            warn_deprecated(f"the positional {metavar}", new)
            setattr(namespace, action.dest, action.type(values) if action.type else values)

    # no type here: argparse would apply it to the SUPPRESS default and call the action when absent
    parser.add_argument(f"old_{action.dest}", nargs="?", default=argparse.SUPPRESS, help=argparse.SUPPRESS,
                        action=Positional)


def required(args: argparse.Namespace, dest: str, option: str) -> None:
    """The check argparse's ``required=True`` does, for an option that has an old spelling too."""
    if getattr(args, dest, None) is None:
        raise InputError(f"{option} is required")


def resolution(text: str, option: str = "--resolution") -> tuple[int, int]:
    """(width, height) in pixels from ``"WxH"`` or ``"S"`` (square): ``"424x240"`` -> (424, 240)."""
    m = re.fullmatch(r"\s*(\d+)\s*(?:[xX]\s*(\d+)\s*)?", text)
    if not m or int(m[1]) <= 0 or (m[2] is not None and int(m[2]) <= 0):
        raise InputError(f"{option} {text!r}: give WxH or S (square) in pixels, e.g. 424x240 or 256")
    return int(m[1]), int(m[2] if m[2] is not None else m[1])


def at_least(value: int | None, minimum: int, option: str) -> None:
    if value is not None and value < minimum:
        raise InputError(f"{option} must be at least {minimum}, got {value}")

