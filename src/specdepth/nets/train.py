"""The training loop (thesis III.3): Adam (lr 1e-4), ReduceLROnPlateau (x0.1 after 2 epochs
without improvement of the validation loss, else the training loss), the training set reshuffled
every epoch, optionally a second stage on a second dataset at a lower learning rate. The best
epoch has the lowest validation loss (else training loss), or with ``select`` "object_normal_mean"
(chosen by "auto" when ``object_share`` > 0 and there is --val) the lowest validation mean angle
over object pixels.

``RUN_DIR`` after a run::

    config.json                 the resolved TrainConfig (mean/std used, sample counts, versions)
    log.csv                     per epoch: losses, lr, validation metrics, step/data seconds, samples
    checkpoint.safetensors/.json  last epoch: model, optimiser, scheduler, epoch (no pickle)
    <name>.safetensors/.json    the best epoch's weights (float16) and model card

Determinism: initial weights from ``seed``; epoch e's order from torch.randperm seeded by
(seed, e); augmentation from (seed, e, index); torch's global RNG (dropout) reseeded by (seed, e,
rank) each epoch: a resumed run repeats the uninterrupted one. Under ``torchrun`` each process
trains on its DistributedSampler share (``batch`` per process); rank 0 validates and writes.
"""

from __future__ import annotations

import csv
import io
import math
import time
from pathlib import Path

import numpy as np
import torch
from torch.utils.data import DataLoader

from specdepth.errors import InputError
from specdepth.nets import distributed
from specdepth.nets.checkpoint import exists as checkpoint_exists
from specdepth.nets.checkpoint import load_checkpoint, save_checkpoint
from specdepth.nets.config import IMAGENET_MEAN, IMAGENET_STD, TrainConfig
from specdepth.nets.data import SampleDataset, dataset_mean_std
from specdepth.nets.evaluate import FLAT_KEYS, MapMetrics
from specdepth.nets.losses import task_loss
from specdepth.nets.models import build_model
from specdepth.nets.samples import dataset_summary, find_samples

CONFIG_FILE, LOG_FILE = "config.json", "log.csv"
LOG_COLUMNS = ("epoch", "stage", "lr", "train_loss", "train_normal_loss", "train_boundary_loss",
               "train_reliability_loss", "train_transparent_loss", "val_loss") + tuple(
    f"val_{k}" for k in FLAT_KEYS + ("object_normal_mean",)) + ("best", "epoch_seconds", "step_seconds", "data_seconds",
                                                               "samples")
# Options that may differ when a run is resumed; everything else comes from RUN_DIR/config.json.
RESUMABLE = ("epochs", "stage2_epochs", "workers", "progress", "threads", "device")


def seed_for(*parts: int) -> int:
    return int(np.random.SeedSequence([int(p) for p in parts]).generate_state(1)[0])


def _versions() -> dict:
    import segmentation_models_pytorch as smp

    from specdepth import __version__

    return {"specdepth": __version__, "torch": torch.__version__, "segmentation_models_pytorch": smp.__version__}


def resumed_config(config, resume: bool, config_class, resumable: tuple[str, ...]):
    """The run folder's rules, shared by every trainer: on ``resume`` the saved
    RUN_DIR/config.json with the ``resumable`` options of ``config`` (checked); else None, after
    making sure the folder holds no run yet. InputError for a missing -o, a file in its place,
    nothing to resume or a run already there."""
    run_dir = Path(config.output)
    if not config.output:
        raise InputError("no run folder given (-o RUN_DIR)")
    if run_dir.exists() and not run_dir.is_dir():
        raise InputError(f"{run_dir}: the run folder is a file; pass a folder with -o")
    if resume and getattr(config, "init", None):
        raise InputError(f"{run_dir}: --init starts a new run, --resume continues this one (from its checkpoint); "
                         "drop --init")
    if resume:
        if not checkpoint_exists(run_dir) or not (run_dir / CONFIG_FILE).is_file():
            raise InputError(f"{run_dir}: no run to resume (config.json and checkpoint.json missing); drop --resume to start one")
        saved = config_class.load(run_dir / CONFIG_FILE)
        for key in resumable:
            setattr(saved, key, getattr(config, key))
        saved.output = config.output
        saved.check()
        return saved
    if checkpoint_exists(run_dir):
        raise InputError(f"{run_dir}: holds a run already (checkpoint.json); pass --resume to continue it or choose another -o")
    return None


