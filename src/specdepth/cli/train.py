"""``specdepth train`` (the normal / boundary networks, thesis III.3; the material network,
thesis IV.3) and ``specdepth export-onnx``. Both need the ``[train]`` extra (PyTorch); the code
is in :mod:`specdepth.nets` (:mod:`specdepth.nets.material_train` for the material network)."""

from __future__ import annotations

import argparse
from pathlib import Path

from specdepth.errors import InputError


def add_parser(sub: argparse._SubParsersAction) -> None:
    from specdepth.nets import ARCHS, ENCODERS, JOINT_DECODERS, TASKS

    p = sub.add_parser(
        "train", help="train the normal/boundary or the material network on generated samples (needs [train])",
        description="Train a U-Net/DeepLabV3 on sample folders of specdepth generate. RUN_DIR gets config.json (the "
                    "resolved settings), log.csv (per-epoch losses, validation metrics, timings), checkpoint.safetensors/"
                    ".json (every epoch; --resume continues from it) and <task>-<arch>-<encoder>.safetensors/.json "
                    "(the best epoch's weights and model card). Under torchrun it trains data-parallel. "
                    "'train material' trains the material regression network (thesis IV.3) on a dataset of "
                    "specdepth generate --mode material: a timm encoder (--encoder, default resnet18; inception_v4 as "
                    "the thesis) with a sigmoid head, input the masked crop (--inputs 3) or masked + full crop (6), "
                    "outputs metallic, roughness, R, G, B (--outputs 5) or roughness, R, G, B (4); MSE loss, Adam, "
                    "batch 8; weights material-<encoder>-<inputs>ch-<outputs>out.safetensors.")
    p.add_argument("task", choices=(*TASKS, "material"),
                   help="normals, boundaries, joint (one encoder, both heads), or material")
    p.add_argument("--data", type=Path, metavar="DIR", help="training dataset folder (specdepth generate output)")
    p.add_argument("--val", type=Path, metavar="DIR", help="validation dataset folder (per-epoch metrics; picks the best epoch)")
    p.add_argument("--arch", choices=ARCHS, default="unet", help="decoder architecture (default unet)")
    p.add_argument("--encoder", default="resnet18", metavar="E",
                   help=f"smp encoder name, e.g. {', '.join(ENCODERS)} (default resnet18); material: a timm model "
                        "name, e.g. resnet18, resnet10t, mobilenetv3_large_100, inception_v4 (default resnet18)")
    p.add_argument("--joint-decoder", choices=JOINT_DECODERS, default="shared",
                   help="joint task: one decoder for both heads, or one each (default shared)")
    p.add_argument("--resolution", default=None, metavar="R",
                   help="training resolution: S (square) or WxH, multiples of 32 (U-Net) (default 256; material: "
                        "the square input side S, default 128)")
    p.add_argument("--epochs", type=int, default=None, metavar="N", help="epochs (default 10; material 20)")
    p.add_argument("--inputs", type=int, choices=(3, 6), default=6,
                   help="material: 3 = masked image, 6 = masked + full image (default 6)")
    p.add_argument("--outputs", type=int, choices=(4, 5), default=5,
                   help="material: 5 = metallic, roughness, R, G, B; 4 = roughness, R, G, B (data made with "
                        "generate --no-metallic) (default 5)")
    p.add_argument("--batch", type=int, default=8, metavar="B", help="batch size per process (default 8)")
    p.add_argument("--lr", type=float, default=None, help="Adam learning rate (default 1e-4, material 1e-3; x0.1 "
                                                          "after 2 (material 3) epochs without improvement)")
    p.add_argument("--lr-patience", type=int, default=None, metavar="N",
                   help="material: epochs without improvement before the learning rate is cut x0.1 (default 3)")
    p.add_argument("--workers", type=int, default=2, metavar="W", help="data-loading processes (default 2)")
    p.add_argument("--seed", type=int, default=0, help="seed of weights, order and augmentation (default 0)")
    p.add_argument("--bf16", action="store_true", help="bfloat16 autocast + channels_last (2-3x faster on CPUs with AMX)")
    p.add_argument("--threads", type=int, default=None, metavar="T", help="torch CPU threads (default: torch's)")
    p.add_argument("--device", default="auto", help="auto (CUDA when present), cpu, cuda (default auto)")
    p.add_argument("--normalization", choices=("dataset", "imagenet"), default="dataset",
                   help="input normalisation: the training set's own mean/std (default) or ImageNet's")
    p.add_argument("--normal-loss", choices=("cosine", "angle"), default="cosine", help="1 - cos (default) or the angle")
    p.add_argument("--boundary-weight", type=float, default=10.0, help="BCE weight of boundary pixels (default 10)")
    p.add_argument("--stage2-data", type=Path, metavar="DIR", help="second stage: continue on this dataset (thesis: "
                                                                      "close-range objects) at --stage2-lr")
    p.add_argument("--stage2-epochs", type=int, default=0, metavar="N", help="epochs of the second stage (default 0)")
    p.add_argument("--stage2-lr", type=float, default=1e-5, help="learning rate of the second stage (default 1e-5)")
    p.add_argument("--max-samples", type=int, default=None, metavar="N", help="use only the first N training samples")
    p.add_argument("--name", default=None, help="weights file name (default <task>-<arch>-<encoder>)")
    p.add_argument("--no-progress", action="store_true", help="no progress bar or per-epoch lines")
    p.add_argument("-o", "--output", type=Path, required=True, metavar="RUN_DIR", help="run folder")
    p.add_argument("--resume", action="store_true",
                   help="continue the run in RUN_DIR with its saved config (only --epochs, --stage2-epochs, --workers, "
                        "--threads, --device may change)")
    p.set_defaults(run=run)

    e = sub.add_parser("export-onnx", help="export trained weights to ONNX (checked against PyTorch; needs [train])",
                       description="Write WEIGHTS (.safetensors with its model card) as an ONNX graph (opset 18, dynamic "
                                   "batch/height/width) that the core install runs with ONNX Runtime; the model card "
                                   "beside the .onnx records its SHA-256.")
    e.add_argument("--weights", type=Path, required=True, metavar="W", help="<name>.safetensors (with <name>.json)")
    e.add_argument("-o", "--output", type=Path, default=None, metavar="OUT",
                   help="the .onnx file (default: beside the weights, same name)")
    e.add_argument("--opset", type=int, default=18, help="ONNX opset (default 18)")
    e.set_defaults(run=run_export)


