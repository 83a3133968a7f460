"""``specdepth train normals|boundaries|joint`` (the map networks, thesis III.3) and ``specdepth
train material`` (the material network, thesis IV.3), each with its own options. Both need the
``[train]`` extra (PyTorch); the code is in :mod:`specdepth.nets` (:mod:`specdepth.nets.train`,
one loop for both)."""

from __future__ import annotations

import argparse
from pathlib import Path

from specdepth.cli.options import at_least, deprecated, resolution
from specdepth.extras import require_extra
from specdepth.errors import InputError


def add_parser(sub: argparse._SubParsersAction) -> None:
    sub.add_parser(
        "train", help="train the normal/boundary or the material network on generated samples (needs [train])",
        description="Train a network on sample folders of specdepth generate: 'train normals|boundaries|joint' "
                    "the U-Net/DeepLabV3 map networks, 'train material' the material regression network. "
                    "'specdepth train TASK --help' lists each one's options.",
        arguments=_add_tasks)


def _add_tasks(p: argparse.ArgumentParser) -> None:
    from specdepth.nets import TASKS

    tasks = p.add_subparsers(dest="task", required=True, metavar="TASK")
    for task in TASKS:
        _add_maps(tasks, task)
    _add_material(tasks)


def _add_common(p: argparse.ArgumentParser, epochs: str, lr: str, name: str) -> None:
    """The options of every task; ``epochs``, ``lr``, ``name``: the help's default text."""
    p.add_argument("--data", type=Path, metavar="DIR", help="training dataset folder (specdepth generate output)")
    p.add_argument("--val", type=Path, metavar="DIR",
                   help="validation dataset folder (per-epoch metrics; picks the best epoch)")
    p.add_argument("--epochs", type=int, default=None, metavar="N", help=f"epochs (default {epochs})")
    p.add_argument("--batch", type=int, default=8, metavar="B", help="batch size per process (default 8)")
    p.add_argument("--lr", type=float, default=None, help=f"Adam learning rate (default {lr})")
    p.add_argument("--seed", type=int, default=0, help="seed of weights, order and augmentation (default 0)")
    p.add_argument("--bf16", action="store_true",
                   help="bfloat16 autocast + channels_last (2-3x faster on CPUs with AMX)")
    p.add_argument("--threads", type=int, default=None, metavar="T", help="torch CPU threads (default: torch's)")
    count = p.add_argument("--count", type=int, default=None, metavar="N", help="use only the first N training samples")
    deprecated(p, count, "--max-samples")
    p.add_argument("--name", default=None, help=f"weights file name (default {name})")
    p.add_argument("--pretrained", action="store_true",
                   help="start the encoder from ImageNet weights: encoders timm-/tu-tf_efficientnet_lite0..2 (timm's "
                        "tf_efficientnet_lite0..2 for material), weights from the [train] extra "
                        "(default: from scratch)")
    p.add_argument("--init", type=Path, default=None, metavar="WEIGHTS",
                   help="start a new run from the weights of an earlier network (<name>.safetensors with its model "
                        "card, e.g. a shipped one) instead of from scratch: own run folder, seeds and data; the input "
                        "normalisation comes from its card, and the options must build its network (task, encoder, "
                        "architecture, heads, input layout; material: encoder, inputs and outputs default to its "
                        "card's). Not with --pretrained (an error) nor --resume")
    p.add_argument("--no-progress", action="store_true", help="no progress bar or per-epoch lines")
    p.add_argument("-o", "--output", type=Path, required=True, metavar="RUN_DIR", help="run folder")


