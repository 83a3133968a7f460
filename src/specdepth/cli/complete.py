"""``specdepth complete``: correct and complete one RGB-D frame from files."""

from __future__ import annotations

import argparse
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from specdepth import __version__
from specdepth.camera import load_intrinsics
from specdepth.cli.checks import check_has_depth, check_same_size, matching_intrinsics, prepare_output_dir
from specdepth.cli.console import console, stage
from specdepth.depth.cleanup import CleanupConfig
from specdepth.depth.complete import METHODS
from specdepth.depth.energy import CompletionWeights
from specdepth.errors import InputError
from specdepth.io import read_boundaries, read_color, read_depth, read_normals
from specdepth.pipeline import CorrectionConfig, correct_depth
from specdepth.pipeline.outputs import OUTPUT_FILES, write_frame_outputs


@dataclass(frozen=True)
class FrameFiles:
    """The input files of one frame."""

    color: Path
    depth: Path
    intrinsics: Path
    normals: Path
    boundaries: Path

    def paths(self) -> list[Path]:
        return [self.color, self.depth, self.intrinsics, self.normals, self.boundaries]


def add_parser(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("complete", help="remove wrong depth and complete a depth map",
                       description="Remove wrong depth (boundaries, normal disagreement, speckle; thesis III.4) "
                                   "and complete the depth by global optimisation (Zhang & Funkhouser).")
    p.add_argument("--color", type=Path, required=True, help="colour image (PNG/JPEG), aligned with the depth")
    p.add_argument("--depth", type=Path, required=True, help="raw depth: 16-bit PNG (see --depth-scale), EXR or .npy (metres)")
    p.add_argument("--intrinsics", type=Path, required=True,
                   help='camera JSON {"width","height","fx","fy","cx","cy"} (Open3D and RealSense ppx/ppy layouts too)')
    p.add_argument("--depth-scale", type=float, default=0.001, metavar="M",
                   help="metres per unit of a 16-bit depth PNG (default 0.001 = millimetres)")
    p.add_argument("--normals", type=Path, required=True,
                   help="surface normals (H,W,3) EXR or .npy, OpenCV camera frame, pointing towards the camera")
    p.add_argument("--boundaries", type=Path, required=True,
                   help="depth-boundary probability (H,W) PNG or .npy, 1 = boundary")
    p.add_argument("--no-cleanup", action="store_true", help="skip wrong-depth removal (complete the raw depth as is)")
    p.add_argument("--no-boundary-removal", action="store_true", help="skip removal step (a): depth on boundaries")
    p.add_argument("--no-normal-removal", action="store_true", help="skip removal step (b): normal disagreement")
    p.add_argument("--no-opening", action="store_true", help="skip removal step (c): morphological opening")
    p.add_argument("--boundary-threshold", type=float, default=None, metavar="P",
                   help="boundary probability threshold for removal (default: Otsu's threshold)")
    p.add_argument("--max-normal-angle", type=float, default=30.0, metavar="DEG",
                   help="remove depth whose normal differs from the given one by more than this (default 30)")
    p.add_argument("--opening-size", type=int, default=5, metavar="PX", help="disc diameter of the opening (default 5)")
    p.add_argument("--lambda-data", type=float, default=1000.0, help="data weight lambda_D (default 1000)")
    p.add_argument("--lambda-smooth", type=float, default=0.001, help="smoothness weight lambda_S (default 0.001)")
    p.add_argument("--lambda-normal", type=float, default=1.0, help="normal weight lambda_N (default 1)")
    p.add_argument("--solver", choices=METHODS, default="multigrid",
                   help="multigrid (fast, default) or direct (exact sparse LU, slow)")
    p.add_argument("--tolerance", type=float, default=1e-8, metavar="T",
                   help="multigrid stop: relative diagonally scaled residual (default 1e-8; 1e-7 was at most "
                        "0.06 mm from the exact minimiser in our tests and took 2-4 fewer iterations)")
    p.add_argument("--scale-intrinsics", action="store_true",
                   help="rescale intrinsics given for another resolution to the depth's")
    p.add_argument("-o", "--output", type=Path, required=True, help="output folder")
    p.set_defaults(run=run)


def config_from_args(args: argparse.Namespace) -> CorrectionConfig:
    try:
        cleanup = None if args.no_cleanup else CleanupConfig(
            remove_boundaries=not args.no_boundary_removal, boundary_threshold=args.boundary_threshold,
            remove_normal_disagreement=not args.no_normal_removal, max_normal_angle_deg=args.max_normal_angle,
            opening=not args.no_opening, opening_diameter_px=args.opening_size)
    except ValueError as err:
        message = str(err)  # names the CleanupConfig field: say the option instead
        for name, option in (("boundary_threshold", "--boundary-threshold"),
                             ("max_normal_angle_deg", "--max-normal-angle"),
                             ("opening_diameter_px", "--opening-size")):
            message = message.replace(name, option)
        raise InputError(f"invalid removal option: {message}") from None
    for name in ("lambda_data", "lambda_smooth"):
        if not getattr(args, name) > 0:
            raise InputError(f"--{name.replace('_', '-')} must be positive")
    if args.lambda_normal < 0:
        raise InputError("--lambda-normal must not be negative")
    weights = CompletionWeights(data=args.lambda_data, smoothness=args.lambda_smooth, normal=args.lambda_normal)
    if not 0 < args.tolerance < 1:
        raise InputError(f"--tolerance must be between 0 and 1, got {args.tolerance}")
    return CorrectionConfig(cleanup=cleanup, weights=weights, solver=args.solver, tolerance=args.tolerance)


def complete_files(files: FrameFiles, out_dir: Path, config: CorrectionConfig, depth_scale: float = 0.001,
                   scale_intrinsics: bool = False, truth: np.ndarray | None = None) -> dict:
    """Read one frame's files, correct it and write the output folder; returns the report."""
    if not depth_scale > 0:
        raise InputError(f"--depth-scale must be positive, got {depth_scale}")
    prepare_output_dir(out_dir, files.paths(), OUTPUT_FILES)
    t0 = time.perf_counter()
    with stage("reading inputs"):
        depth = read_depth(files.depth, depth_scale)
        color = read_color(files.color)
        check_same_size(depth.shape, files.depth, color.shape, files.color)
        normals = read_normals(files.normals)
        check_same_size(depth.shape, files.depth, normals.shape, files.normals)
        boundaries = read_boundaries(files.boundaries)
        check_same_size(depth.shape, files.depth, boundaries.shape, files.boundaries)
        intrinsics = matching_intrinsics(load_intrinsics(files.intrinsics), depth.shape, files.intrinsics,
                                         scale_intrinsics)
        check_has_depth(depth, files.depth)
    t1 = time.perf_counter()
    with stage(f"correcting {depth.shape[1]}x{depth.shape[0]} depth ({config.solver} solver)"):
        try:
            result = correct_depth(depth, normals, boundaries, intrinsics, config)
        except ValueError as err:
            raise InputError(f"{files.depth}: {err}") from None
    report = {
        "specdepth_version": __version__,
        "inputs": {name: str(p) for name, p in zip(("color", "depth", "intrinsics", "normals", "boundaries"),
                                                    files.paths())},
        "depth_scale_m_per_unit": depth_scale,
        "size": {"width": depth.shape[1], "height": depth.shape[0]},
        "intrinsics": intrinsics.to_dict(),
        "config": config.to_dict(),
        "removal": None if result.cleanup is None else {
            "pixels_removed": result.cleanup.counts,
            "boundary_threshold": result.cleanup.boundary_threshold},
        "solver": result.completion.report(),
        "timings": {**{k: round(v, 4) for k, v in result.timings.items()}, "read_inputs": round(t1 - t0, 4)},
    }
    with stage("writing outputs"):  # the report is the last file written, with its write time
        report = write_frame_outputs(out_dir, color, depth, result, intrinsics, report, truth=truth)
    return report


def print_summary(report: dict, out_dir: Path) -> None:
    removal = report["removal"]
    if removal:
        counts = ", ".join(f"{k} {v}" for k, v in removal["pixels_removed"].items())
        console.print(f"removed pixels: {counts}")
    s = report["solver"]
    console.print(f"solver: {s['method']}, {s['iterations']} iterations, {s['seconds']:.3f} s; "
                  f"coverage raw {100 * report['coverage']['raw']:.1f}% -> completed "
                  f"{100 * report['coverage']['completed']:.1f}%")
    if s.get("unanchored_pixels"):
        console.print(f"[yellow]warning:[/yellow] {s['unanchored_pixels']} pixels lie in regions no observed depth "
                      "reaches (outlined by boundaries, no raw depth inside): their depth rests on the weak "
                      "smoothness term only and may be far off")
    console.print(f"outputs in [bold]{out_dir}[/bold]: " + ", ".join(OUTPUT_FILES))


def run(args: argparse.Namespace) -> int:
    files = FrameFiles(args.color, args.depth, args.intrinsics, args.normals, args.boundaries)
    report = complete_files(files, args.output, config_from_args(args), args.depth_scale, args.scale_intrinsics)
    print_summary(report, args.output)
    return 0