def resolve_config(config: TrainConfig, resume: bool) -> TrainConfig:
    """The config this run uses: on resume RUN_DIR/config.json with the :data:`RESUMABLE`
    options of ``config``; else ``config`` checked, with its normalisation and sample counts
    filled in. Raises InputError for a bad option, path or run folder."""
    saved = resumed_config(config, resume, TrainConfig, RESUMABLE)
    if saved is not None:
        return saved
    config.check()
    if config.stage2_epochs and not config.stage2_data:
        raise InputError("--stage2-epochs needs --stage2-data DIR")
    found = dict(inputs=config.input_layout, labels=config.labels())
    train_folders = find_samples(config.data, config.task, config.max_samples, **found)
    if config.object_crop_p > 0:  # object crops read the instance mask
        from specdepth.nets.samples import missing_extras

        problem = next((p for p in (missing_extras(f, ("mask",)) for f in train_folders) if p), None)
        if problem:
            raise InputError(f"{problem} (--object-crop-p crops around the objects of mask.png)")
    config.train_samples = len(train_folders)
    config.val_samples = len(find_samples(config.val, config.task, **found)) if config.val else None
    config.stage2_samples = len(find_samples(config.stage2_data, config.task, **found)) if config.stage2_data else None
    config.select = config.selection()
    if config.init:  # the network goes on with the input normalisation it learned on
        from specdepth.nets.init_weights import read_init

        config.init, card = read_init(config.init["file"])
        config.normalization = card["input"].get("normalization", "dataset")
        config.mean, config.std = list(card["input"]["mean"]), list(card["input"]["std"])
    if config.normalization == "imagenet":
        config.mean, config.std = list(IMAGENET_MEAN), list(IMAGENET_STD)
    elif config.mean is None or config.std is None:
        config.mean, config.std = dataset_mean_std(train_folders, config.resolution, config.stats_images)
    config.versions = _versions()
    return config


class _Log:
    """log.csv, rewritten whole (atomically) each epoch; rows after the resumed epoch dropped.
    ``columns``: the CSV columns (default the map networks' :data:`LOG_COLUMNS`)."""

    def __init__(self, path: Path, keep_until: int, columns: tuple[str, ...] = LOG_COLUMNS) -> None:
        self.path = path
        self.columns = tuple(columns)
        self.rows: list[dict] = []
        if path.is_file() and keep_until > 0:
            with open(path, newline="") as f:
                self.rows = [r for r in csv.DictReader(f) if r.get("epoch", "").isdigit() and int(r["epoch"]) <= keep_until]

    def add(self, row: dict) -> None:
        from specdepth.io.atomic import atomic_write

        self.rows.append({k: _fmt(row.get(k)) for k in self.columns})
        buf = io.StringIO()
        writer = csv.DictWriter(buf, fieldnames=self.columns, lineterminator="\n")
        writer.writeheader()
        writer.writerows(self.rows)
        with atomic_write(self.path) as tmp:
            tmp.write_text(buf.getvalue())


def _fmt(value) -> str:
    if value is None:
        return ""
    if isinstance(value, float):
        return "" if math.isnan(value) else f"{value:.6g}"
    return str(value)


def _progress(enabled: bool):
    from rich.console import Console
    from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn, TimeRemainingColumn

    console = Console(stderr=True, highlight=False)
    progress = Progress(TextColumn("{task.description}"), BarColumn(), MofNCompleteColumn(),
                        TextColumn("loss {task.fields[loss]}"), TimeElapsedColumn(), TextColumn("eta"),
                        TimeRemainingColumn(), console=console, disable=not enabled)
    return progress, console


def _batches(loader, device: torch.device, channels_last: bool):
    for batch in loader:
        out = {k: (v.to(device, non_blocking=True) if isinstance(v, torch.Tensor) else v) for k, v in batch.items()}
        if channels_last:
            out["image"] = out["image"].contiguous(memory_format=torch.channels_last)
        yield out


def _loss(out: dict, batch: dict, config: TrainConfig):
    return task_loss(out, batch, config.normal_loss, config.boundary_weight, config.boundary_loss_weight,
                     config.object_share if config.task != "boundaries" else 0.0,
                     {"reliability": config.reliability_loss_weight, "transparent": config.transparent_loss_weight})