def _add_maps(tasks: argparse._SubParsersAction, task: str) -> None:
    from specdepth.nets import ARCHS, ENCODERS, JOINT_DECODERS
    from specdepth.nets.config import TrainConfig

    what = {"normals": "the surface-normal network", "boundaries": "the depth-boundary network",
            "joint": "one encoder with a normal and a boundary head"}[task]
    p = tasks.add_parser(
        task, help=what,
        description=f"Train {what} (U-Net or DeepLabV3, segmentation_models_pytorch) on sample folders of specdepth "
                    "generate. RUN_DIR gets config.json (the resolved settings), log.csv (per-epoch losses, "
                    "validation metrics, timings), checkpoint.safetensors/.json (every epoch; --resume continues "
                    "from it) and <task>-<arch>-<encoder>.safetensors/.json (the best epoch's weights and model "
                    "card). Under torchrun it trains data-parallel.")
    _add_common(p, epochs=str(TrainConfig.epochs),
                lr=f"{TrainConfig.lr:g}; x{TrainConfig.lr_factor:g} after {TrainConfig.lr_patience} epochs without "
                   "improvement", name="<task>-<arch>-<encoder>")
    p.add_argument("--arch", choices=ARCHS, default=TrainConfig.arch, help="decoder architecture (default %(default)s)")
    p.add_argument("--encoder", default=TrainConfig.encoder, metavar="E",
                   help=f"smp encoder name, e.g. {', '.join(ENCODERS)} (default %(default)s)")
    if task == "joint":
        p.add_argument("--joint-decoder", choices=JOINT_DECODERS, default=TrainConfig.joint_decoder,
                       help="one decoder for both heads, or one each (default %(default)s)")
    w, h = TrainConfig.resolution
    p.add_argument("--resolution", default=f"{w}x{h}", metavar="WxH|S",
                   help="training resolution, multiples of 32 (U-Net) (default %(default)s)")
    p.add_argument("--workers", type=int, default=TrainConfig.workers, metavar="W",
                   help="data-loading processes (default %(default)s)")
    p.add_argument("--device", default=TrainConfig.device, help="auto (CUDA when present), cpu, cuda (default auto)")
    p.add_argument("--normalization", choices=("dataset", "imagenet"), default=TrainConfig.normalization,
                   help="input normalisation: the training set's own mean/std (default) or ImageNet's")
    heads = ("confidence", "reliability", "transparent") if task != "boundaries" else ("reliability", "transparent")
    p.add_argument("--heads", type=_heads(heads), default=[], metavar="H,H",
                   help=f"extra heads on the same encoder, comma-separated: {', '.join(heads)} "
                        + ("(confidence: the normals' κ, trained by --normal-loss aleatoric; " if task != "boundaries" else "(")
                        + "reliability: P(raw depth missing or wrong), needs raw_depth.png; transparent: P(transparent "
                          "object), from material_class.png) (default: none)")
    p.add_argument("--input-layout", choices=("rgb", "rgbd"), default=TrainConfig.input_layout,
                   help="network input: rgb, or rgbd = colour + raw D435 depth and its validity (needs raw_depth.png) "
                        "(default %(default)s)")
    if task != "boundaries":
        p.add_argument("--normal-loss", choices=("cosine", "angle", "aleatoric"), default=None,
                       help="1 - cos (default), the angle, or aleatoric: the angular NLL of Bae et al. 2021 with the "
                            "confidence head (default with --heads confidence)")
        p.add_argument("--object-share", type=float, default=TrainConfig.object_share, metavar="F",
                       help="share of the normal loss on object pixels (instance mask > 0; needs mask.png), e.g. 0.5 "
                            "= objects weigh as much as the rest; 0 = plain mean over pixels (default %(default)g). "
                            "With --val and F > 0 the best epoch is the one of the lowest object-pixel mean angle")
    p.add_argument("--object-crop-p", type=float, default=TrainConfig.object_crop_p, metavar="P",
                   help="probability of a training crop around an object (needs mask.png) instead of the whole "
                        "frame (default %(default)g)")
    p.add_argument("--select", choices=("auto", "loss", "object_normal_mean"), default=TrainConfig.select,
                   help="best epoch by: the validation loss, or the validation mean angle on object pixels; auto = "
                        "object_normal_mean when --object-share > 0 and --val, else loss (default %(default)s)")
    if task != "normals":
        p.add_argument("--boundary-weight", type=float, default=TrainConfig.boundary_weight,
                       help="BCE weight of boundary pixels (default %(default)g)")
    p.add_argument("--stage2-data", type=Path, metavar="DIR",
                   help="second stage: continue on this dataset (thesis: close-range objects) at --stage2-lr")
    p.add_argument("--stage2-epochs", type=int, default=TrainConfig.stage2_epochs, metavar="N",
                   help="epochs of the second stage (default %(default)s)")
    p.add_argument("--stage2-lr", type=float, default=TrainConfig.stage2_lr,
                   help="learning rate of the second stage (default %(default)g)")
    p.add_argument("--resume", action="store_true",
                   help="continue the run in RUN_DIR with its saved config (only --epochs, --stage2-epochs, --workers, "
                        "--threads, --device may change)")
    p.set_defaults(run=run_maps)


