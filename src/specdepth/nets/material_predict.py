"""The material network on photos: :class:`MaterialPredictor` — PyTorch for ``.safetensors``
(the ``[train]`` extra), ONNX Runtime for ``.onnx`` (core install: no torch imported); the
backends are :class:`~specdepth.nets.predict.NetPredictor`'s.

>>> p = MaterialPredictor("material-resnet18-6ch-4out.safetensors")  # doctest: +SKIP
>>> p.predict(color, mask)   # {"roughness": 0.31, "r": 0.62, "g": 0.11, "b": 0.08}  # doctest: +SKIP

Either way the file's SHA-256 must match its model card or loading fails (InputError).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from specdepth.errors import InputError
from specdepth.nets.material_inputs import DEFAULT_MARGIN, prepare_input
from specdepth.nets.predict import NetPredictor

TASK = "material"
#: the name of the network's one output, (B, O) in [0, 1] (also the ONNX graph's)
OUTPUT_NAME = "material"


class MaterialPredictor(NetPredictor):
    """:meth:`predict` (colour uint8 (H, W, 3), mask bool (H, W)) -> {output name: value in [0, 1]}."""

    def __init__(self, weights: str | Path, threads: int | None = None, bf16: bool = False) -> None:
        from specdepth.nets.card import read_card

        path = Path(weights)
        card = read_card(path)
        if card["model"].get("task") != TASK:
            raise InputError(f"{path}: a {card['model'].get('task')} network, not a material network")
        super().__init__(path, threads=threads, bf16=bf16)
        self.outputs = tuple(card["model"]["outputs"])
        self.channels = int(card["model"]["in_channels"])
        self.size = int(card["input"]["size"])
        self.margin = float(card["input"].get("margin", DEFAULT_MARGIN))
        self.mean = np.asarray(card["input"]["mean"], dtype=np.float32)
        self.std = np.asarray(card["input"]["std"], dtype=np.float32)

    def input_array(self, color: np.ndarray, mask: np.ndarray) -> np.ndarray:
        """float32 (1, C, S, S): the normalised network input."""
        x = (prepare_input(color, mask, self.channels, self.size, self.margin) - self.mean) / self.std
        return np.ascontiguousarray(x.transpose(2, 0, 1)[None], dtype=np.float32)

    def predict_batch(self, x) -> np.ndarray:
        """float32 (B, O) of normalised inputs (B, C, S, S) (numpy or torch)."""
        return self.run(x)[OUTPUT_NAME]

    def predict(self, color: np.ndarray, mask: np.ndarray) -> dict[str, float]:
        """{output name: value in [0, 1]} for one uint8 (H, W, 3) photo and its (H, W) object mask."""
        y = self.predict_batch(self.input_array(color, mask))[0]
        return {name: float(v) for name, v in zip(self.outputs, y)}
