"""Inference: colour image -> normals and boundary probability, at any input size.

>>> predictor = load_predictor("normals-unet-resnet18.safetensors")      # doctest: +SKIP
>>> normals, boundary = predictor.predict(color)   # color uint8 (H, W, 3) RGB  # doctest: +SKIP

``normals``: float32 (H, W, 3) unit vectors (OpenCV camera frame, towards the camera) or None
when the network has no normal head; ``boundary``: float32 (H, W) probability in [0, 1]
(1 = boundary) or None. The image is normalised with the card's mean/std, padded by reflection
to the network's stride (:mod:`specdepth.nets.padding`), run, and cut back.

Two backends, one API: PyTorch (``.safetensors``, needs the ``[train]`` extra) and ONNX Runtime
(``.onnx`` from :func:`export_onnx`, core install). Either way the file's SHA-256 must match its
model card (``<name>.json`` beside it) or loading fails with InputError. Two single-task
networks combine with :class:`CombinedPredictor`.
"""

from __future__ import annotations

from pathlib import Path
from typing import NamedTuple

import numpy as np

from specdepth.errors import InputError
from specdepth.nets.card import read_card, verify_hash
from specdepth.nets.padding import pad_to_multiple, unpad


class Prediction(NamedTuple):
    normals: np.ndarray | None  # float32 (H, W, 3), unit
    boundary: np.ndarray | None  # float32 (H, W), probability


class Predictor:
    """Shared pre/post-processing; subclasses run the network (:meth:`_run`)."""

    backend = "?"

    def __init__(self, card: dict, path: Path) -> None:
        self.card = card
        self.path = path
        model = card["model"]
        self.task = model["task"]
        self.outputs = tuple(model["outputs"])
        self.stride = int(model["stride"])
        self.mean = np.asarray(card["input"]["mean"], dtype=np.float32)
        self.std = np.asarray(card["input"]["std"], dtype=np.float32)

    def preprocess(self, color: np.ndarray) -> tuple[np.ndarray, tuple[int, int, int, int]]:
        """(float32 (1, 3, H', W') normalised and padded, pads)."""
        color = np.asarray(color)
        if color.ndim != 3 or color.shape[2] != 3 or color.dtype != np.uint8:
            raise ValueError(f"color must be uint8 (H, W, 3) RGB, got {color.dtype} {color.shape}")
        x = (color.astype(np.float32) / 255.0 - self.mean) / self.std
        x, pads = pad_to_multiple(x, self.stride)
        return np.ascontiguousarray(x.transpose(2, 0, 1)[None], dtype=np.float32), pads

    def postprocess(self, raw: dict[str, np.ndarray], pads) -> Prediction:
        normals = boundary = None
        if "normals" in raw:
            n = unpad(raw["normals"][0], pads, channels_first=True).transpose(1, 2, 0).astype(np.float32)
            length = np.linalg.norm(n, axis=2, keepdims=True)
            normals = np.ascontiguousarray(n / np.maximum(length, 1e-12), dtype=np.float32)
        if "boundary" in raw:
            b = unpad(raw["boundary"][0, 0], pads, channels_first=True)
            boundary = np.ascontiguousarray(np.clip(b, 0.0, 1.0), dtype=np.float32)
        return Prediction(normals, boundary)

    def predict(self, color: np.ndarray) -> Prediction:
        """Normals and boundary probability of one uint8 (H, W, 3) RGB image of any size."""
        x, pads = self.preprocess(color)
        return self.postprocess(self._run(x), pads)

    __call__ = predict

    def _run(self, x: np.ndarray) -> dict[str, np.ndarray]:  # pragma: no cover - abstract
        raise NotImplementedError


class TorchPredictor(Predictor):
    """PyTorch backend: float32 eager, or bf16 autocast + channels_last (``bf16=True``)."""

    backend = "torch"

    def __init__(self, path: Path, device: str = "cpu", bf16: bool = False, threads: int | None = None) -> None:
        import torch

        from specdepth.nets.models import load_weights

        if threads:
            torch.set_num_threads(int(threads))
        model, card = load_weights(path, device)
        super().__init__(card, Path(path))
        self.torch = torch
        self.device = torch.device(device)
        self.bf16 = bf16
        if bf16:
            model = model.to(memory_format=torch.channels_last)
        self.model = model

    def _run(self, x: np.ndarray) -> dict[str, np.ndarray]:
        torch = self.torch
        t = torch.from_numpy(x).to(self.device)
        if self.bf16:
            t = t.contiguous(memory_format=torch.channels_last)
        with torch.inference_mode(), torch.autocast(self.device.type, dtype=torch.bfloat16, enabled=self.bf16):
            out = self.model(t)
        res = {}
        for name, value in out.items():
            value = value.float()
            if name == "boundary":
                value = torch.sigmoid(value)
            res[name] = value.cpu().numpy()
        return res


