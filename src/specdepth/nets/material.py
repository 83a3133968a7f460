"""The material network (thesis IV.3): one image regression model, masked photo -> material.

A timm classifier (built with ``pretrained=False``: no download, weights come from our training)
whose last layer gives the material values through a sigmoid, so every output is in [0, 1]:

- 5 outputs (first experiment): metallic, roughness, base colour R, G, B (linear RGB);
- 4 outputs (second experiment, data rendered with metallic 0 and a point light near the
  camera): roughness, R, G, B.

Input: (B, 3 or 6, S, S) — the masked crop, or the masked crop and the full crop
(:func:`specdepth.material.inputs.prepare_input`), normalised per channel with the training set's
mean/std (:func:`material_mean_std`), as the other networks are. Loss: MSE averaged over the
outputs and the samples (:func:`material_loss`, thesis IV.3). Encoders: any timm model name;
:data:`MATERIAL_ENCODERS` lists the ones measured here (the thesis used ``inception_v4``).

Weights are saved and loaded with :mod:`specdepth.nets.card` (safetensors + model card with
SHA-256) and exported with :func:`export_material_onnx`; :class:`MaterialPredictor`
(:mod:`specdepth.nets.material_predict`, torch-free for ``.onnx``) runs them on a photo and a mask.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import numpy as np
import torch
import torch.nn.functional as F
from torch import nn
from torch.utils.data import Dataset

from specdepth.errors import InputError
from specdepth.material.inputs import DEFAULT_MARGIN, DEFAULT_SIZE, INPUT_CHANNELS, prepare_input
from specdepth.material.metrics import truth_vector

TASK = "material"
MATERIAL_OUTPUTS = {5: ("metallic", "roughness", "r", "g", "b"), 4: ("roughness", "r", "g", "b")}
#: timm encoders measured on this machine (training step, batch 8, 128², 6 channels, 2 busy cores,
#: bf16: resnet18 0.47 s, resnet10t 0.30 s, mobilenetv3_large_100 0.70 s, efficientnet_b0 1.08 s,
#: inception_v4 6.6 s).
MATERIAL_ENCODERS = ("resnet18", "resnet10t", "mobilenetv3_large_100", "efficientnet_b0", "inception_v4")
DEFAULT_MATERIAL_ENCODER = "resnet18"
COLOR_FILE, MASK_FILE, MATERIAL_FILE = "color.png", "mask.png", "material.json"
OUTPUT_DOCS = {"metallic": "metallic in [0, 1]", "roughness": "roughness in [0, 1]",
               "r": "base colour red, linear RGB in [0, 1]", "g": "base colour green, linear RGB in [0, 1]",
               "b": "base colour blue, linear RGB in [0, 1]"}


class MaterialNet(nn.Module):
    """timm encoder + linear head + sigmoid; ``forward`` maps (B, C, S, S) to (B, O) in [0, 1]."""

    task = TASK

    def __init__(self, encoder: str = DEFAULT_MATERIAL_ENCODER, in_channels: int = 6, n_outputs: int = 5) -> None:
        super().__init__()
        import timm

        if in_channels not in INPUT_CHANNELS:
            raise ValueError(f"in_channels must be 3 or 6, got {in_channels}")
        if n_outputs not in MATERIAL_OUTPUTS:
            raise ValueError(f"n_outputs must be 5 (metallic, roughness, R, G, B) or 4 (roughness, R, G, B), got {n_outputs}")
        if encoder not in timm.list_models():
            raise ValueError(f"unknown timm encoder {encoder!r}; measured ones: {', '.join(MATERIAL_ENCODERS)}")
        self.encoder_name, self.in_channels = encoder, in_channels
        self.outputs = MATERIAL_OUTPUTS[n_outputs]
        self.net = timm.create_model(encoder, pretrained=False, num_classes=n_outputs, in_chans=in_channels)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        if x.ndim != 4 or x.shape[1] != self.in_channels:
            raise ValueError(f"input must be (B, {self.in_channels}, H, W), got shape {tuple(x.shape)}")
        return torch.sigmoid(self.net(x).float())

    def spec(self) -> dict:
        """What :func:`material_from_spec` needs (stored in checkpoints and model cards)."""
        return {"task": TASK, "arch": "regression", "encoder": self.encoder_name, "in_channels": self.in_channels,
                "outputs": list(self.outputs), "stride": 1}


def build_material_model(encoder: str = DEFAULT_MATERIAL_ENCODER, in_channels: int = 6, n_outputs: int = 5,
                         seed: int | None = None) -> MaterialNet:
    """The material network; ``seed`` seeds torch before building (reproducible initial weights).

    Raises ValueError for channels other than 3/6, outputs other than 4/5 or an unknown encoder."""
    if seed is not None:
        torch.manual_seed(seed)
    return MaterialNet(encoder, in_channels, n_outputs)


def material_from_spec(spec: dict) -> MaterialNet:
    """Inverse of :meth:`MaterialNet.spec` (random weights)."""
    return MaterialNet(spec["encoder"], int(spec["in_channels"]), len(spec["outputs"]))


def material_loss(pred: torch.Tensor, target: torch.Tensor) -> torch.Tensor:
    """MSE averaged over outputs and samples (thesis IV.3): mean over (B, O) of (pred - target)²."""
    if pred.shape != target.shape:
        raise ValueError(f"prediction {tuple(pred.shape)} and target {tuple(target.shape)} differ in shape")
    return F.mse_loss(pred.float(), target.float(), reduction="mean")


# ------------------------------------------------------------------------------------ data


def find_material_samples(root: str | Path, limit: int | None = None) -> list[Path]:
    """Sample folders of a ``specdepth generate --mode material`` dataset, in index order.

    Raises InputError for a missing folder, no samples, or a sample without colour, mask or
    material.json."""
    from specdepth.nets.samples import find_samples

    folders = find_samples(root, None, limit)
    for folder in folders:
        missing = [n for n in (MASK_FILE, MATERIAL_FILE) if not (folder / n).is_file()]
        if missing:
            raise InputError(f"{folder}: missing {', '.join(missing)}; material training needs a dataset made with "
                             "specdepth generate --mode material")
    return folders


def read_material_sample(folder: Path) -> tuple[np.ndarray, np.ndarray, dict]:
    """(colour uint8 (H, W, 3), mask bool (H, W), material dict) of one sample folder."""
    from specdepth.io import read_color
    from specdepth.jsonfile import read_json

    color = read_color(folder / COLOR_FILE)
    mask = read_color(folder / MASK_FILE)[..., 0] >= 128
    if mask.shape != color.shape[:2]:
        raise InputError(f"{folder / MASK_FILE}: size differs from {COLOR_FILE}")
    return color, mask, read_json(folder / MATERIAL_FILE, "a material.json")


class MaterialDataset(Dataset):
    """Items {"image": float32 (C, S, S) normalised, "target": float32 (O,), "index"} of material
    samples, all held in memory (a 128² sample is 64 kB). ``train=True`` draws the crop jitter and
    mirror from ``numpy.random.default_rng((seed, epoch, index))``; call :meth:`set_epoch`.
    Samples whose object is not visible (empty mask) are left out (:attr:`skipped`)."""

    def __init__(self, folders: Sequence[Path], channels: int, outputs: Sequence[str], mean: Sequence[float],
                 std: Sequence[float], size: int = DEFAULT_SIZE, train: bool = False, seed: int = 0) -> None:
        self.channels, self.outputs, self.size, self.train, self.seed = channels, tuple(outputs), size, train, seed
        self.mean = np.asarray(mean, dtype=np.float32)
        self.std = np.asarray(std, dtype=np.float32)
        if self.mean.shape != (channels,) or self.std.shape != (channels,):
            raise ValueError(f"mean/std need {channels} values")
        self.items, self.skipped = [], []
        for folder in folders:
            color, mask, material = read_material_sample(Path(folder))
            if not mask.any():
                self.skipped.append(Path(folder))
                continue
            self.items.append((color, mask, truth_vector(material, self.outputs)))
        self.epoch = 0

    def set_epoch(self, epoch: int) -> None:
        self.epoch = int(epoch)

    def __len__(self) -> int:
        return len(self.items)

    def __getitem__(self, index: int) -> dict:
        color, mask, target = self.items[index]
        rng = np.random.default_rng((self.seed, self.epoch, index)) if self.train else None
        x = prepare_input(color, mask, self.channels, self.size, DEFAULT_MARGIN, rng)
        x = (x - self.mean) / self.std
        return {"image": torch.from_numpy(np.ascontiguousarray(x.transpose(2, 0, 1))),
                "target": torch.from_numpy(target), "index": index}


def material_mean_std(folders: Sequence[Path], channels: int, size: int = DEFAULT_SIZE,
                      max_images: int = 256) -> tuple[list[float], list[float]]:
    """Per-channel mean / std of the (centred, unaugmented) network inputs of up to
    ``max_images`` evenly spaced samples, pooled over pixels."""
    import math

    if not folders:
        raise InputError("no training samples to compute the input normalisation from")
    step = max(1, math.ceil(len(folders) / max(1, max_images)))
    total, total_sq, count = np.zeros(channels), np.zeros(channels), 0
    for folder in list(folders)[::step]:
        color, mask, _ = read_material_sample(Path(folder))
        if not mask.any():
            continue
        flat = prepare_input(color, mask, channels, size).reshape(-1, channels).astype(np.float64)
        total += flat.sum(0)
        total_sq += (flat * flat).sum(0)
        count += flat.shape[0]
    if count == 0:
        raise InputError("no training sample shows its object (every mask is empty)")
    mean = total / count
    std = np.sqrt(np.maximum(total_sq / count - mean * mean, 1e-12))
    return [round(float(v), 6) for v in mean], [round(float(v), 6) for v in std]


# ------------------------------------------------------------------------------- inference

from specdepth.nets.material_predict import MaterialPredictor  # noqa: E402  (re-exported: torch-free module)

ONNX_INPUT = "image"


def export_material_onnx(weights: str | Path, out: str | Path, opset: int = 18, check_tolerance: float = 1e-4) -> dict:
    """Write ``out`` (.onnx: input ``image`` float32 (N, C, S, S) normalised as the card says, output
    ``material`` (N, O) in [0, 1]) from ``weights`` and the model card beside it, with an ``onnx``
    entry (file, sha256, opset, max_abs_diff_vs_torch). Checked under ONNX Runtime against PyTorch
    on a random input; RuntimeError (nothing written) above ``check_tolerance``."""
    import warnings

    import onnxruntime as ort

    from specdepth.io.atomic import atomic_write
    from specdepth.jsonfile import write_json
    from specdepth.nets.card import card_path, load_weights, sha256_file

    out = Path(out)
    if out.suffix.lower() != ".onnx":
        raise InputError(f"{out}: the ONNX file name must end in .onnx")
    model, card = load_weights(weights)
    if card["model"].get("task") != TASK:
        raise InputError(f"{weights}: not a material network")
    size = int(card["input"]["size"])
    x = torch.randn(2, model.in_channels, size, size, generator=torch.Generator().manual_seed(0))
    with atomic_write(out) as tmp, warnings.catch_warnings():
        warnings.simplefilter("ignore")
        torch.onnx.export(model, (x,), str(tmp), input_names=[ONNX_INPUT], output_names=["material"],
                          dynamic_axes={ONNX_INPUT: {0: "batch"}, "material": {0: "batch"}}, opset_version=opset,
                          dynamo=False, do_constant_folding=True)
        with torch.inference_mode():
            ref = model(x).numpy()
        got = ort.InferenceSession(str(tmp), providers=["CPUExecutionProvider"]).run(None, {ONNX_INPUT: x.numpy()})[0]
        diff = float(np.abs(ref - got).max())
        if not diff <= check_tolerance:
            raise RuntimeError(f"ONNX export differs from PyTorch by {diff:.3g} (> {check_tolerance}); not written")
    entry = {"file": out.name, "sha256": sha256_file(out), "opset": opset, "max_abs_diff_vs_torch": diff,
             "input": {"name": ONNX_INPUT, "shape": f"(N, {model.in_channels}, {size}, {size}) float32"},
             "outputs": ["material"]}
    new_card = dict(card) | {"onnx": entry}
    if card_path(out) != card_path(weights):
        new_card["source"] = {"file": Path(weights).name, "sha256": card.get("sha256")}
    write_json(card_path(out), new_card)
    return entry