def validate(model, loader, config: TrainConfig, device: torch.device) -> tuple[float, dict[str, float]]:
    """(mean validation loss, :meth:`MapMetrics.flat` metrics of ``model`` over ``loader``, and
    ``object_normal_mean``, the pooled mean angle over object pixels, where the items carry
    the object mask)."""
    model.eval()
    metrics = MapMetrics()
    total, count = 0.0, 0
    with torch.no_grad(), torch.autocast(device.type, dtype=torch.bfloat16, enabled=config.bf16):
        for batch in _batches(loader, device, config.channels_last):
            out = model(batch["image"])
            loss, _ = _loss(out, batch, config)
            n = batch["image"].shape[0]
            total += float(loss) * n
            count += n
            if "normals" in out:
                pred = out["normals"].float().permute(0, 2, 3, 1).cpu().numpy()
                truth = batch["normals"].permute(0, 2, 3, 1).cpu().numpy()
                objects = batch["object"].cpu().numpy() if "object" in batch else None
                for i in range(n):
                    metrics.add_normals(pred[i], truth[i], regions=None if objects is None else {"objects": objects[i]})
            if "boundary" in out:
                prob = torch.sigmoid(out["boundary"].float())[:, 0].cpu().numpy()
                truth = batch["boundary"][:, 0].cpu().numpy()
                for i in range(n):
                    metrics.add_boundary(prob[i], truth[i])
    flat = metrics.flat()
    regions = metrics.result().get("normal_regions", {})
    if "objects" in regions:
        flat["object_normal_mean"] = regions["objects"]["pooled"]["mean"]
    return total / max(count, 1), flat


def _card(config: TrainConfig, epoch: int, metrics: dict, seconds: float, device: torch.device) -> dict:
    from specdepth.nets.card import utc_now

    stage2 = None
    if config.stage2_data:
        stage2 = {"path": config.stage2_data, "samples": config.stage2_samples, "epochs": config.stage2_epochs,
                  "lr": config.stage2_lr}
    from specdepth.nets.samples import DEPTH_SCALE_M

    layout = {"layout": config.input_layout}
    if config.input_layout == "rgbd":
        layout["depth"] = (f"channels 4, 5: raw depth in metres / {DEPTH_SCALE_M:g} (0 where missing) and its validity "
                           "(1 where raw > 0), no mean/std")
    return {
        "input": {"color": "RGB uint8 / 255, then (x - mean) / std per channel", "mean": config.mean, "std": config.std,
                  "normalization": config.normalization, "training_resolution": list(config.resolution), **layout},
        "training": {"data": dataset_summary(config.data, config.train_samples or 0),
                     "val": {"path": config.val, "samples": config.val_samples} if config.val else None,
                     "stage2": stage2, "epochs": config.total_epochs, "epoch_selected": epoch,
                     "seconds": round(seconds, 1), "device": str(device)},
        "settings": config.to_dict(),
        "init": config.init,
        "metrics": {"epoch": epoch, "selected_by": config.selection(), **metrics},
        "created": utc_now(),
        "versions": config.versions,
    }


def initial_model(config: TrainConfig, resume: bool = False):
    """The network of the resolved ``config`` before its first step: seeded random weights, the
    encoder's ImageNet ones (``pretrained``) or those of ``init``; on ``resume`` random (the
    checkpoint's weights are loaded next). InputError for --init weights of another network."""
    from specdepth.nets.samples import INPUT_CHANNELS

    channels = config.decoder_channels
    model = build_model(config.task, config.arch, config.encoder, config.joint_decoder,
                        tuple(channels) if isinstance(channels, list) else channels, seed=config.seed,
                        pretrained=config.pretrained and not resume, heads=tuple(config.heads or ()),
                        in_channels=INPUT_CHANNELS[config.input_layout])
    if config.init and not resume:
        from specdepth.nets.init_weights import load_init

        load_init(model, config.init)
    return model


def train(config: TrainConfig, resume: bool = False) -> dict:
    """Run (or, with ``resume``, continue) the training described by ``config``; see the module
    docstring for what RUN_DIR holds. Returns {"epochs", "best_epoch", "best_loss", "weights",
    "run_dir", "last": last epoch's log row}."""
    world = distributed.setup(config.device)
    threads = torch.get_num_threads()
    try:
        return _train(config, resume, world)
    finally:
        torch.set_num_threads(threads)
        distributed.teardown(world)


