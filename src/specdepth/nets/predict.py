"""Inference: colour image -> normals and boundary probability, at any input size.

>>> predictor = load_predictor("normals-unet-resnet18.safetensors")      # doctest: +SKIP
>>> normals, boundary = predictor.predict(color)   # color uint8 (H, W, 3) RGB  # doctest: +SKIP

``normals``: float32 (H, W, 3) unit vectors (OpenCV camera frame, towards the camera) or None
when the network has no normal head; ``boundary``: float32 (H, W) probability in [0, 1]
(1 = boundary) or None. :meth:`Predictor.predict_all` returns every head by name, with the extra
ones: ``confidence`` κ >= 0 (H, W), ``reliability`` and ``transparent`` probabilities (H, W).
RGB-D networks (card ``input.layout`` "rgbd") also take ``raw_depth``: float32 (H, W) metres,
0 = no depth, aligned with the colour. The input is normalised as the card says, padded by
reflection to the network's stride (:mod:`specdepth.nets.padding`), run, and cut back.

Two backends, one API: PyTorch (``.safetensors``, needs the ``[train]`` extra) and ONNX Runtime
(``.onnx`` from :func:`specdepth.nets.export.export_onnx`, core install). Either way the file's SHA-256 must match its
model card (``<name>.json`` beside it) or loading fails with InputError. Two single-task
networks combine with :class:`CombinedPredictor`.
"""

from __future__ import annotations

from pathlib import Path
from typing import NamedTuple

import numpy as np

from specdepth.errors import InputError
from specdepth.nets.card import card_layout, read_card, verify_hash
from specdepth.nets.padding import pad_to_multiple, unpad


class Prediction(NamedTuple):
    normals: np.ndarray | None  # float32 (H, W, 3), unit
    boundary: np.ndarray | None  # float32 (H, W), probability


class NetPredictor:
    """The base of every predictor: one network file, its model card (SHA-256 checked) and a
    backend that runs it on normalised input arrays (:meth:`run`): PyTorch for ``.safetensors``
    (float32, or ``bf16`` autocast + channels_last; the ``[train]`` extra), ONNX Runtime for
    ``.onnx`` (core install, CPU execution provider unless ``providers`` says otherwise).
    ``threads``: intra-op threads (None: the library's default). Subclasses add the task's
    pre- and post-processing."""

    def __init__(self, path: str | Path, backend: str = "auto", device: str = "cpu", bf16: bool = False,
                 threads: int | None = None, providers: list[str] | None = None) -> None:
        self.path = Path(path)
        if backend == "auto":
            backend = "onnx" if self.path.suffix.lower() == ".onnx" else "torch"
        if backend not in ("torch", "onnx"):
            raise ValueError(f"backend must be torch, onnx or auto, got {backend!r}")
        self.backend, self.threads, self.bf16 = backend, threads, bf16
        self.card = read_card(self.path)
        if backend == "onnx":
            if self.path.suffix.lower() != ".onnx":
                raise InputError(f"{self.path}: the ONNX Runtime backend runs .onnx files (export one with specdepth "
                                 "export-onnx)")
            self._open_onnx(providers)
        else:
            from specdepth.nets import require_torch

            require_torch(f"running {self.path.name} with PyTorch (or use its .onnx export)")
            self._open_torch(device)

    @property
    def name(self) -> str:
        return str(self.card.get("name", self.path.stem))

    def _open_onnx(self, providers: list[str] | None) -> None:
        try:
            import onnxruntime as ort
        except ImportError:
            raise InputError("running .onnx networks needs onnxruntime: pip install onnxruntime") from None
        verify_hash(self.path, self.card)
        options = ort.SessionOptions()
        if self.threads:
            options.intra_op_num_threads = int(self.threads)
        try:
            self.session = ort.InferenceSession(str(self.path), options, providers=providers or ["CPUExecutionProvider"])
        except Exception as err:  # onnxruntime raises its own exception types
            raise InputError(f"{self.path}: ONNX Runtime cannot load it ({str(err).splitlines()[0][:200]})") from None
        self.input_name = self.session.get_inputs()[0].name
        self.output_names = [o.name for o in self.session.get_outputs()]

    def _open_torch(self, device: str) -> None:
        import torch

        from specdepth.nets.models import load_weights

        self.model, self.card = load_weights(self.path, device)
        self.device = torch.device(device)
        if self.bf16:
            self.model = self.model.to(memory_format=torch.channels_last)

    def run(self, x) -> dict[str, np.ndarray]:
        """The network's outputs by name (float32 numpy; the probabilities of logit heads, sigmoid
        applied) for the normalised input ``x`` (B, C, H, W), numpy or torch."""
        if self.backend == "onnx":
            x = x.numpy() if hasattr(x, "numpy") else x
            values = self.session.run(self.output_names, {self.input_name: np.asarray(x, dtype=np.float32)})
            return dict(zip(self.output_names, values))
        import torch

        from specdepth.nets.models import LOGIT_OUTPUTS

        t = torch.as_tensor(x).to(self.device)
        if self.bf16:
            t = t.contiguous(memory_format=torch.channels_last)
        old = torch.get_num_threads()
        if self.threads:
            torch.set_num_threads(int(self.threads))
        try:
            with torch.inference_mode(), torch.autocast(self.device.type, dtype=torch.bfloat16, enabled=self.bf16):
                out = self.model(t)
        finally:
            torch.set_num_threads(old)
        if not isinstance(out, dict):  # one-tensor networks (the material network)
            out = {getattr(self.model, "output_name", "output"): out}
        return {name: (torch.sigmoid(v.float()) if name in LOGIT_OUTPUTS else v.float()).cpu().numpy()
                for name, v in out.items()}


