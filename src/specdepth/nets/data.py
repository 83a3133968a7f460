"""A torch Dataset over the sample folders of ``specdepth generate`` (README "Make synthetic
training data"): colour, normals and boundaries (:mod:`specdepth.scene.sample`).

Each item, at the training resolution (W, H): ``image`` float32 (3, H, W), (colour / 255 -
mean) / std; ``normals`` float32 (3, H, W) unit vectors as stored (tasks normals, joint);
``boundary`` float32 (1, H, W), 1 = boundary (tasks boundaries, joint); ``valid`` bool (H, W),
pixels with a true normal (all of them in generated data); ``index``: the sample's position.

Geometry (:func:`specdepth.nets.samples.geometry`): the largest centred (or, with augmentation,
randomly placed) crop of aspect ratio W:H, resized to W x H — colour by area averaging or
bilinear, normals by nearest neighbour (never blended across a depth edge), boundaries by "any
boundary pixel in the footprint" when shrinking and nearest when enlarging. Augmentation
(training only, :class:`specdepth.nets.config.Augment`) draws from
``numpy.random.default_rng((seed, epoch, index))``: the same items for any worker count and order.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from pathlib import Path

import cv2
import numpy as np
import torch
from torch.utils.data import Dataset

from specdepth.errors import InputError
from specdepth.nets.config import Augment
from specdepth.nets.samples import geometry, read_item


def color_jitter(rgb: np.ndarray, rng: np.random.Generator, brightness: float, contrast: float,
                 saturation: float, hue: float) -> np.ndarray:
    """float32 (H, W, 3) in [0, 1] with torchvision-ColorJitter-like factors drawn from ``rng``:
    brightness, contrast, saturation in [1 - x, 1 + x], hue shift in [-hue, hue] of the circle,
    applied in that order."""
    b = rng.uniform(1 - brightness, 1 + brightness)
    c = rng.uniform(1 - contrast, 1 + contrast)
    s = rng.uniform(1 - saturation, 1 + saturation)
    hshift = rng.uniform(-hue, hue)
    x = np.clip(rgb * b, 0.0, 1.0)
    grey = x @ np.array([0.299, 0.587, 0.114], dtype=np.float32)
    x = np.clip((x - grey.mean()) * c + grey.mean(), 0.0, 1.0)
    grey = (x @ np.array([0.299, 0.587, 0.114], dtype=np.float32))[..., None]
    x = np.clip((x - grey) * s + grey, 0.0, 1.0).astype(np.float32)
    if hshift:
        hsv = cv2.cvtColor(x, cv2.COLOR_RGB2HSV)  # float32: H in degrees [0, 360)
        hsv[..., 0] = np.mod(hsv[..., 0] + 360.0 * hshift, 360.0)
        x = cv2.cvtColor(hsv, cv2.COLOR_HSV2RGB)
    return np.clip(x, 0.0, 1.0).astype(np.float32)


def blur(rgb: np.ndarray, sigma: float) -> np.ndarray:
    return cv2.GaussianBlur(rgb, (0, 0), sigmaX=sigma, sigmaY=sigma, borderType=cv2.BORDER_REFLECT_101)


class SampleDataset(Dataset):
    """Items of sample folders for ``task`` at ``size`` = (W, H); see the module docstring.

    Args:
        folders: sample folders (from :func:`specdepth.nets.samples.find_samples`).
        mean, std: per-channel normalisation of colour / 255 (RGB order).
        augment: None for validation (centred crop, no augmentation), else the training
            augmentation; ``jitter`` says whether colour jitter applies.
        seed: augmentation seed; call :meth:`set_epoch` before each epoch.
    """

    def __init__(self, folders: Sequence[Path], task: str, size: tuple[int, int], mean: Sequence[float],
                 std: Sequence[float], augment: Augment | None = None, jitter: bool = False, seed: int = 0) -> None:
        self.folders = list(folders)
        self.task = task
        self.size = (int(size[0]), int(size[1]))
        self.mean = np.asarray(mean, dtype=np.float32)
        self.std = np.asarray(std, dtype=np.float32)
        self.augment = augment
        self.jitter = jitter
        self.seed = int(seed)
        self.epoch = 0

    def set_epoch(self, epoch: int) -> None:
        self.epoch = int(epoch)

    def __len__(self) -> int:
        return len(self.folders)

    def arrays(self, index: int) -> dict[str, np.ndarray]:
        """The item as numpy arrays before normalisation: color float32 (H, W, 3) in [0, 1],
        normals float32 (H, W, 3), boundary bool (H, W)."""
        item = read_item(self.folders[index], self.task)
        aug = self.augment
        rng = np.random.default_rng((self.seed, self.epoch, index)) if aug is not None else None
        flip = bool(aug is not None and aug.hflip and rng.random() < 0.5)
        item = geometry(item, self.size, rng if (aug is not None and aug.random_crop) else None, flip)
        rgb = item["color"].astype(np.float32) / 255.0
        if aug is not None:
            if self.jitter:
                rgb = color_jitter(rgb, rng, aug.brightness, aug.contrast, aug.saturation, aug.hue)
            if aug.blur_p > 0 and rng.random() < aug.blur_p:
                rgb = blur(rgb, float(rng.uniform(*aug.blur_sigma)))
        item["color"] = rgb
        return item

    def __getitem__(self, index: int) -> dict[str, torch.Tensor]:
        item = self.arrays(index)
        rgb = (item["color"] - self.mean) / self.std
        out = {"image": torch.from_numpy(np.ascontiguousarray(rgb.transpose(2, 0, 1))), "index": index}
        if "normals" in item:
            n = item["normals"]
            out["normals"] = torch.from_numpy(np.ascontiguousarray(n.transpose(2, 0, 1)))
            out["valid"] = torch.from_numpy(np.linalg.norm(n, axis=2) > 0.5)
        if "boundary" in item:
            out["boundary"] = torch.from_numpy(item["boundary"].astype(np.float32)[None])
            out.setdefault("valid", torch.ones(self.size[1], self.size[0], dtype=torch.bool))
        return out


def dataset_mean_std(folders: Sequence[Path], size: tuple[int, int], max_images: int = 256) -> tuple[list[float], list[float]]:
    """Per-channel mean and standard deviation of colour / 255 over up to ``max_images`` evenly
    spaced samples, at the training resolution (centred crop, no augmentation), pooled over pixels."""
    if not folders:
        raise InputError("no training samples to compute the input normalisation from")
    step = max(1, math.ceil(len(folders) / max(1, max_images)))
    total = np.zeros(3)
    total_sq = np.zeros(3)
    count = 0
    for folder in list(folders)[::step]:
        rgb = geometry(read_item(folder, None), size, None)["color"].astype(np.float64) / 255.0
        flat = rgb.reshape(-1, 3)
        total += flat.sum(0)
        total_sq += (flat * flat).sum(0)
        count += flat.shape[0]
    mean = total / count
    std = np.sqrt(np.maximum(total_sq / count - mean * mean, 1e-12))
    return [round(float(v), 6) for v in mean], [round(float(v), 6) for v in std]