def _add_material(tasks: argparse._SubParsersAction) -> None:
    # An option left out keeps MaterialTrainConfig's default (specdepth.nets.config).
    p = tasks.add_parser(
        "material", help="the material regression network (thesis IV.3)",
        description="Train the material network on a dataset of specdepth generate --mode material: a timm encoder "
                    "with a sigmoid head, input the masked crop (--inputs 3) or masked + full crop (6), outputs "
                    "metallic, roughness, R, G, B (--outputs 5) or roughness, R, G, B (4); MSE loss, Adam. RUN_DIR "
                    "gets config.json, log.csv, checkpoint.safetensors/.json and "
                    "material-<encoder>-<inputs>ch-<outputs>out.safetensors/.json (the best epoch's weights).")
    _add_common(p, epochs="20", lr="1e-3; x0.1 after --lr-patience epochs without improvement",
                name="material-<encoder>-<inputs>ch-<outputs>out")
    p.add_argument("--encoder", default=None, metavar="E",
                   help="timm model name, e.g. resnet18, resnet10t, mobilenetv3_large_100, inception_v4 (the "
                        "thesis's) (default resnet18)")
    p.add_argument("--resolution", default=None, metavar="S", help="side of the square input, pixels (default 128)")
    p.add_argument("--inputs", type=int, choices=(3, 6), default=None,
                   help="3 = masked image, 6 = masked + full image (default 6)")
    p.add_argument("--outputs", type=int, choices=(4, 5), default=None,
                   help="5 = metallic, roughness, R, G, B; 4 = roughness, R, G, B (data made with generate "
                        "--no-metallic) (default 5)")
    p.add_argument("--lr-patience", type=int, default=None, metavar="N",
                   help="epochs without improvement before the learning rate is cut x0.1 (default 3)")
    p.add_argument("--resume", action="store_true", help="continue the run in RUN_DIR with its saved config")
    p.set_defaults(run=run_material)


def _start(args: argparse.Namespace) -> None:
    """The checks of every task, before anything heavy is imported."""
    if args.data is None and not args.resume:
        raise InputError("--data DIR is required (the training dataset folder)")
    at_least(args.count, 1, "--count")
    require_extra("train", f"specdepth train {args.task}")
    if args.bf16:
        from specdepth.cli.console import console
        from specdepth.nets.cpu import bf16_warning

        warning = bf16_warning(getattr(args, "device", "auto"))
        if warning:
            console.print(f"[yellow]warning:[/yellow] {warning}")


def _report(result: dict) -> None:
    import os

    from specdepth.cli.console import console

    if os.environ.get("RANK", "0") == "0":  # under torchrun only rank 0 reports
        console.print(f"weights: [bold]{result['weights']}[/bold] (best epoch {result['best_epoch']}); "
                      f"log: {Path(result['run_dir']) / 'log.csv'}")