class Predictor(NetPredictor):
    """The map networks' predictor (normals, boundary and the extra heads) on colour images of
    any size: normalisation, reflection padding to the stride, the network, cutting back.
    ``layout``: the card's input layout, "rgb" or "rgbd"."""

    def __init__(self, path: str | Path, backend: str = "auto", device: str = "cpu", bf16: bool = False,
                 threads: int | None = None, providers: list[str] | None = None) -> None:
        super().__init__(path, backend, device, bf16, threads, providers)
        model = self.card["model"]
        self.task = model["task"]
        self.outputs = tuple(model["outputs"])
        self.stride = int(model["stride"])
        self.layout = card_layout(self.card)
        self.mean = np.asarray(self.card["input"]["mean"], dtype=np.float32)
        self.std = np.asarray(self.card["input"]["std"], dtype=np.float32)

    def preprocess(self, color: np.ndarray, raw_depth: np.ndarray | None = None) -> tuple[np.ndarray, tuple[int, int, int, int]]:
        """(float32 (1, C, H', W') normalised and padded, pads); C = 3, or 5 for RGB-D networks
        (``raw_depth`` float32 (H, W) metres, 0 = none; ignored by RGB networks)."""
        color = np.asarray(color)
        if color.ndim != 3 or color.shape[2] != 3 or color.dtype != np.uint8:
            raise ValueError(f"color must be uint8 (H, W, 3) RGB, got {color.dtype} {color.shape}")
        x = (color.astype(np.float32) / 255.0 - self.mean) / self.std
        if self.layout == "rgbd":
            from specdepth.nets.samples import depth_channels

            if raw_depth is None:
                raise InputError(f"{self.path}: an RGB-D network (model card input layout rgbd): pass the raw depth "
                                 "(raw_depth=, float32 metres aligned with the colour), or use an RGB network")
            raw_depth = np.asarray(raw_depth, dtype=np.float32)
            if raw_depth.shape != color.shape[:2]:
                raise ValueError(f"raw_depth must be (H, W) = {color.shape[:2]} like the colour, got {raw_depth.shape}")
            x = np.concatenate([x, depth_channels(raw_depth)], axis=2)
        x, pads = pad_to_multiple(x, self.stride)
        return np.ascontiguousarray(x.transpose(2, 0, 1)[None], dtype=np.float32), pads

    def postprocess_all(self, raw: dict[str, np.ndarray], pads) -> dict[str, np.ndarray]:
        """The outputs at the input size: normals (H, W, 3) unit, the others (H, W); the
        probabilities clipped to [0, 1], κ to >= 0."""
        out = {}
        for name, value in raw.items():
            if name == "normals":
                n = unpad(value[0], pads, channels_first=True).transpose(1, 2, 0).astype(np.float32)
                length = np.linalg.norm(n, axis=2, keepdims=True)
                out[name] = np.ascontiguousarray(n / np.maximum(length, 1e-12), dtype=np.float32)
            else:
                v = unpad(value[0, 0], pads, channels_first=True)
                v = np.maximum(v, 0.0) if name == "confidence" else np.clip(v, 0.0, 1.0)
                out[name] = np.ascontiguousarray(v, dtype=np.float32)
        return out

    def predict_all(self, color: np.ndarray, raw_depth: np.ndarray | None = None) -> dict[str, np.ndarray]:
        """Every output of the network by name (see the module docstring) for one uint8 (H, W, 3)
        RGB image of any size (and, for RGB-D networks, its raw depth in metres)."""
        x, pads = self.preprocess(color, raw_depth)
        return self.postprocess_all(self.run(x), pads)

    def predict(self, color: np.ndarray, raw_depth: np.ndarray | None = None) -> Prediction:
        """Normals and boundary probability of one uint8 (H, W, 3) RGB image of any size."""
        out = self.predict_all(color, raw_depth)
        return Prediction(out.get("normals"), out.get("boundary"))

    __call__ = predict