def _train(config: TrainConfig, resume: bool, world: distributed.World) -> dict:
    config = resolve_config(config, resume)
    run_dir = Path(config.output)
    device = world.device
    if config.threads and device.type == "cpu":
        torch.set_num_threads(config.threads)

    model = initial_model(config, resume).to(device)
    if world.main:  # after the checks of the network: a refused --init leaves no run folder
        run_dir.mkdir(parents=True, exist_ok=True)
        if not resume:
            config.save(run_dir / CONFIG_FILE)
    if config.channels_last:
        model = model.to(memory_format=torch.channels_last)
    optimizer = torch.optim.Adam(model.parameters(), lr=config.lr)
    scheduler = _scheduler(optimizer, config)
    start, best, best_epoch, stage_done = 0, math.inf, 0, 1
    if resume:
        info = load_checkpoint(run_dir, model, optimizer, scheduler)
        start, best, best_epoch, stage_done = int(info["epoch"]), float(info["best"]), int(info["best_epoch"]), int(info["stage"])
    elapsed_before = float(info.get("seconds", 0.0)) if resume else 0.0
    net = model
    if world.distributed:
        net = torch.nn.parallel.DistributedDataParallel(model, device_ids=[device.index] if device.type == "cuda" else None)

    found = dict(inputs=config.input_layout, labels=config.labels())
    common = dict(task=config.task, size=config.resolution, mean=config.mean, std=config.std, **found)
    crops = dict(object_crop_p=config.object_crop_p, object_crop_scale=tuple(config.object_crop_scale))
    train_sets = {1: SampleDataset(find_samples(config.data, config.task, config.max_samples, **found),
                                   augment=config.augment, jitter=config.jitter_on(), seed=config.seed, **common, **crops)}
    if config.stage2_data:
        train_sets[2] = SampleDataset(find_samples(config.stage2_data, config.task, **found), augment=config.augment,
                                      jitter=config.jitter_on(), seed=seed_for(config.seed, 2), **common, **crops)
    val_loader = None
    if config.val and world.main:
        val_folders = find_samples(config.val, config.task, **found)
        val_common = common
        if config.task != "boundaries" and "object" not in found["labels"] and _all_have_masks(val_folders):
            val_common = common | {"labels": tuple(found["labels"]) + ("object",)}  # the object-pixel metric
        val_set = SampleDataset(val_folders, **val_common)
        val_loader = DataLoader(val_set, batch_size=config.batch, num_workers=config.workers,
                                pin_memory=device.type == "cuda")
    log = _Log(run_dir / LOG_FILE, start) if world.main else None
    progress, console = _progress(config.progress and world.main)
    t_run = time.perf_counter()
    last: dict = {}
    with progress:
        for epoch in range(start + 1, config.total_epochs + 1):
            stage = 1 if epoch <= config.epochs else 2
            if stage == 2 and stage_done < 2:  # entering the second stage: its lr, a fresh plateau schedule
                for group in optimizer.param_groups:
                    group["lr"] = config.stage2_lr
                scheduler = _scheduler(optimizer, config)
                stage_done = 2
            dataset = train_sets[stage]
            dataset.set_epoch(epoch)
            loader = _train_loader(dataset, config, world, epoch)
            torch.manual_seed(seed_for(config.seed, epoch, world.rank))
            net.train()
            lr = optimizer.param_groups[0]["lr"]
            task_id = progress.add_task(f"epoch {epoch}/{config.total_epochs}" + (" (stage 2)" if stage == 2 else ""),
                                        total=len(loader), loss="-")
            sums = {"loss": 0.0, "normals": 0.0, "boundary": 0.0, "reliability": 0.0, "transparent": 0.0}
            seen, step_s, data_s = 0, 0.0, 0.0
            t_epoch = t_data = time.perf_counter()
            for batch in _batches(loader, device, config.channels_last):
                t0 = time.perf_counter()
                data_s += t0 - t_data
                with torch.autocast(device.type, dtype=torch.bfloat16, enabled=config.bf16):
                    out = net(batch["image"])
                loss, parts = _loss(out, batch, config)
                optimizer.zero_grad(set_to_none=True)
                loss.backward()
                optimizer.step()
                n = batch["image"].shape[0]
                sums["loss"] += float(loss.detach()) * n
                for k, v in parts.items():
                    sums[k] += v * n
                seen += n
                t_data = time.perf_counter()
                step_s += t_data - t0
                progress.update(task_id, advance=1, loss=f"{sums['loss'] / seen:.4f}")
            progress.remove_task(task_id)
            steps = max(len(loader), 1)
            train_loss = distributed.mean_over_ranks(sums["loss"] / max(seen, 1), world)
            val_loss, val_metrics = math.nan, {}
            if val_loader is not None:
                val_loss, val_metrics = validate(model, val_loader, config, device)
            val_loss = distributed.broadcast_floats([val_loss], world)[0] if config.val else val_loss
            loss_monitored = val_loss if config.val else train_loss
            scheduler.step(loss_monitored)
            monitored = loss_monitored  # the selection metric (config.select)
            if config.selection() == "object_normal_mean":
                obj = val_metrics.get("object_normal_mean", math.nan) if val_loader is not None else math.nan
                monitored = distributed.broadcast_floats([obj], world)[0]
                monitored = 180.0 if math.isnan(monitored) else monitored  # no object pixel: the worst angle
            improved = monitored < best
            if improved:
                best, best_epoch = monitored, epoch
            seconds = elapsed_before + time.perf_counter() - t_run
            last = {"epoch": epoch, "stage": stage, "lr": lr, "train_loss": train_loss,
                    "train_normal_loss": sums["normals"] / max(seen, 1) if "normals" in model.outputs else None,
                    "train_boundary_loss": sums["boundary"] / max(seen, 1) if "boundary" in model.outputs else None,
                    **{f"train_{k}_loss": sums[k] / max(seen, 1) for k in ("reliability", "transparent") if k in model.outputs},
                    "val_loss": val_loss if config.val else None, **{f"val_{k}": v for k, v in val_metrics.items()},
                    "best": int(improved), "epoch_seconds": time.perf_counter() - t_epoch,
                    "step_seconds": step_s / steps, "data_seconds": data_s / steps, "samples": seen * world.size}
            if world.main:
                if improved:
                    from specdepth.nets.models import save_weights

                    metrics = {"loss": loss_monitored, **val_metrics}
                    save_weights(model, run_dir / f"{config.weights_name}.safetensors",
                                 _card(config, epoch, metrics, seconds, device))
                save_checkpoint(run_dir, model, optimizer, scheduler,
                                {"epoch": epoch, "stage": stage, "best": best, "best_epoch": best_epoch, "seconds": seconds})
                log.add(last)
                summary = ", ".join(f"{k} {v:.4g}" for k, v in last.items()
                                    if k in ("train_loss", "val_loss", "val_normal_mean", "val_object_normal_mean",
                                             "val_boundary_ods_f")
                                    and isinstance(v, float) and not math.isnan(v))
                if config.progress:
                    console.print(f"epoch {epoch}/{config.total_epochs}: {summary}, lr {lr:.2g}, "
                                  f"{last['step_seconds']:.3f} s/step{' [green]best[/green]' if improved else ''}", soft_wrap=True)
            distributed.barrier(world)
    return {"epochs": config.total_epochs, "best_epoch": best_epoch, "best_loss": best, "run_dir": str(run_dir),
            "weights": str(run_dir / f"{config.weights_name}.safetensors"), "last": last}


def _all_have_masks(folders) -> bool:
    from specdepth.scene.sample import FILES

    return bool(folders) and all((Path(f) / FILES["mask"]).is_file() for f in folders)


def _scheduler(optimizer, config: TrainConfig):
    return torch.optim.lr_scheduler.ReduceLROnPlateau(optimizer, mode="min", factor=config.lr_factor,
                                                      patience=config.lr_patience)


def _train_loader(dataset: SampleDataset, config: TrainConfig, world: distributed.World, epoch: int) -> DataLoader:
    drop_last = config.arch == "deeplabv3" and len(dataset) // world.size >= config.batch
    if world.distributed:
        from torch.utils.data.distributed import DistributedSampler

        sampler = DistributedSampler(dataset, num_replicas=world.size, rank=world.rank, shuffle=True, seed=config.seed,
                                     drop_last=drop_last)
        sampler.set_epoch(epoch)
    else:
        generator = torch.Generator().manual_seed(seed_for(config.seed, epoch))
        sampler = torch.randperm(len(dataset), generator=generator).tolist()
    return DataLoader(dataset, batch_size=config.batch, sampler=sampler, num_workers=config.workers, drop_last=drop_last,
                      pin_memory=world.device.type == "cuda", persistent_workers=False)
