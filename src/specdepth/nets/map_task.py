"""The map networks' task (thesis III.3): normals, boundaries or joint, one :class:`MapTask` each.

Model: :func:`specdepth.nets.models.build_model` (U-Net or DeepLabV3, extra heads, RGB or
RGB-D). Data: :class:`specdepth.nets.data.SampleDataset` of sample folders, normalised with the
training set's mean / std (or ImageNet's, or the --init weights'); an optional second stage on a
second dataset. Loss: :func:`specdepth.nets.losses.task_loss`. Validation: the loss and
:class:`specdepth.nets.evaluate.MapMetrics`; the best epoch has the lowest validation loss (else
training loss) or, with ``select`` "object_normal_mean" (chosen by "auto" when
``object_share`` > 0 and there is --val), the lowest validation mean angle over object pixels.
ONNX: input ``color`` (N, 3, H, W) or ``rgbd`` (N, 5, H, W), one output per head.
"""

from __future__ import annotations

import math
from pathlib import Path

import torch
from torch.utils.data import DataLoader

from specdepth.errors import InputError
from specdepth.nets import distributed
from specdepth.nets.config import IMAGENET_MEAN, IMAGENET_STD, TrainConfig
from specdepth.nets.data import SampleDataset, dataset_mean_std
from specdepth.nets.evaluate import FLAT_KEYS, MapMetrics
from specdepth.nets.losses import task_loss
from specdepth.nets.models import InferenceNet, build_model
from specdepth.nets.runs import seed_for
from specdepth.nets.samples import dataset_summary, find_samples
from specdepth.nets.task import Task, batches, nan_to

LOG_COLUMNS = ("epoch", "stage", "lr", "train_loss", "train_normal_loss", "train_boundary_loss",
               "train_reliability_loss", "train_transparent_loss", "val_loss") + tuple(
    f"val_{k}" for k in FLAT_KEYS + ("object_normal_mean",)) + ("best", "epoch_seconds", "step_seconds", "data_seconds",
                                                               "samples")
#: the log columns of the loss parts of :func:`~specdepth.nets.losses.task_loss`
PART_COLUMNS = {"normals": "train_normal_loss", "boundary": "train_boundary_loss",
                "reliability": "train_reliability_loss", "transparent": "train_transparent_loss"}
INPUT_NAME = "color"
RGBD_INPUT_NAME = "rgbd"
CHECK_SIZE = (96, 128)  # (H, W) of the random ONNX check input, rounded up to the stride
TOLERANCE = 1e-3  # max |ONNX - PyTorch|: unit normals, probabilities