class CombinedPredictor:
    """Normals from one predictor and the boundary from another (e.g. two single-task networks);
    same ``predict`` / ``predict_all`` API (the extra heads from the normals network first).
    Either may be None."""

    def __init__(self, normals: Predictor | None, boundary: Predictor | None) -> None:
        if normals is None and boundary is None:
            raise ValueError("CombinedPredictor needs at least one predictor")
        self.normals_predictor, self.boundary_predictor = normals, boundary
        self.outputs = tuple(n for n, p in (("normals", normals), ("boundary", boundary)) if p is not None)
        self.layout = "rgbd" if any(p is not None and p.layout == "rgbd" for p in (normals, boundary)) else "rgb"

    def predict_all(self, color: np.ndarray, raw_depth: np.ndarray | None = None) -> dict[str, np.ndarray]:
        out: dict[str, np.ndarray] = {}
        if self.normals_predictor is not None:
            out = {k: v for k, v in self.normals_predictor.predict_all(color, raw_depth).items() if k != "boundary"}
        if self.boundary_predictor is not None:
            more = self.boundary_predictor.predict_all(color, raw_depth)
            out |= {k: v for k, v in more.items() if k != "normals" and (k == "boundary" or k not in out)}
        return out

    def predict(self, color: np.ndarray, raw_depth: np.ndarray | None = None) -> Prediction:
        n = self.normals_predictor.predict(color, raw_depth).normals if self.normals_predictor else None
        b = self.boundary_predictor.predict(color, raw_depth).boundary if self.boundary_predictor else None
        return Prediction(n, b)

    __call__ = predict


def load_predictor(weights: str | Path, backend: str = "auto", device: str = "cpu", bf16: bool = False,
                   threads: int | None = None, layout: str | None = None) -> Predictor:
    """A predictor for ``weights`` (``<name>.safetensors`` or ``<name>.onnx`` with ``<name>.json``).

    Args:
        backend: "torch", "onnx" or "auto" (by the file's suffix).
        device: torch device for the PyTorch backend ("cpu", "cuda").
        bf16: PyTorch backend: bfloat16 autocast + channels_last (2-3x faster on CPUs with AMX).
        threads: intra-op threads (None: the library's default).
        layout: the input layout the caller feeds, "rgb" or "rgbd" (None: either).

    Raises:
        InputError: missing file or card, hash mismatch, a file that is not such weights, a
        network for another input layout than ``layout``, or the PyTorch backend without torch.
    """
    path = Path(weights)
    if layout is not None:
        check_layout(path, read_card(path), layout)
    return Predictor(path, backend, device, bf16, threads)


def check_layout(path: str | Path, card: dict, layout: str) -> None:
    """InputError (one line naming the file and what to do) unless the network of ``card`` takes
    the input ``layout`` ("rgb" or "rgbd")."""
    have = card_layout(card)
    if have != layout:
        what = {"rgb": "RGB (3 channels)", "rgbd": "RGB-D (colour + raw depth, 5 channels)"}
        raise InputError(f"{path}: a network for {what[have]} input (model card input layout {have}), but {what[layout]} "
                         f"is given; use weights trained with --input-layout {layout}")
