"""The one training loop, for every task (:mod:`specdepth.nets.tasks`; thesis III.3, IV.3): Adam,
ReduceLROnPlateau on the validation loss (else the training loss; ``lr_factor`` after
``lr_patience`` epochs without improvement), the training set reshuffled every epoch, optionally a
second stage on a second dataset at a lower learning rate (map networks). The task says what the
best epoch minimises (:meth:`~specdepth.nets.task.Task.selection_value`).

``RUN_DIR`` after a run::

    config.json                 the resolved config (mean/std used, sample counts, versions)
    log.csv                     per epoch: losses, lr, validation metrics, timings, samples (the task's columns)
    checkpoint.safetensors/.json  last epoch: model, optimiser, scheduler, epoch (no pickle)
    <name>.safetensors/.json    the best epoch's weights (float16) and model card

Determinism: initial weights from ``seed`` (or ``init``); epoch e's order from torch.randperm
seeded by (seed, e); augmentation from (seed, e, index); torch's global RNG (dropout) reseeded by
(seed, e, rank) each epoch: a resumed run repeats the uninterrupted one. Under ``torchrun`` each
process trains on its DistributedSampler share (``batch`` per process); rank 0 validates and writes.
"""

from __future__ import annotations

import math
import time
from pathlib import Path

import torch
from torch.utils.data import DataLoader

from specdepth.nets import distributed
from specdepth.nets.checkpoint import load_checkpoint, save_checkpoint
from specdepth.nets.runs import CONFIG_FILE, LOG_FILE, RunLog, progress_bar, resumed_config, seed_for
from specdepth.nets.task import Task, batches
from specdepth.nets.tasks import get_task


def resolve_config(config, resume: bool):
    """The config this run uses: on resume RUN_DIR/config.json with the ``RESUMABLE`` options
    of ``config``; else ``config`` checked, with what its task computes filled in (sample counts,
    normalisation, versions). Raises InputError for a bad option, path or run folder."""
    saved = resumed_config(config, resume)
    if saved is not None:
        return saved
    config.check()
    return get_task(config.task).resolve(config)


def initial_model(config, resume: bool = False):
    """The network of the resolved ``config`` before its first step: seeded random weights, the
    encoder's ImageNet ones (``pretrained``) or those of ``init``; on ``resume`` random (the
    checkpoint's weights are loaded next). InputError for --init weights of another network."""
    return get_task(config.task).initial_model(config, resume)


def train(config, resume: bool = False) -> dict:
    """Run (or, with ``resume``, continue) the training described by ``config`` (a
    :class:`~specdepth.nets.config.TrainConfig` or :class:`~specdepth.nets.config.MaterialTrainConfig`);
    see the module docstring for what RUN_DIR holds. Returns {"epochs", "best_epoch",
    "best_loss", "weights", "run_dir", "last": last epoch's log row}."""
    world = distributed.setup(config.device)
    threads = torch.get_num_threads()
    try:
        return _train(config, resume, world)
    finally:
        torch.set_num_threads(threads)
        distributed.teardown(world)


