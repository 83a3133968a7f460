"""Training and evaluation of the material network (thesis IV.3).

MSE averaged over outputs and samples, Adam, batch 8, the training set reshuffled every epoch
(order from torch.randperm seeded by (seed, epoch)), ReduceLROnPlateau (x0.1 after 3 epochs
without improvement of the validation MSE, or of the training loss without a validation set).
Inputs normalised with the training set's own per-channel mean/std. Augmentation: crop jitter
and mirroring only (:func:`specdepth.nets.material_inputs.prepare_input`) — never colour jitter, the
colour is a target.

``RUN_DIR`` after a run, as for the map networks (:mod:`specdepth.nets.train`)::

    config.json                 the resolved MaterialTrainConfig
    log.csv                     one row per epoch: loss, lr, validation MSE and MAE per output, timings
    checkpoint.safetensors/.json  last epoch (model + Adam + scheduler, no pickle); --resume continues
    <name>.safetensors/.json    the best epoch's weights (float16) and model card
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import torch
from torch.utils.data import DataLoader

from specdepth.errors import InputError
from specdepth.nets.material_inputs import DEFAULT_MARGIN, DEFAULT_SIZE, INPUT_CHANNELS
from specdepth.metrics.material import PARAMETERS, material_metrics
from specdepth.nets.checkpoint import load_checkpoint, save_checkpoint
from specdepth.nets.config import INIT_AND_PRETRAINED, RunConfig
from specdepth.nets.material import (
    DEFAULT_MATERIAL_ENCODER,
    MATERIAL_OUTPUTS,
    MaterialDataset,
    build_material_model,
    find_material_samples,
    material_loss,
    material_mean_std,
)
from specdepth.nets.train import _Log, _progress, resumed_config, seed_for

CONFIG_FORMAT = "specdepth.nets.material-config/1"
CONFIG_FILE, LOG_FILE = "config.json", "log.csv"
LOG_COLUMNS = ("epoch", "lr", "train_loss", "val_mse") + tuple(f"val_mae_{p}" for p in PARAMETERS) + (
    "best", "epoch_seconds", "step_seconds", "samples")
RESUMABLE = ("epochs", "progress", "threads")


@dataclass
class MaterialTrainConfig(RunConfig):
    """Everything a material training run depends on (saved resolved as RUN_DIR/config.json)."""

    KIND = "material training"

    data: str = ""
    output: str = ""
    val: str | None = None
    encoder: str = DEFAULT_MATERIAL_ENCODER
    pretrained: bool = False  # encoder from ImageNet weights (specdepth.nets.pretrained)
    init: dict | None = None  # {"file", "sha256"}: start from these weights (specdepth.nets.init_weights)
    inputs: int = 6  # 3: masked image; 6: masked + full crop
    outputs: int = 5  # 5: metallic, roughness, R, G, B; 4: roughness, R, G, B
    size: int = DEFAULT_SIZE  # square input side, pixels
    margin: float = DEFAULT_MARGIN
    epochs: int = 20
    batch: int = 8
    lr: float = 1e-3
    lr_factor: float = 0.1
    lr_patience: int = 3  # epochs without improvement before the factor applies (docs/nets/notes.md)
    seed: int = 0
    bf16: bool = False
    threads: int | None = None
    augment: bool = True
    max_samples: int | None = None
    name: str | None = None
    progress: bool = True
    mean: list[float] | None = None
    std: list[float] | None = None
    train_samples: int | None = None
    val_samples: int | None = None
    versions: dict = field(default_factory=dict)
    format: str = CONFIG_FORMAT

    def check(self) -> None:
        problems = []
        if self.inputs not in INPUT_CHANNELS:
            problems.append(f"--inputs must be 3 or 6, got {self.inputs}")
        if self.outputs not in MATERIAL_OUTPUTS:
            problems.append(f"--outputs must be 5 (metallic, roughness, R, G, B) or 4 (roughness, R, G, B), got {self.outputs}")
        if self.size < 32 or self.size % 32:
            problems.append(f"input size must be a multiple of 32 (>= 32), got {self.size}")
        if self.epochs < 0:
            problems.append("epochs must not be negative")
        if self.batch < 2:
            problems.append(f"batch must be >= 2 (BatchNorm), got {self.batch}")
        if not self.lr > 0:
            problems.append("the learning rate must be positive")
        if not 0 <= self.margin <= 2:
            problems.append(f"margin must be in [0, 2], got {self.margin}")
        if self.max_samples is not None and self.max_samples < 2:
            problems.append("max samples must be >= 2")
        import timm

        if self.encoder not in timm.list_models():
            from specdepth.nets.material import MATERIAL_ENCODERS

            problems.append(f"unknown timm encoder {self.encoder!r}; e.g. {', '.join(MATERIAL_ENCODERS)}")
        elif self.pretrained and self.init:
            problems.append(INIT_AND_PRETRAINED)
        elif self.pretrained:
            from specdepth.nets.pretrained import require_pretrained

            try:
                require_pretrained(self.encoder)
            except InputError as err:
                problems.append(str(err))
        if problems:
            raise InputError("; ".join(problems))

    def default_name(self) -> str:
        return f"material-{self.encoder}-{self.inputs}ch-{self.outputs}out"


def _versions() -> dict:
    import timm

    from specdepth import __version__

    return {"specdepth": __version__, "torch": torch.__version__, "timm": timm.__version__}


def resolve_config(config: MaterialTrainConfig, resume: bool) -> MaterialTrainConfig:
    saved = resumed_config(config, resume, MaterialTrainConfig, RESUMABLE)
    if saved is not None:
        return saved
    config.check()
    if config.init:
        from specdepth.nets.init_weights import read_init

        config.init, card = read_init(config.init["file"])
        config.mean, config.std = list(card["input"]["mean"]), list(card["input"]["std"])
    folders = find_material_samples(config.data, config.max_samples)
    config.train_samples = len(folders)
    config.val_samples = len(find_material_samples(config.val)) if config.val else None
    if config.mean is None or config.std is None:
        config.mean, config.std = material_mean_std(folders, config.inputs, config.size)
    config.versions = _versions()
    return config


def predict_dataset(model, loader: DataLoader, bf16: bool = False) -> tuple[np.ndarray, np.ndarray]:
    """(predictions (N, O), targets (N, O)) of ``model`` over ``loader``."""
    model.eval()
    preds, truths = [], []
    with torch.inference_mode(), torch.autocast("cpu", dtype=torch.bfloat16, enabled=bf16):
        for batch in loader:
            x = batch["image"]
            if bf16:
                x = x.contiguous(memory_format=torch.channels_last)
            preds.append(model(x).float().numpy())
            truths.append(batch["target"].numpy())
    return np.concatenate(preds), np.concatenate(truths)


def _card(config: MaterialTrainConfig, epoch: int, metrics: dict, seconds: float) -> dict:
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
                     "epochs": config.epochs, "epoch_selected": epoch, "seconds": round(seconds, 1), "device": "cpu"},
        "settings": config.to_dict(),
        "init": config.init,
        "metrics": {"epoch": epoch, **metrics},
        "created": utc_now(),
        "versions": config.versions,
    }


def initial_model(config: MaterialTrainConfig, resume: bool = False):
    """The material network of the resolved ``config`` before its first step (seeded random,
    ImageNet or ``init`` weights; random on ``resume``). InputError for --init weights of another network."""
    model = build_material_model(config.encoder, config.inputs, config.outputs, seed=config.seed,
                                 pretrained=config.pretrained and not resume)
    if config.init and not resume:
        from specdepth.nets.init_weights import load_init

        load_init(model, config.init)
    return model


def train_material(config: MaterialTrainConfig, resume: bool = False) -> dict:
    """Run (or continue) a material training; returns {"best_epoch", "best_loss", "weights",
    "run_dir", "last"}. See the module docstring for RUN_DIR."""
    threads = torch.get_num_threads()
    try:
        return _train(config, resume)
    finally:
        torch.set_num_threads(threads)


def _train(config: MaterialTrainConfig, resume: bool) -> dict:
    from specdepth.nets.models import save_weights

    config = resolve_config(config, resume)
    run_dir = Path(config.output)
    if config.threads:
        torch.set_num_threads(config.threads)
    names = MATERIAL_OUTPUTS[config.outputs]
    model = initial_model(config, resume)
    run_dir.mkdir(parents=True, exist_ok=True)
    if not resume:
        config.save(run_dir / CONFIG_FILE)
    if config.bf16:
        model = model.to(memory_format=torch.channels_last)
    optimizer = torch.optim.Adam(model.parameters(), lr=config.lr)
    scheduler = torch.optim.lr_scheduler.ReduceLROnPlateau(optimizer, mode="min", factor=config.lr_factor,
                                                           patience=config.lr_patience)
    start, best, best_epoch, before = 0, math.inf, 0, 0.0
    if resume:
        info = load_checkpoint(run_dir, model, optimizer, scheduler)
        start, best, best_epoch = int(info["epoch"]), float(info["best"]), int(info["best_epoch"])
        before = float(info.get("seconds", 0.0))
    common = dict(channels=config.inputs, outputs=names, mean=config.mean, std=config.std, size=config.size)
    train_set = MaterialDataset(find_material_samples(config.data, config.max_samples), train=config.augment,
                                seed=config.seed, **common)
    if len(train_set) < 2:
        raise InputError(f"{config.data}: fewer than 2 samples show their object; nothing to train on")
    val_loader = None
    if config.val:
        val_loader = DataLoader(MaterialDataset(find_material_samples(config.val), **common), batch_size=config.batch)
    log = _Log(run_dir / LOG_FILE, start, LOG_COLUMNS)
    progress, console = _progress(config.progress)
    t_run = time.perf_counter()
    last: dict = {}
    with progress:
        for epoch in range(start + 1, config.epochs + 1):
            train_set.set_epoch(epoch)
            order = torch.randperm(len(train_set), generator=torch.Generator().manual_seed(seed_for(config.seed, epoch)))
            # drop a last batch of one (BatchNorm cannot train on it)
            loader = DataLoader(train_set, batch_size=config.batch, sampler=order.tolist(),
                                drop_last=len(train_set) % config.batch == 1)
            torch.manual_seed(seed_for(config.seed, epoch, 0))
            model.train()
            lr = optimizer.param_groups[0]["lr"]
            task_id = progress.add_task(f"epoch {epoch}/{config.epochs}", total=len(loader), loss="-")
            total, seen, step_s = 0.0, 0, 0.0
            t_epoch = time.perf_counter()
            for batch in loader:
                t0 = time.perf_counter()
                x = batch["image"]
                if config.bf16:
                    x = x.contiguous(memory_format=torch.channels_last)
                with torch.autocast("cpu", dtype=torch.bfloat16, enabled=config.bf16):
                    pred = model(x)
                loss = material_loss(pred, batch["target"])
                optimizer.zero_grad(set_to_none=True)
                loss.backward()
                optimizer.step()
                n = x.shape[0]
                total += float(loss.detach()) * n
                seen += n
                step_s += time.perf_counter() - t0
                progress.update(task_id, advance=1, loss=f"{total / seen:.4f}")
            progress.remove_task(task_id)
            train_loss = total / max(seen, 1)
            val = None
            if val_loader is not None:
                pred, truth = predict_dataset(model, val_loader, config.bf16)
                val = material_metrics(pred, truth, names)
            monitored = val["mse"] if val else train_loss
            scheduler.step(monitored)
            improved = monitored < best
            if improved:
                best, best_epoch = monitored, epoch
            seconds = before + time.perf_counter() - t_run
            last = {"epoch": epoch, "lr": lr, "train_loss": train_loss, "val_mse": val["mse"] if val else None,
                    **({f"val_mae_{k}": v for k, v in val["mae"].items()} if val else {}),
                    "best": int(improved), "epoch_seconds": time.perf_counter() - t_epoch,
                    "step_seconds": step_s / max(len(loader), 1), "samples": seen}
            if improved:
                metrics = {"loss": monitored, **({"val_mse": val["mse"], "val_mae": val["mae"]} if val else {})}
                save_weights(model, run_dir / f"{config.weights_name}.safetensors", _card(config, epoch, metrics, seconds))
            save_checkpoint(run_dir, model, optimizer, scheduler,
                            {"epoch": epoch, "stage": 1, "best": best, "best_epoch": best_epoch, "seconds": seconds})
            log.add(last)
            extra = f", val MSE {val['mse']:.4f}" if val else ""
            console.print(f"epoch {epoch}/{config.epochs}: train loss {train_loss:.4f}{extra}, lr {lr:.2g}, "
                          f"{last['step_seconds']:.3f} s/step{' [green]best[/green]' if improved else ''}", soft_wrap=True)
    return {"epochs": config.epochs, "best_epoch": best_epoch, "best_loss": best, "run_dir": str(run_dir),
            "weights": str(run_dir / f"{config.weights_name}.safetensors"), "last": last}


def evaluate_material(predictor, folders, bf16: bool = False, batch: int = 16) -> dict:
    """:func:`~specdepth.metrics.material.material_metrics` of a :class:`MaterialPredictor` over
    the sample folders (samples whose object is not visible are skipped and counted)."""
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
