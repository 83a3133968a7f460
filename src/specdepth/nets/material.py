"""The material network (thesis IV.3): one image regression model, masked photo -> material.

A timm classifier (``pretrained=False``: no download, the weights come from our training) whose
last layer gives the material values through a sigmoid, each in [0, 1]: 5 outputs (metallic,
roughness, base colour R, G, B, linear RGB) or 4 (roughness, R, G, B: data rendered with
metallic 0 and a point light near the camera). Input: (B, 3 or 6, S, S) — the masked crop, or
the masked crop and the full crop (:func:`specdepth.nets.material_inputs.prepare_input`), normalised
per channel with the training set's mean/std (:func:`material_mean_std`). Loss: MSE over the
outputs and the samples (:func:`material_loss`). Encoders: any timm model name;
:data:`MATERIAL_ENCODERS` lists the ones measured (docs/nets/notes.md; the thesis used
``inception_v4``). Weights: :func:`specdepth.nets.models.save_weights`; ONNX:
:func:`specdepth.nets.export.export_onnx`; on photos:
:class:`specdepth.nets.material_predict.MaterialPredictor` (torch-free for ``.onnx``).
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
from specdepth.nets.config import DEFAULT_MATERIAL_ENCODER, MATERIAL_ENCODERS
from specdepth.nets.material_inputs import DEFAULT_MARGIN, DEFAULT_SIZE, INPUT_CHANNELS, prepare_input
from specdepth.metrics.material import truth_vector

TASK = "material"
MATERIAL_OUTPUTS = {5: ("metallic", "roughness", "r", "g", "b"), 4: ("roughness", "r", "g", "b")}


class MaterialNet(nn.Module):
    """timm encoder + linear head + sigmoid; ``forward`` maps (B, C, S, S) to (B, O) in [0, 1]."""

    task = TASK
    output_name = "material"  # the one output's name (ONNX graph, predictors)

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
                         seed: int | None = None, pretrained: bool = False) -> MaterialNet:
    """The material network; ``seed`` seeds torch before building (reproducible initial weights);
    ``pretrained`` starts a ``tf_efficientnet_lite0..2`` encoder from ImageNet weights
    (:mod:`specdepth.nets.pretrained`; 6 input channels: the RGB kernel repeated, halved).

    Raises ValueError for channels other than 3/6, outputs other than 4/5 or an unknown encoder;
    InputError for ``pretrained`` without ImageNet weights installed for ``encoder``."""
    if pretrained:
        from specdepth.nets.pretrained import load_imagenet_weights, require_pretrained

        require_pretrained(encoder)
    if seed is not None:
        torch.manual_seed(seed)
    model = MaterialNet(encoder, in_channels, n_outputs)
    if pretrained:
        load_imagenet_weights(model.net, encoder)
    return model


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
    from specdepth.scene.sample import missing_files

    folders = find_samples(root, None, limit)
    for folder in folders:
        missing = missing_files(folder, ("mask", "material"))
        if missing:
            raise InputError(f"{folder}: missing {', '.join(missing)}; material training needs a dataset made with "
                             "specdepth generate --mode material")
    return folders


def read_material_sample(folder: Path) -> tuple[np.ndarray, np.ndarray, dict]:
    """(colour uint8 (H, W, 3), mask bool (H, W), material dict) of one sample folder."""
    from specdepth.scene.sample import read_sample

    sample = read_sample(folder, ("color", "mask", "material"))
    return sample["color"], sample["mask"] >= 128, sample["material"]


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