def run(args: argparse.Namespace) -> int:
    from specdepth.nets import require_torch
    from specdepth.nets.config import TrainConfig, parse_resolution

    if args.data is None and not args.resume:
        raise InputError("--data DIR is required (the training dataset folder)")
    require_torch("specdepth train" + (" material" if args.task == "material" else ""))
    if args.bf16:
        from specdepth.cli.console import console
        from specdepth.nets.cpu import bf16_warning

        warning = bf16_warning(args.device)
        if warning:
            console.print(f"[yellow]warning:[/yellow] {warning}")
    if args.task == "material":
        return run_material(args)
    from specdepth.nets.train import train

    args.resolution = "256" if args.resolution is None else args.resolution
    args.epochs = 10 if args.epochs is None else args.epochs
    args.lr = 1e-4 if args.lr is None else args.lr
    if args.lr_patience is not None and args.lr_patience != 2:
        raise InputError("--lr-patience is for train material (the map networks use 2)")
    config = TrainConfig(
        task=args.task, data=str(args.data) if args.data else "", output=str(args.output),
        val=str(args.val) if args.val else None, arch=args.arch, encoder=args.encoder, joint_decoder=args.joint_decoder,
        resolution=parse_resolution(args.resolution), epochs=args.epochs, batch=args.batch, lr=args.lr,
        workers=args.workers, seed=args.seed, bf16=args.bf16, channels_last=args.bf16, threads=args.threads,
        device=args.device, normalization=args.normalization, normal_loss=args.normal_loss,
        boundary_weight=args.boundary_weight, stage2_data=str(args.stage2_data) if args.stage2_data else None,
        stage2_epochs=args.stage2_epochs, stage2_lr=args.stage2_lr, max_samples=args.max_samples, name=args.name,
        progress=not args.no_progress)
    _check_encoder(args.encoder)
    result = train(config, resume=args.resume)
    import os

    from specdepth.cli.console import console

    if os.environ.get("RANK", "0") == "0":  # under torchrun only rank 0 reports
        console.print(f"weights: [bold]{result['weights']}[/bold] (best epoch {result['best_epoch']}); "
                      f"log: {Path(result['run_dir']) / 'log.csv'}")
    return 0


def run_material(args: argparse.Namespace) -> int:
    """``specdepth train material``: the material network (:mod:`specdepth.nets.material_train`)."""
    from specdepth.cli.console import console
    from specdepth.nets.material_train import MaterialTrainConfig, train_material

    size = 128
    if args.resolution is not None:
        from specdepth.nets.config import parse_resolution

        w, h = parse_resolution(args.resolution)
        if w != h:
            raise InputError(f"--resolution {args.resolution}: the material network takes a square input; give S")
        size = w
    defaults = MaterialTrainConfig()
    config = MaterialTrainConfig(
        data=str(args.data) if args.data else "", output=str(args.output), val=str(args.val) if args.val else None,
        encoder=args.encoder, inputs=args.inputs, outputs=args.outputs, size=size,
        epochs=defaults.epochs if args.epochs is None else args.epochs, batch=args.batch,
        lr=defaults.lr if args.lr is None else args.lr, seed=args.seed,
        lr_patience=defaults.lr_patience if args.lr_patience is None else args.lr_patience, bf16=args.bf16, threads=args.threads,
        max_samples=args.max_samples, name=args.name, progress=not args.no_progress)
    result = train_material(config, resume=args.resume)
    console.print(f"weights: [bold]{result['weights']}[/bold] (best epoch {result['best_epoch']}); "
                  f"log: {Path(result['run_dir']) / 'log.csv'}")
    return 0


def _check_encoder(name: str) -> None:
    import segmentation_models_pytorch as smp

    if name not in smp.encoders.get_encoder_names() and not name.startswith("tu-"):
        from specdepth.nets import ENCODERS

        raise InputError(f"unknown encoder {name!r}; use one of {', '.join(ENCODERS)} (or another "
                         "segmentation_models_pytorch encoder name)")


def run_export(args: argparse.Namespace) -> int:
    from specdepth.nets import require_torch

    require_torch("specdepth export-onnx")
    from specdepth.cli.console import console, stage
    from specdepth.nets.card import read_card
    from specdepth.nets.export import export_onnx

    out = args.output or args.weights.with_suffix(".onnx")
    if read_card(args.weights)["model"].get("task") == "material":
        from specdepth.nets.material import export_material_onnx as export_onnx  # noqa: F811
    with stage(f"exporting {args.weights.name} to ONNX"):
        entry = export_onnx(args.weights, out, args.opset)
    console.print(f"ONNX: [bold]{out}[/bold] (opset {entry['opset']}, max |ONNX - PyTorch| "
                  f"{entry['max_abs_diff_vs_torch']:.2g}); model card {out.with_suffix('.json')}")
    return 0