def run_maps(args: argparse.Namespace) -> int:
    _start(args)
    from specdepth.nets.config import TrainConfig
    from specdepth.nets.train import train

    given = {k: v for k, v in (("epochs", args.epochs), ("lr", args.lr)) if v is not None}
    config = TrainConfig(
        task=args.task, data=str(args.data) if args.data else "", output=str(args.output),
        val=str(args.val) if args.val else None, arch=args.arch, encoder=args.encoder, pretrained=args.pretrained,
        joint_decoder=getattr(args, "joint_decoder", TrainConfig.joint_decoder),
        resolution=resolution(args.resolution), batch=args.batch, workers=args.workers, seed=args.seed, bf16=args.bf16,
        channels_last=args.bf16, threads=args.threads, device=args.device, normalization=args.normalization,
        normal_loss=_normal_loss(args), heads=list(args.heads), input_layout=args.input_layout,
        object_share=getattr(args, "object_share", TrainConfig.object_share), object_crop_p=args.object_crop_p,
        select=args.select,
        boundary_weight=getattr(args, "boundary_weight", TrainConfig.boundary_weight),
        stage2_data=str(args.stage2_data) if args.stage2_data else None, stage2_epochs=args.stage2_epochs,
        stage2_lr=args.stage2_lr, max_samples=args.count, name=args.name, progress=not args.no_progress,
        init=_init(args), **given)
    _check_encoder(args.encoder)
    _report(train(config, resume=args.resume))
    return 0


def run_material(args: argparse.Namespace) -> int:
    _start(args)
    from specdepth.nets.config import MaterialTrainConfig
    from specdepth.nets.train import train

    given = {"encoder": args.encoder, "inputs": args.inputs, "outputs": args.outputs, "epochs": args.epochs,
             "lr": args.lr, "lr_patience": args.lr_patience}
    if args.init is not None:  # the network of the --init weights, where no option says otherwise
        from specdepth.nets.card import read_card

        model = read_card(args.init)["model"]
        if model.get("task") == "material":
            defaults = {"encoder": model.get("encoder"), "inputs": model.get("in_channels"),
                        "outputs": len(model.get("outputs", ())) or None}
            given |= {k: v for k, v in defaults.items() if given[k] is None}
    if args.resolution is not None:
        w, h = resolution(args.resolution)
        if w != h:
            raise InputError(f"--resolution {args.resolution}: the material network takes a square input; give S")
        given["size"] = w
    config = MaterialTrainConfig(
        data=str(args.data) if args.data else "", output=str(args.output), val=str(args.val) if args.val else None,
        batch=args.batch, seed=args.seed, bf16=args.bf16, threads=args.threads, max_samples=args.count,
        pretrained=args.pretrained, name=args.name, progress=not args.no_progress, init=_init(args),
        **{k: v for k, v in given.items() if v is not None})
    _report(train(config, resume=args.resume))
    return 0


def _init(args: argparse.Namespace) -> dict | None:
    """The config's ``init`` entry (its SHA-256 is filled in when the run starts)."""
    return {"file": str(args.init)} if args.init is not None else None


def _heads(allowed: tuple[str, ...]):
    """argparse type: a comma-separated subset of ``allowed`` -> list."""
    def parse(text: str) -> list[str]:
        names = [t.strip() for t in text.split(",") if t.strip()]
        unknown = [n for n in names if n not in allowed]
        if unknown:
            raise argparse.ArgumentTypeError(f"unknown heads {', '.join(unknown)}; choose from {', '.join(allowed)}")
        return list(dict.fromkeys(names))
    return parse


def _normal_loss(args: argparse.Namespace) -> str:
    """--normal-loss, defaulting to aleatoric with the confidence head and cosine without."""
    from specdepth.nets.config import TrainConfig

    chosen = getattr(args, "normal_loss", None)
    if chosen is not None:
        return chosen
    return "aleatoric" if "confidence" in args.heads else TrainConfig.normal_loss


def _check_encoder(name: str) -> None:
    from specdepth.nets.models import is_known_encoder

    if not is_known_encoder(name):
        from specdepth.nets import ENCODERS

        raise InputError(f"unknown encoder {name!r}; use one of {', '.join(ENCODERS)} (or another "
                         "segmentation_models_pytorch encoder name)")
