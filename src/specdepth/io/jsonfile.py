"""JSON files: reading what a user gave us with one-line errors (see :class:`InputError`), and
writing strict JSON atomically."""

from __future__ import annotations

import json
import math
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


def json_safe(value):
    """``value`` with NaN/inf floats (e.g. the metrics of an empty region) as None: strict JSON."""
    if isinstance(value, dict):
        return {k: json_safe(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [json_safe(v) for v in value]
    if isinstance(value, float) and not math.isfinite(value):
        return None
    return value


def write_json(path: str | Path, data) -> None:
    """Write ``data`` as indented strict JSON (NaN/inf become null), atomically."""
    from specdepth.io.atomic import atomic_write  # here: specdepth.io imports specdepth.camera, which imports us

    text = json.dumps(json_safe(data), indent=2, allow_nan=False)
    with atomic_write(path) as tmp:
        Path(tmp).write_text(text + "\n")
