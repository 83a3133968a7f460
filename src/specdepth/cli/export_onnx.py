"""``specdepth export-onnx``: trained weights as an ONNX graph that the core install runs with ONNX
Runtime (needs the ``[train]`` extra; the code is :mod:`specdepth.nets.export`)."""

from __future__ import annotations

import argparse
from pathlib import Path


def add_parser(sub: argparse._SubParsersAction) -> None:
    e = sub.add_parser("export-onnx", help="export trained weights to ONNX (checked against PyTorch; needs [train])",
                       description="Write WEIGHTS (.safetensors with its model card) as an ONNX graph (opset 18, dynamic "
                                   "batch/height/width) that the core install runs with ONNX Runtime; the model card "
                                   "beside the .onnx records its SHA-256.")
    e.add_argument("--weights", type=Path, required=True, metavar="W", help="<name>.safetensors (with <name>.json)")
    e.add_argument("-o", "--output", type=Path, default=None, metavar="OUT",
                   help="the .onnx file (default: beside the weights, same name)")
    e.add_argument("--opset", type=int, default=18, help="ONNX opset (default 18)")
    e.add_argument("--fp16", action="store_true",
                   help="store the weights as float16, each cast back to float32 in the graph: half the file size, "
                        "the same float32 arithmetic and speed under ONNX Runtime (default: float32 weights)")
    e.set_defaults(run=run)


def run(args: argparse.Namespace) -> int:
    from specdepth.extras import require_extra

    require_extra("train", "specdepth export-onnx")
    from specdepth.cli.console import console, stage
    from specdepth.nets.export import export_onnx

    out = args.output or args.weights.with_suffix(".onnx")
    with stage(f"exporting {args.weights.name} to ONNX"):
        entry = export_onnx(args.weights, out, args.opset, half=args.fp16)
    console.print(f"ONNX: [bold]{out}[/bold] (opset {entry['opset']}, {entry['precision']} weights, max |ONNX - PyTorch| "
                  f"{entry['max_abs_diff_vs_torch']:.2g}); model card {out.with_suffix('.json')}")
    return 0
