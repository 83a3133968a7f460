"""``specdepth demo``: the whole correction on a bundled synthetic example with ground truth.

Until the networks exist the example's exact normals and boundaries stand in for predictions.
The example is made by :mod:`specdepth.synthetic` (an analytic table-and-objects scene with a
D435-like raw depth: holes at silhouettes and highlights, a wrong-depth reflection patch)."""

from __future__ import annotations

import argparse
from pathlib import Path

from specdepth.camera import save_intrinsics
from specdepth.cli.checks import prepare_output_dir
from specdepth.cli.complete import FrameFiles, complete_files, print_summary
from specdepth.cli.console import console, stage
from specdepth.eval.metrics import depth_metrics
from specdepth.io import (read_depth, write_boundaries_png, write_color, write_depth_exr, write_depth_png,
                          write_normals_exr)
from specdepth.pipeline import CorrectionConfig, correct_depth
from specdepth.jsonfile import write_json
from specdepth.synthetic import make_tabletop_scene


def add_parser(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("demo", help="run the correction on a bundled synthetic example and measure it",
                       description="Write a synthetic D435-like frame with ground truth to OUT/inputs, correct it "
                                   "into OUT, and print the error against the truth.")
    p.add_argument("-o", "--output", type=Path, default=Path("demo_output"), help="output folder (default demo_output)")
    p.add_argument("--seed", type=int, default=3, help="scene seed (default 3)")
    p.add_argument("--width", type=int, default=424, help="image width (default 424, the thesis's D435 setting)")
    p.add_argument("--height", type=int, default=240, help="image height (default 240)")
    p.set_defaults(run=run)


def write_example(inputs: Path, seed: int, width: int, height: int):
    """Write the example's input files into ``inputs``; returns (FrameFiles, scene)."""
    scene = make_tabletop_scene(width, height, seed)
    files = FrameFiles(inputs / "color.png", inputs / "depth_raw.png", inputs / "intrinsics.json",
                       inputs / "normals.exr", inputs / "boundaries.png")
    write_color(files.color, scene.color)
    write_depth_png(files.depth, scene.raw_depth, 0.001)
    save_intrinsics(scene.intrinsics, files.intrinsics)
    write_normals_exr(files.normals, scene.normals)
    write_boundaries_png(files.boundaries, scene.boundary)
    write_depth_exr(inputs / "depth_truth.exr", scene.depth)
    return files, scene


def evaluate(scene, maps: dict) -> dict:
    """Errors of each depth map in ``maps`` against the truth: everywhere, on the raw holes, on
    the simulated wrong-depth (reflection) patch, on the objects."""
    regions = {"all": None, "raw_holes": scene.hole_mask, "wrong_patch": scene.reflection_mask,
               "objects": scene.object_mask > 0}
    return {region: {name: depth_metrics(depth, scene.depth, mask) for name, depth in maps.items()}
            for region, mask in regions.items()}


def run(args: argparse.Namespace) -> int:
    out_dir = prepare_output_dir(args.output, [], ())
    inputs = prepare_output_dir(out_dir / "inputs", [], ())
    with stage(f"making the example (seed {args.seed}, {args.width}x{args.height})"):
        files, scene = write_example(inputs, args.seed, args.width, args.height)
    report = complete_files(files, out_dir, CorrectionConfig(), truth=scene.depth)

    raw = read_depth(files.depth)
    with stage("baseline: the optimisation without wrong-depth removal (Zhang & Funkhouser)"):
        baseline = correct_depth(raw, scene.normals, scene.boundary, scene.intrinsics,
                                 CorrectionConfig(cleanup=None)).completed
    maps = {"raw": raw, "cleaned": read_depth(out_dir / "depth_cleaned.png"),
            "no_removal": baseline, "completed": read_depth(out_dir / "depth_completed.npy")}
    metrics = evaluate(scene, maps)
    write_json(out_dir / "metrics.json", metrics)
    print_summary(report, out_dir)
    console.print("error against ground truth (RMSE mm; raw and cleaned on their valid pixels; "
                  "no_removal = completion of the raw depth as it is):")
    for region, rows in metrics.items():
        cells = "  ".join(f"{name} {1000 * m['rmse']:.1f}" for name, m in rows.items() if m["count"])
        console.print(f"  {region:>11}: {cells}")
    console.print(f"figure: [bold]{out_dir / 'comparison.png'}[/bold]; metrics: {out_dir / 'metrics.json'}")
    return 0