class OnnxPredictor(Predictor):
    """ONNX Runtime backend (CPU execution provider unless ``providers`` says otherwise)."""

    backend = "onnx"

    def __init__(self, path: Path, threads: int | None = None, providers: list[str] | None = None) -> None:
        try:
            import onnxruntime as ort
        except ImportError:
            raise InputError("running .onnx networks needs onnxruntime: pip install onnxruntime") from None
        card = read_card(path)
        verify_hash(path, card)
        super().__init__(card, Path(path))
        options = ort.SessionOptions()
        if threads:
            options.intra_op_num_threads = int(threads)
        try:
            self.session = ort.InferenceSession(str(path), options, providers=providers or ["CPUExecutionProvider"])
        except Exception as err:  # onnxruntime raises its own exception types
            raise InputError(f"{path}: ONNX Runtime cannot load it ({str(err).splitlines()[0][:200]})") from None
        self.input_name = self.session.get_inputs()[0].name
        self.output_names = [o.name for o in self.session.get_outputs()]

    def _run(self, x: np.ndarray) -> dict[str, np.ndarray]:
        values = self.session.run(self.output_names, {self.input_name: x})
        return dict(zip(self.output_names, values))


class CombinedPredictor:
    """Normals from one predictor and the boundary from another (e.g. two single-task networks);
    same ``predict`` API. Either may be None."""

    def __init__(self, normals: Predictor | None, boundary: Predictor | None) -> None:
        if normals is None and boundary is None:
            raise ValueError("CombinedPredictor needs at least one predictor")
        self.normals_predictor, self.boundary_predictor = normals, boundary
        self.outputs = tuple(n for n, p in (("normals", normals), ("boundary", boundary)) if p is not None)

    def predict(self, color: np.ndarray) -> Prediction:
        n = self.normals_predictor.predict(color).normals if self.normals_predictor else None
        b = self.boundary_predictor.predict(color).boundary if self.boundary_predictor else None
        return Prediction(n, b)

    __call__ = predict


def load_predictor(weights: str | Path, backend: str = "auto", device: str = "cpu", bf16: bool = False,
                   threads: int | None = None) -> Predictor:
    """A predictor for ``weights`` (``<name>.safetensors`` or ``<name>.onnx`` with ``<name>.json``).

    Args:
        backend: "torch", "onnx" or "auto" (by the file's suffix).
        device: torch device for the PyTorch backend ("cpu", "cuda").
        bf16: PyTorch backend: bfloat16 autocast + channels_last (2-3x faster on CPUs with AMX).
        threads: intra-op threads (None: the library's default).

    Raises:
        InputError: missing file or card, hash mismatch, a file that is not such weights, or the
        PyTorch backend without torch installed.
    """
    path = Path(weights)
    if backend == "auto":
        backend = "onnx" if path.suffix.lower() == ".onnx" else "torch"
    if backend == "onnx":
        if path.suffix.lower() != ".onnx":
            raise InputError(f"{path}: the ONNX Runtime backend runs .onnx files (export one with specdepth export-onnx)")
        return OnnxPredictor(path, threads)
    if backend == "torch":
        from specdepth.nets import require_torch

        read_card(path)  # a missing file or card is reported before torch is asked for
        require_torch(f"running {path.name} with PyTorch")
        return TorchPredictor(path, device, bf16, threads)
    raise ValueError(f"backend must be torch, onnx or auto, got {backend!r}")


def export_onnx(weights: str | Path, out: str | Path, opset: int = 18) -> dict:
    """Export ``weights`` (.safetensors) to ``out`` (.onnx); see :func:`specdepth.nets.export.export_onnx`."""
    from specdepth.nets.export import export_onnx as _export

    return _export(weights, out, opset)
