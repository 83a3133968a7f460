"""The material network's task (thesis IV.3): :class:`MaterialTask`, and its evaluation.

MSE averaged over outputs and samples, Adam (lr 1e-3), batch 8, ReduceLROnPlateau (x0.1 after
3 epochs without improvement of the validation MSE, or of the training loss without a
validation set); the best epoch has the lowest validation MSE (else training loss). Inputs
normalised with the training set's own per-channel mean/std (or the --init weights'').
Augmentation: crop jitter and mirroring only (:func:`specdepth.nets.material_inputs.prepare_input`)
— never colour jitter, the colour is a target. ONNX: ``image`` (N, C, S, S) -> ``material`` (N, O).
"""

from __future__ import annotations

import numpy as np
import torch
from torch.utils.data import DataLoader

from specdepth.errors import InputError
from specdepth.metrics.material import PARAMETERS, material_metrics
from specdepth.nets import distributed
from specdepth.nets.config import MaterialTrainConfig
from specdepth.nets.material import (
    MATERIAL_OUTPUTS,
    TASK,
    MaterialDataset,
    build_material_model,
    find_material_samples,
    material_loss,
    material_mean_std,
)
from specdepth.nets.task import Task, batches

LOG_COLUMNS = ("epoch", "lr", "train_loss", "val_mse") + tuple(f"val_mae_{p}" for p in PARAMETERS) + (
    "best", "epoch_seconds", "step_seconds", "samples")
INPUT_NAME = "image"
TOLERANCE = 1e-4  # max |ONNX - PyTorch| of values in [0, 1]


class MaterialTask(Task):
    """The material regression network: see the module docstring."""

    name = TASK
    config_class = MaterialTrainConfig
    log_columns = LOG_COLUMNS
    summary_keys = ("train_loss", "val_mse")

    def versions(self) -> dict:
        import timm

        from specdepth import __version__

        return {"specdepth": __version__, "torch": torch.__version__, "timm": timm.__version__}

    def resolve(self, config: MaterialTrainConfig) -> MaterialTrainConfig:
        if config.init:
            self.init_input(config)
        folders = find_material_samples(config.data, config.max_samples)
        config.train_samples = len(folders)
        config.val_samples = len(find_material_samples(config.val)) if config.val else None
        if config.mean is None or config.std is None:
            config.mean, config.std = material_mean_std(folders, config.inputs, config.size)
        config.versions = self.versions()
        return config

    def build(self, config: MaterialTrainConfig, resume: bool):
        return build_material_model(config.encoder, config.inputs, config.outputs, seed=config.seed,
                                    pretrained=config.pretrained and not resume)

    def _dataset(self, config: MaterialTrainConfig, folders, train: bool = False) -> MaterialDataset:
        return MaterialDataset(folders, channels=config.inputs, outputs=MATERIAL_OUTPUTS[config.outputs],
                               mean=config.mean, std=config.std, size=config.size, train=train, seed=config.seed)

    def train_sets(self, config: MaterialTrainConfig) -> dict:
        dataset = self._dataset(config, find_material_samples(config.data, config.max_samples), train=config.augment)
        if len(dataset) < 2:
            raise InputError(f"{config.data}: fewer than 2 samples show their object; nothing to train on")
        return {1: dataset}

    def val_loader(self, config: MaterialTrainConfig, device: torch.device) -> DataLoader:
        return DataLoader(self._dataset(config, find_material_samples(config.val)), batch_size=config.batch)

    def drop_last(self, config: MaterialTrainConfig, size: int, world: distributed.World) -> bool:
        return (size // world.size) % config.batch == 1  # a last batch of one: BatchNorm cannot train on it

    def loss(self, out, batch: dict, config: MaterialTrainConfig):
        return material_loss(out, batch["target"]), {}

    def validate(self, model, loader, config: MaterialTrainConfig, device: torch.device):
        pred, truth = predict_dataset(model, loader, config.bf16, device)
        val = material_metrics(pred, truth, MATERIAL_OUTPUTS[config.outputs])
        row = {"val_mse": val["mse"], **{f"val_mae_{k}": v for k, v in val["mae"].items()}}
        return val["mse"], row, {"val_mse": val["mse"], "val_mae": val["mae"]}

    def card(self, config: MaterialTrainConfig, epoch: int, metrics: dict, seconds: float, device: torch.device) -> dict:
        from specdepth.nets.card import utc_now
        from specdepth.nets.samples import dataset_summary

        return {
            "input": {"color": "sRGB uint8 / 255; square crop around the mask, resized to size x size "
                               "(specdepth.nets.material_inputs.prepare_input); then (x - mean) / std per channel",
                      "channels": ["masked R", "masked G", "masked B"] + (["R", "G", "B"] if config.inputs == 6 else []),
                      "size": config.size, "margin": config.margin, "mean": config.mean, "std": config.std,
                      "normalization": "dataset", "training_resolution": [config.size, config.size]},
            "training": {"data": dataset_summary(config.data, config.train_samples or 0),
                         "val": {"path": config.val, "samples": config.val_samples} if config.val else None,
                         "epochs": config.epochs, "epoch_selected": epoch, "seconds": round(seconds, 1),
                         "device": str(device)},
            "settings": config.to_dict(),
            "init": config.init,
            "metrics": {"epoch": epoch, **metrics},
            "created": utc_now(),
            "versions": config.versions,
        }

    def onnx_graph(self, model, card: dict) -> dict:
        size = int(card["input"]["size"])
        x = torch.randn(2, model.in_channels, size, size, generator=torch.Generator().manual_seed(0))
        out = model.output_name
        return {"net": model.eval(), "x": x, "input": INPUT_NAME, "outputs": [out],
                "axes": {INPUT_NAME: {0: "batch"}, out: {0: "batch"}},
                "shape": f"(N, {model.in_channels}, {size}, {size}) float32", "tolerance": TOLERANCE}


def predict_dataset(model, loader: DataLoader, bf16: bool = False,
                    device: torch.device | None = None) -> tuple[np.ndarray, np.ndarray]:
    """(predictions (N, O), targets (N, O)) of ``model`` over ``loader``."""
    device = device or torch.device("cpu")
    model.eval()
    preds, truths = [], []
    with torch.inference_mode(), torch.autocast(device.type, dtype=torch.bfloat16, enabled=bf16):
        for batch in batches(loader, device, channels_last=bf16):
            preds.append(model(batch["image"]).float().cpu().numpy())
            truths.append(batch["target"].cpu().numpy())
    return np.concatenate(preds), np.concatenate(truths)


def evaluate_material(predictor, folders, bf16: bool = False, batch: int = 16) -> dict:
    """:func:`~specdepth.metrics.material.material_metrics` of a
    :class:`~specdepth.nets.material_predict.MaterialPredictor` over the sample folders (samples
    whose object is not visible are skipped and counted)."""
    ds = MaterialDataset(folders, predictor.channels, predictor.outputs, predictor.mean, predictor.std, predictor.size)
    pred, truth = [], []
    for i in range(0, len(ds), batch):
        items = [ds[j] for j in range(i, min(i + batch, len(ds)))]
        pred.append(predictor.predict_batch(torch.stack([it["image"] for it in items])))
        truth.append(np.stack([it["target"].numpy() for it in items]))
    if not pred:
        raise InputError("no sample shows its object (every mask is empty)")
    out = material_metrics(np.concatenate(pred), np.concatenate(truth), predictor.outputs)
    out["skipped_empty_mask"] = len(ds.skipped)
    return out
