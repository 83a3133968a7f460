"""``specdepth train`` (the normal / boundary networks, thesis III.3) and ``specdepth
export-onnx``. Both need the ``[train]`` extra (PyTorch); the code is in :mod:`specdepth.nets`."""

from __future__ import annotations

import argparse
from pathlib import Path

from specdepth.errors import InputError


def add_parser(sub: argparse._SubParsersAction) -> None:
    from specdepth.nets import ARCHS, ENCODERS, JOINT_DECODERS, TASKS

    p = sub.add_parser(
        "train", help="train the normal and/or boundary network on generated samples (needs [train])",
        description="Train a U-Net/DeepLabV3 on sample folders of specdepth generate. RUN_DIR gets config.json (the "
                    "resolved settings), log.csv (per-epoch losses, validation metrics, timings), checkpoint.safetensors/"
                    ".json (every epoch; --resume continues from it) and <task>-<arch>-<encoder>.safetensors/.json "
                    "(the best epoch's weights and model card). Under torchrun it trains data-parallel.")
    p.add_argument("task", choices=TASKS, help="normals, boundaries, or joint (one encoder, both heads)")
    p.add_argument("--data", type=Path, metavar="DIR", help="training dataset folder (specdepth generate output)")
    p.add_argument("--val", type=Path, metavar="DIR", help="validation dataset folder (per-epoch metrics; picks the best epoch)")
    p.add_argument("--arch", choices=ARCHS, default="unet", help="decoder architecture (default unet)")
    p.add_argument("--encoder", default="resnet18", metavar="E",
                   help=f"smp encoder name, e.g. {', '.join(ENCODERS)} (default resnet18)")
    p.add_argument("--joint-decoder", choices=JOINT_DECODERS, default="shared",
                   help="joint task: one decoder for both heads, or one each (default shared)")
    p.add_argument("--resolution", default="256", metavar="R",
                   help="training resolution: S (square) or WxH, multiples of 32 (U-Net) (default 256)")
    p.add_argument("--epochs", type=int, default=10, metavar="N", help="epochs (default 10)")
    p.add_argument("--batch", type=int, default=8, metavar="B", help="batch size per process (default 8)")
    p.add_argument("--lr", type=float, default=1e-4, help="Adam learning rate (default 1e-4; x0.1 after 2 epochs "
                                                          "without improvement)")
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
    require_torch("specdepth train")
    from specdepth.nets.train import train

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
    from specdepth.nets.export import export_onnx

    out = args.output or args.weights.with_suffix(".onnx")
    with stage(f"exporting {args.weights.name} to ONNX"):
        entry = export_onnx(args.weights, out, args.opset)
    console.print(f"ONNX: [bold]{out}[/bold] (opset {entry['opset']}, max |ONNX - PyTorch| "
                  f"{entry['max_abs_diff_vs_torch']:.2g}); model card {out.with_suffix('.json')}")
    return 0
