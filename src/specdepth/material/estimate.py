"""Material estimation from one photo: load and check the photo, find the mask, run the network.

>>> from specdepth.material import estimate_material, load_photo        # doctest: +SKIP
>>> color = load_photo("mug.jpg"); mask = mask_grabcut(color)           # doctest: +SKIP
>>> est = estimate_material(color, mask)                                # doctest: +SKIP
>>> est.values, est.model            # {"metallic": .., "roughness": .., "r": .., "g": .., "b": ..}  # doctest: +SKIP

The network is :class:`specdepth.nets.material_predict.MaterialPredictor` (PyTorch for
``.safetensors``, the ``[train]`` extra; ONNX Runtime for an ``.onnx`` export); by default the
shipped weights in ``specdepth/nets/weights/`` (:func:`default_weights`).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from specdepth.errors import InputError

SHIPPED_PATTERN = "material-*.safetensors"


def load_photo(path: str | Path) -> np.ndarray:
    """uint8 (H, W, 3) RGB photo (PNG/JPEG, 8 or 16 bit; alpha dropped). InputError for a file that
    is not an image, and for a greyscale photo (one channel, or three equal ones): the base colour
    cannot be estimated without colour."""
    from specdepth.io._readers import imread_unchanged
    from specdepth.io.color import read_color

    path = Path(path)
    raw = imread_unchanged(path, "a PNG or JPEG colour photo")
    if raw.ndim == 2 or raw.shape[2] < 3:
        raise InputError(f"{path}: is a greyscale image; the material network needs a colour (RGB) photo")
    color = read_color(path)
    if color.shape[0] < 16 or color.shape[1] < 16:
        raise InputError(f"{path}: is {color.shape[1]}x{color.shape[0]} pixels; give a photo of at least 16x16")
    if np.array_equal(color[..., 0], color[..., 1]) and np.array_equal(color[..., 1], color[..., 2]):
        raise InputError(f"{path}: its three channels are equal (a greyscale photo); the material network needs colour")
    return color


def default_weights(outputs: int | None = None, weights_dir: str | Path | None = None) -> Path:
    """The shipped material weights: 6-channel first; ``outputs`` 5 (with metallic) or 4 (without);
    None prefers 5. InputError when none is shipped."""
    from specdepth.nets.card import WEIGHTS_DIR, read_card

    folder = Path(weights_dir) if weights_dir is not None else WEIGHTS_DIR
    found = []
    for path in sorted(folder.glob(SHIPPED_PATTERN)):
        try:
            card = read_card(path)
        except InputError:
            continue
        model = card["model"]
        n_out, channels = len(model.get("outputs", [])), int(model.get("in_channels", 0))
        if outputs is None or n_out == outputs:
            found.append(((n_out != 5, channels != 6, path.name), path))
    if not found:
        wanted = f" with {outputs} outputs" if outputs else ""
        raise InputError(f"no shipped material network{wanted} in {folder}; train one (specdepth train material) and "
                         "pass --weights")
    return min(found)[1]


@dataclass
class Estimate:
    values: dict[str, float]  # network outputs in [0, 1]: [metallic,] roughness, r, g, b (linear)
    model: str  # the model card's name
    weights: Path
    seconds: float  # network time (preprocessing + forward)


_PREDICTORS: dict = {}


def estimate_material(color: np.ndarray, mask: np.ndarray, weights: str | Path | None = None,
                      outputs: int | None = None, threads: int | None = None) -> Estimate:
    """Run the material network on a photo and its object mask (bool (H, W), not empty)."""
    import time

    from specdepth.nets.material_predict import MaterialPredictor  # torch only for .safetensors

    path = Path(weights) if weights is not None else default_weights(outputs)
    key = (str(path.resolve()), threads)
    if key not in _PREDICTORS:
        _PREDICTORS[key] = MaterialPredictor(path, threads=threads)
    predictor = _PREDICTORS[key]
    if outputs is not None and len(predictor.outputs) != outputs:
        raise InputError(f"{path}: has {len(predictor.outputs)} outputs, not the {outputs} asked for with --outputs")
    t0 = time.perf_counter()
    values = predictor.predict(color, mask)
    return Estimate(values, predictor.name, path, time.perf_counter() - t0)