class MapTask(Task):
    """normals | boundaries | joint: see the module docstring."""

    config_class = TrainConfig
    log_columns = LOG_COLUMNS
    summary_keys = ("train_loss", "val_loss", "val_normal_mean", "val_object_normal_mean", "val_boundary_ods_f")

    def __init__(self, name: str) -> None:
        self.name = name

    def versions(self) -> dict:
        import segmentation_models_pytorch as smp

        from specdepth import __version__

        return {"specdepth": __version__, "torch": torch.__version__, "segmentation_models_pytorch": smp.__version__}

    def resolve(self, config: TrainConfig) -> TrainConfig:
        if config.stage2_epochs and not config.stage2_data:
            raise InputError("--stage2-epochs needs --stage2-data DIR")
        found = _found(config)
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
            config.normalization = self.init_input(config).get("normalization", "dataset")
        if config.normalization == "imagenet":
            config.mean, config.std = list(IMAGENET_MEAN), list(IMAGENET_STD)
        elif config.mean is None or config.std is None:
            config.mean, config.std = dataset_mean_std(train_folders, config.resolution, config.stats_images)
        config.versions = self.versions()
        return config

    def build(self, config: TrainConfig, resume: bool):
        from specdepth.nets.samples import INPUT_CHANNELS

        channels = config.decoder_channels
        return build_model(config.task, config.arch, config.encoder, config.joint_decoder,
                           tuple(channels) if isinstance(channels, list) else channels, seed=config.seed,
                           pretrained=config.pretrained and not resume, heads=tuple(config.heads or ()),
                           in_channels=INPUT_CHANNELS[config.input_layout])

    def train_sets(self, config: TrainConfig) -> dict:
        found = _found(config)
        common = _common(config) | dict(object_crop_p=config.object_crop_p,
                                        object_crop_scale=tuple(config.object_crop_scale),
                                        augment=config.augment, jitter=config.jitter_on())
        sets = {1: SampleDataset(find_samples(config.data, config.task, config.max_samples, **found), seed=config.seed,
                                 **common)}
        if config.stage2_data:
            sets[2] = SampleDataset(find_samples(config.stage2_data, config.task, **found),
                                    seed=seed_for(config.seed, 2), **common)
        return sets

    def val_loader(self, config: TrainConfig, device: torch.device) -> DataLoader:
        found = _found(config)
        folders = find_samples(config.val, config.task, **found)
        common = _common(config)
        if config.task != "boundaries" and "object" not in found["labels"] and _all_have_masks(folders):
            common = common | {"labels": tuple(found["labels"]) + ("object",)}  # the object-pixel metric
        return DataLoader(SampleDataset(folders, **common), batch_size=config.batch, num_workers=config.workers,
                          pin_memory=device.type == "cuda")

    def drop_last(self, config: TrainConfig, size: int, world: distributed.World) -> bool:
        return config.arch == "deeplabv3" and size // world.size >= config.batch

    def loss(self, out: dict, batch: dict, config: TrainConfig):
        loss, parts = task_loss(out, batch, config.normal_loss, config.boundary_weight, config.boundary_loss_weight,
                                config.object_share if config.task != "boundaries" else 0.0,
                                {"reliability": config.reliability_loss_weight,
                                 "transparent": config.transparent_loss_weight})
        return loss, {PART_COLUMNS[k]: v for k, v in parts.items()}

    def validate(self, model, loader, config: TrainConfig, device: torch.device):
        loss, flat = validate(model, loader, config, device)
        return loss, {"val_loss": loss, **{f"val_{k}": v for k, v in flat.items()}}, flat

    def selection_value(self, config: TrainConfig, loss: float, row: dict, world: distributed.World) -> float:
        if config.selection() != "object_normal_mean":
            return loss
        value = distributed.broadcast_floats([row.get("val_object_normal_mean", math.nan)], world)[0]
        return nan_to(value, 180.0)  # no object pixel: the worst angle

    def card(self, config: TrainConfig, epoch: int, metrics: dict, seconds: float, device: torch.device) -> dict:
        from specdepth.nets.card import utc_now
        from specdepth.nets.samples import DEPTH_SCALE_M

        stage2 = None
        if config.stage2_data:
            stage2 = {"path": config.stage2_data, "samples": config.stage2_samples, "epochs": config.stage2_epochs,
                      "lr": config.stage2_lr}
        layout = {"layout": config.input_layout}
        if config.input_layout == "rgbd":
            layout["depth"] = (f"channels 4, 5: raw depth in metres / {DEPTH_SCALE_M:g} (0 where missing) and its "
                               "validity (1 where raw > 0), no mean/std")
        return {
            "input": {"color": "RGB uint8 / 255, then (x - mean) / std per channel", "mean": config.mean,
                      "std": config.std, "normalization": config.normalization,
                      "training_resolution": list(config.resolution), **layout},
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

    def onnx_graph(self, model, card: dict) -> dict:
        stride = model.stride
        h, w = (-(-CHECK_SIZE[0] // stride) * stride, -(-CHECK_SIZE[1] // stride) * stride)
        channels = int(getattr(model, "in_channels", 3))
        name = INPUT_NAME if channels == 3 else RGBD_INPUT_NAME
        net = InferenceNet(model).eval()
        names = list(net.outputs)
        spatial = {0: "batch", 2: "height", 3: "width"}
        return {"net": net, "x": torch.randn(1, channels, h, w, generator=torch.Generator().manual_seed(0)),
                "input": name, "outputs": names, "axes": {n: spatial for n in [name, *names]},
                "shape": f"(N, {channels}, H, W) float32, H and W multiples of the stride", "tolerance": TOLERANCE}


def _found(config: TrainConfig) -> dict:
    """What :func:`find_samples` and the Dataset read besides the task's maps."""
    return dict(inputs=config.input_layout, labels=config.labels())


def _common(config: TrainConfig) -> dict:
    return dict(task=config.task, size=config.resolution, mean=config.mean, std=config.std, **_found(config))


def _all_have_masks(folders) -> bool:
    from specdepth.scene.sample import FILES

    return bool(folders) and all((Path(f) / FILES["mask"]).is_file() for f in folders)


def validate(model, loader, config: TrainConfig, device: torch.device) -> tuple[float, dict[str, float]]:
    """(mean validation loss, :meth:`MapMetrics.flat` metrics of ``model`` over ``loader``, and
    ``object_normal_mean``, the pooled mean angle over object pixels, where the items carry
    the object mask)."""
    model.eval()
    metrics = MapMetrics()
    total, count = 0.0, 0
    task = MapTask(config.task)
    with torch.no_grad(), torch.autocast(device.type, dtype=torch.bfloat16, enabled=config.bf16):
        for batch in batches(loader, device, config.channels_last):
            out = model(batch["image"])
            loss, _ = task.loss(out, batch, config)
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
