"""What a task tells the one training loop (:mod:`specdepth.nets.train`) and the exporter
(:mod:`specdepth.nets.export`): :class:`Task`, subclassed once per family of networks
(:mod:`~specdepth.nets.map_task`: normals, boundaries, joint; :mod:`~specdepth.nets.material_task`:
material) and found by name in :mod:`specdepth.nets.tasks`.

A task builds its model from a config, resolves what a new run computes (sample counts, input
normalisation, versions), makes its datasets, computes its loss and validation metrics, and
fills its model card's task fields and its ONNX graph's names. The loop does the rest (epochs,
schedule, checkpoints and resume, log, progress, best epoch, weights, torchrun).
"""

from __future__ import annotations

import math

import torch
from torch.utils.data import DataLoader, Dataset

from specdepth.nets import distributed


class Task:
    """The interface; subclasses fill in every method that raises NotImplementedError."""

    #: the task's name (``model.task`` in the card) and the config class of its runs
    name: str = "?"
    config_class: type = object
    #: log.csv columns, and the log entries the per-epoch console line shows
    log_columns: tuple[str, ...] = ()
    summary_keys: tuple[str, ...] = ("train_loss",)

    # -------------------------------------------------------------- configuration, model

    def versions(self) -> dict:
        """The library versions the card and config record."""
        raise NotImplementedError

    def resolve(self, config):
        """``config`` (new run, checked) with what the run computes filled in: sample counts,
        mean / std (from the --init weights' card when given), versions. InputError for bad data."""
        raise NotImplementedError

    def build(self, config, resume: bool) -> torch.nn.Module:
        """The task's network for ``config``, seeded random weights (ImageNet encoder with
        ``pretrained`` unless ``resume``)."""
        raise NotImplementedError

    def initial_model(self, config, resume: bool = False) -> torch.nn.Module:
        """:meth:`build`, then the --init weights (``config.init``) for a new run."""
        model = self.build(config, resume)
        if config.init and not resume:
            from specdepth.nets.init_weights import load_init

            load_init(model, config.init)
        return model

    @staticmethod
    def init_input(config) -> dict:
        """Fill ``config.init`` (file, SHA-256) and its mean / std from the --init weights' card;
        returns the card's "input"."""
        from specdepth.nets.init_weights import read_init

        config.init, card = read_init(config.init["file"])
        config.mean, config.std = list(card["input"]["mean"]), list(card["input"]["std"])
        return card["input"]

    # -------------------------------------------------------------- data, loss, metrics

    def train_sets(self, config) -> dict[int, Dataset]:
        """{stage: training Dataset} (stage 2 only where the config has a second stage); items
        are dicts with the input under "image"."""
        raise NotImplementedError

    def val_loader(self, config, device: torch.device) -> DataLoader | None:
        raise NotImplementedError

    def drop_last(self, config, size: int, world: distributed.World) -> bool:
        """Whether an epoch drops its last, smaller batch (BatchNorm cannot train on some)."""
        return False

    def loss(self, out, batch: dict, config) -> tuple[torch.Tensor, dict[str, float]]:
        """(loss, {log column: float} of its parts) of the network output ``out`` for ``batch``."""
        raise NotImplementedError

    def validate(self, model, loader: DataLoader, config, device: torch.device) -> tuple[float, dict, dict]:
        """(validation loss the schedule follows, {log column: value}, {card metric: value})."""
        raise NotImplementedError

    def selection_value(self, config, loss: float, row: dict, world: distributed.World) -> float:
        """What the best epoch minimises, from the monitored ``loss`` and the validation ``row``."""
        return loss

    def card(self, config, epoch: int, metrics: dict, seconds: float, device: torch.device) -> dict:
        """The model card's task fields ("input", "training", "settings", "metrics", ...)."""
        raise NotImplementedError

    # -------------------------------------------------------------- export

    def onnx_graph(self, model: torch.nn.Module, card: dict) -> dict:
        """What the ONNX export of ``model`` needs: "net" (the module to trace), "x" (the check
        input), "input" and "outputs" (names), "axes" (dynamic), "shape" (the input in words)
        and "tolerance" (max |ONNX - PyTorch| of the check)."""
        raise NotImplementedError


def nan_to(value: float, default: float) -> float:
    """``value``, or ``default`` where it is NaN (a metric with nothing to measure)."""
    return default if math.isnan(value) else value


def batches(loader, device: torch.device, channels_last: bool = False):
    """The batches (dicts) of ``loader`` with their tensors on ``device``; the input "image"
    channels_last when asked."""
    for batch in loader:
        out = {k: (v.to(device, non_blocking=True) if isinstance(v, torch.Tensor) else v) for k, v in batch.items()}
        if channels_last:
            out["image"] = out["image"].contiguous(memory_format=torch.channels_last)
        yield out
