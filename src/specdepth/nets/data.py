"""A torch Dataset over the sample folders of ``specdepth generate`` (README "Make synthetic
training data"): colour (+ raw D435 depth), normals, boundaries and the extra labels.

Each item, at the training resolution (W, H): ``image`` float32 (C, H, W): (colour / 255 - mean)
/ std, then for ``inputs="rgbd"`` raw depth / DEPTH_SCALE_M (0 = none) and its validity (0/1);
``normals`` float32 (3, H, W) unit vectors; ``boundary`` float32 (1, H, W), 1 = boundary;
``valid`` bool (H, W), pixels with a true normal; ``index``; the asked ``labels`` (see
:class:`SampleDataset`). Geometry (:func:`specdepth.nets.samples.geometry`): the largest centred
(augmentation: randomly placed) crop of aspect W:H — or, with ``object_crop_p``, a crop around an
object (:func:`~specdepth.nets.samples.object_crop_box`) — resized to W x H: colour by area or
bilinear, boundaries by "any boundary pixel in the footprint", everything else by nearest
neighbour. Augmentation draws from ``numpy.random.default_rng((seed, epoch, index))``: the same
items for any worker count and order.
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
from specdepth.nets.samples import depth_channels, extras, geometry, object_crop_box, read_item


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
        inputs: "rgb" (image (3, H, W)) or "rgbd" (image (5, H, W): RGB, raw depth in units of
            :data:`~specdepth.nets.samples.DEPTH_SCALE_M` metres with 0 where missing, validity
            1 where raw > 0; from raw_depth.png, resized by nearest neighbour).
        labels: any of "object" (key ``object`` bool (H, W): instance mask > 0),
            "reliability" (``reliability`` float32 (1, H, W), 1 = raw depth missing or wrong
            (:func:`specdepth.metrics.reliability.reliability_labels`), and
            ``reliability_valid`` bool (H, W), where the truth has depth) and "transparent"
            (``transparent`` float32 (1, H, W), 1 = material class TRANSPARENT); nearest
            neighbour, same crop and flip as the image.
        object_crop_p: probability per item of an object-centred crop
            (:func:`~specdepth.nets.samples.object_crop_box`, a random object, its box times a
            factor drawn from ``object_crop_scale``) instead of the whole-frame crop; items
            without an object keep the whole-frame crop. It draws from the item's rng, also
            when ``augment`` is None (then without flip or other augmentation).

    The defaults give the items of RGB-only training, unchanged.
    """

    def __init__(self, folders: Sequence[Path], task: str, size: tuple[int, int], mean: Sequence[float],
                 std: Sequence[float], augment: Augment | None = None, jitter: bool = False, seed: int = 0,
                 inputs: str = "rgb", labels: Sequence[str] = (), object_crop_p: float = 0.0,
                 object_crop_scale: tuple[float, float] = (1.5, 3.0)) -> None:
        self.folders = list(folders)
        self.task = task
        self.size = (int(size[0]), int(size[1]))
        self.mean = np.asarray(mean, dtype=np.float32)
        self.std = np.asarray(std, dtype=np.float32)
        self.augment = augment
        self.jitter = jitter
        self.seed = int(seed)
        self.epoch = 0
        self.inputs = inputs
        self.labels = tuple(dict.fromkeys(labels))
        if not 0.0 <= float(object_crop_p) <= 1.0:
            raise ValueError(f"object_crop_p must be in [0, 1], got {object_crop_p}")
        lo, hi = (float(v) for v in object_crop_scale)
        if not 0 < lo <= hi:
            raise ValueError(f"object_crop_scale must be (low, high) with 0 < low <= high, got {object_crop_scale}")
        self.object_crop_p = float(object_crop_p)
        self.object_crop_scale = (lo, hi)
        self.extra = extras(inputs, self.labels, mask=self.object_crop_p > 0)  # ValueError for unknown names

    def set_epoch(self, epoch: int) -> None:
        self.epoch = int(epoch)

    def __len__(self) -> int:
        return len(self.folders)

    def arrays(self, index: int) -> dict[str, np.ndarray]:
        """The item as numpy arrays before normalisation, at the training size: color float32
        (H, W, 3) in [0, 1], normals float32 (H, W, 3), boundary bool (H, W), and the extra ones
        of :func:`specdepth.nets.samples.read_item` (raw_depth float32 metres, mask uint8,
        object / reliability / reliability_valid / transparent bool)."""
        item = read_item(self.folders[index], self.task, self.extra)
        aug = self.augment
        use_rng = aug is not None or self.object_crop_p > 0
        rng = np.random.default_rng((self.seed, self.epoch, index)) if use_rng else None
        flip = bool(aug is not None and aug.hflip and rng.random() < 0.5)
        box = None
        if self.object_crop_p > 0 and rng.random() < self.object_crop_p:
            box = object_crop_box(item["mask"], self.size, rng, self.object_crop_scale)
        item = geometry(item, self.size, rng if (aug is not None and aug.random_crop) else None, flip, box)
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
        image = (item["color"] - self.mean) / self.std
        if self.inputs == "rgbd":
            image = np.concatenate([image, depth_channels(item["raw_depth"])], axis=2)
        out = {"image": torch.from_numpy(np.ascontiguousarray(image.transpose(2, 0, 1))), "index": index}
        if "normals" in item:
            n = item["normals"]
            out["normals"] = torch.from_numpy(np.ascontiguousarray(n.transpose(2, 0, 1)))
            out["valid"] = torch.from_numpy(np.linalg.norm(n, axis=2) > 0.5)
        if "boundary" in item:
            out["boundary"] = torch.from_numpy(item["boundary"].astype(np.float32)[None])
            out.setdefault("valid", torch.ones(self.size[1], self.size[0], dtype=torch.bool))
        for key in self.labels:
            if key == "object":
                out["object"] = torch.from_numpy(np.ascontiguousarray(item["object"]))
            else:
                out[key] = torch.from_numpy(item[key].astype(np.float32)[None])
                if key == "reliability":
                    out["reliability_valid"] = torch.from_numpy(np.ascontiguousarray(item["reliability_valid"]))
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


