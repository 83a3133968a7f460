"""The optional extras of pyproject.toml and the one check that one is installed: a command or
library call that needs a missing extra raises one InputError naming the package to install."""

from __future__ import annotations

import importlib.util

from specdepth.errors import InputError

#: The modules each optional extra of pyproject.toml brings, and what to call them.
EXTRAS = {"render": ("bpy",), "train": ("torch", "segmentation_models_pytorch"), "realsense": ("pyrealsense2",),
          "distributed": ("ray",)}
_NAMES = {"bpy": "Blender's Python module bpy", "torch": "PyTorch", "segmentation_models_pytorch":
          "segmentation-models-pytorch", "ray": "Ray"}


def _absent(module: str) -> bool:
    try:
        return importlib.util.find_spec(module) is None
    except (ImportError, ValueError):  # a parent package missing, or a module set to None
        return True


def require_extra(extra: str, what: str, instead: str = "") -> None:
    """InputError naming the extra to install when one of its modules is missing; ``instead``:
    what else the user can do (e.g. "pass --no-preview")."""
    missing = [_NAMES.get(m, m) for m in EXTRAS[extra] if _absent(m)]
    if missing:
        raise InputError(f"{what} needs {' and '.join(missing)}, which {'are' if len(missing) > 1 else 'is'} not "
                         f"installed: pip install 'specdepth[{extra}]'" + (f" (or {instead})" if instead else ""))
