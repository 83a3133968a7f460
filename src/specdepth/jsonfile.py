"""Reading a JSON file a user gave us, with one-line errors (see :class:`InputError`)."""

from __future__ import annotations

import json
from pathlib import Path

from specdepth.errors import InputError


def read_json(path: str | Path, what: str) -> object:
    """The parsed content of ``path``; ``what`` says what the file should be, for messages
    (e.g. "a JSON with width, height, fx, fy, cx, cy")."""
    path = Path(path)
    try:
        return json.loads(path.read_text())
    except FileNotFoundError:
        raise InputError(f"{path}: file not found; pass {what}") from None
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as err:
        raise InputError(f"{path}: not readable as {what} ({err})") from None