def _train(config, resume: bool, world: distributed.World) -> dict:
    config = resolve_config(config, resume)
    task = get_task(config.task)
    run_dir = Path(config.output)
    device = world.device
    if config.threads and device.type == "cpu":
        torch.set_num_threads(config.threads)
    model = task.initial_model(config, resume).to(device)
    if world.main:  # after the checks of the network: a refused --init leaves no run folder
        run_dir.mkdir(parents=True, exist_ok=True)
        if not resume:
            config.save(run_dir / CONFIG_FILE)
    if config.channels_last:
        model = model.to(memory_format=torch.channels_last)
    optimizer = torch.optim.Adam(model.parameters(), lr=config.lr)
    scheduler = _scheduler(optimizer, config)
    start, best, best_epoch, stage_done, elapsed_before = 0, math.inf, 0, 1, 0.0
    if resume:
        info = load_checkpoint(run_dir, model, optimizer, scheduler)
        start, best, best_epoch = int(info["epoch"]), float(info["best"]), int(info["best_epoch"])
        stage_done, elapsed_before = int(info.get("stage", 1)), float(info.get("seconds", 0.0))
    net = model
    if world.distributed:
        net = torch.nn.parallel.DistributedDataParallel(model, device_ids=[device.index] if device.type == "cuda" else None)
    train_sets = task.train_sets(config)
    val_loader = task.val_loader(config, device) if config.val and world.main else None
    log = RunLog(run_dir / LOG_FILE, start, task.log_columns) if world.main else None
    progress, console = progress_bar(config.progress and world.main)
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
            loader = _train_loader(task, dataset, config, world, epoch)
            torch.manual_seed(seed_for(config.seed, epoch, world.rank))
            net.train()
            lr = optimizer.param_groups[0]["lr"]
            task_id = progress.add_task(f"epoch {epoch}/{config.total_epochs}" + (" (stage 2)" if stage == 2 else ""),
                                        total=len(loader), loss="-")
            total, parts, seen, step_s, data_s = 0.0, {}, 0, 0.0, 0.0
            t_epoch = t_data = time.perf_counter()
            for batch in batches(loader, device, config.channels_last):
                t0 = time.perf_counter()
                data_s += t0 - t_data
                with torch.autocast(device.type, dtype=torch.bfloat16, enabled=config.bf16):
                    out = net(batch["image"])
                loss, loss_parts = task.loss(out, batch, config)
                optimizer.zero_grad(set_to_none=True)
                loss.backward()
                optimizer.step()
                n = batch["image"].shape[0]
                total += float(loss.detach()) * n
                for k, v in loss_parts.items():
                    parts[k] = parts.get(k, 0.0) + v * n
                seen += n
                t_data = time.perf_counter()
                step_s += t_data - t0
                progress.update(task_id, advance=1, loss=f"{total / seen:.4f}")
            progress.remove_task(task_id)
            steps = max(len(loader), 1)
            train_loss = distributed.mean_over_ranks(total / max(seen, 1), world)
            val_loss, val_row, val_metrics = math.nan, {}, {}
            if val_loader is not None:
                val_loss, val_row, val_metrics = task.validate(model, val_loader, config, device)
            val_loss = distributed.broadcast_floats([val_loss], world)[0] if config.val else val_loss
            loss_monitored = val_loss if config.val else train_loss
            scheduler.step(loss_monitored)
            monitored = task.selection_value(config, loss_monitored, val_row, world)
            improved = monitored < best
            if improved:
                best, best_epoch = monitored, epoch
            seconds = elapsed_before + time.perf_counter() - t_run
            last = {"epoch": epoch, "stage": stage, "lr": lr, "train_loss": train_loss,
                    **{k: v / max(seen, 1) for k, v in parts.items()}, **val_row,
                    "best": int(improved), "epoch_seconds": time.perf_counter() - t_epoch,
                    "step_seconds": step_s / steps, "data_seconds": data_s / steps, "samples": seen * world.size}
            if world.main:
                _epoch_end(task, config, model, optimizer, scheduler, run_dir, log, console, last, {
                    "epoch": epoch, "stage": stage, "best": best, "best_epoch": best_epoch, "seconds": seconds},
                    {"loss": loss_monitored, **val_metrics} if improved else None, device)
            distributed.barrier(world)
    return {"epochs": config.total_epochs, "best_epoch": best_epoch, "best_loss": best, "run_dir": str(run_dir),
            "weights": str(run_dir / f"{config.weights_name}.safetensors"), "last": last}


def _epoch_end(task: Task, config, model, optimizer, scheduler, run_dir: Path, log: RunLog, console, row: dict,
               info: dict, best_metrics: dict | None, device: torch.device) -> None:
    """Rank 0 after an epoch: the best weights (``best_metrics`` not None: this epoch is the best
    so far), the checkpoint, the log row and the console line."""
    if best_metrics is not None:
        from specdepth.nets.models import save_weights

        save_weights(model, run_dir / f"{config.weights_name}.safetensors",
                     task.card(config, info["epoch"], best_metrics, info["seconds"], device))
    save_checkpoint(run_dir, model, optimizer, scheduler, info)
    log.add(row)
    if config.progress:
        summary = ", ".join(f"{k} {v:.4g}" for k, v in row.items()
                            if k in task.summary_keys and isinstance(v, float) and not math.isnan(v))
        console.print(f"epoch {info['epoch']}/{config.total_epochs}: {summary}, lr {row['lr']:.2g}, "
                      f"{row['step_seconds']:.3f} s/step{' [green]best[/green]' if best_metrics is not None else ''}",
                      soft_wrap=True)


def _scheduler(optimizer, config):
    return torch.optim.lr_scheduler.ReduceLROnPlateau(optimizer, mode="min", factor=config.lr_factor,
                                                      patience=config.lr_patience)


def _train_loader(task: Task, dataset, config, world: distributed.World, epoch: int) -> DataLoader:
    drop_last = task.drop_last(config, len(dataset), world)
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
