"""The material network on photos: :class:`MaterialPredictor` — PyTorch for ``.safetensors``
(the ``[train]`` extra), ONNX Runtime for ``.onnx`` (core install: no torch imported).

>>> p = MaterialPredictor("material-resnet18-6ch-4out.safetensors")  # doctest: +SKIP
>>> p.predict(color, mask)   # {"roughness": 0.31, "r": 0.62, "g": 0.11, "b": 0.08}  # doctest: +SKIP

Either way the file's SHA-256 must match its model card or loading fails (InputError).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from specdepth.errors import InputError
from specdepth.nets.material_inputs import DEFAULT_MARGIN, prepare_input

TASK = "material"


class MaterialPredictor:
    """:meth:`predict` (colour uint8 (H, W, 3), mask bool (H, W)) -> {output name: value in [0, 1]}."""

    def __init__(self, weights: str | Path, threads: int | None = None, bf16: bool = False) -> None:
        from specdepth.nets.card import read_card, verify_hash

        path = Path(weights)
        card = read_card(path)
        if card["model"].get("task") != TASK:
            raise InputError(f"{path}: a {card['model'].get('task')} network, not a material network")
        self.card, self.path, self.threads, self.bf16 = card, path, threads, bf16
        self.outputs = tuple(card["model"]["outputs"])
        self.channels = int(card["model"]["in_channels"])
        self.size = int(card["input"]["size"])
        self.margin = float(card["input"].get("margin", DEFAULT_MARGIN))
        self.mean = np.asarray(card["input"]["mean"], dtype=np.float32)
        self.std = np.asarray(card["input"]["std"], dtype=np.float32)
        self.backend = "onnx" if path.suffix.lower() == ".onnx" else "torch"
        if self.backend == "onnx":
            try:
                import onnxruntime as ort
            except ImportError:
                raise InputError("running .onnx networks needs onnxruntime: pip install onnxruntime") from None
            verify_hash(path, card)
            options = ort.SessionOptions()
            if threads:
                options.intra_op_num_threads = int(threads)
            try:
                self.session = ort.InferenceSession(str(path), options, providers=["CPUExecutionProvider"])
            except Exception as err:  # onnxruntime's own exception types
                raise InputError(f"{path}: ONNX Runtime cannot load it ({str(err).splitlines()[0][:200]})") from None
            self.model = None
        else:
            from specdepth.nets import require_torch

            require_torch(f"running {path.name} with PyTorch (or use its .onnx export)")
            from specdepth.nets.models import load_weights

            self.model, _ = load_weights(path)

    @property
    def name(self) -> str:
        return str(self.card.get("name", self.path.stem))

    def input_array(self, color: np.ndarray, mask: np.ndarray) -> np.ndarray:
        """float32 (1, C, S, S): the normalised network input."""
        x = (prepare_input(color, mask, self.channels, self.size, self.margin) - self.mean) / self.std
        return np.ascontiguousarray(x.transpose(2, 0, 1)[None], dtype=np.float32)

    def predict_batch(self, x) -> np.ndarray:
        """float32 (B, O) of normalised inputs (B, C, S, S) (numpy or torch)."""
        if self.backend == "onnx":
            x = x.numpy() if hasattr(x, "numpy") else x
            return self.session.run(None, {self.session.get_inputs()[0].name: np.asarray(x, np.float32)})[0]
        import torch

        x = torch.as_tensor(x)
        old = torch.get_num_threads()
        if self.threads:
            torch.set_num_threads(self.threads)
        try:
            with torch.inference_mode(), torch.autocast("cpu", dtype=torch.bfloat16, enabled=self.bf16):
                return self.model(x).float().numpy()
        finally:
            torch.set_num_threads(old)

    def predict(self, color: np.ndarray, mask: np.ndarray) -> dict[str, float]:
        """{output name: value in [0, 1]} for one uint8 (H, W, 3) photo and its (H, W) object mask."""
        y = self.predict_batch(self.input_array(color, mask))[0]
        return {name: float(v) for name, v in zip(self.outputs, y)}
