"""``specdepth complete``: correct and complete RGB-D frames from files, a RealSense .bag or a
folder of frames."""

from __future__ import annotations

import argparse
import time
from contextlib import nullcontext
from pathlib import Path
from typing import TYPE_CHECKING

from specdepth.cli.options import deprecated

REMOVAL_CHOICES = ("learned", "thesis", "none")  # specdepth.pipeline.correct.REMOVALS, without importing it
from specdepth.extras import require_extra
from specdepth.errors import InputError

if TYPE_CHECKING:
    import numpy as np

    from specdepth.camera import Intrinsics
    from specdepth.cli.frame_sources import FrameFolder
    from specdepth.pipeline import CorrectionConfig, CorrectionResult, GuidancePredictor


def add_parser(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "complete", help="remove wrong depth and complete a depth map (files, a .bag or a folder of frames)",
        description="Predict surface normals and depth boundaries from the colour image (shipped networks), "
                    "remove wrong depth (boundaries, normal disagreement, speckle; thesis III.4) and complete "
                    "the depth by global optimisation (Zhang & Funkhouser). Input: one frame as files "
                    "(--color --depth --intrinsics), a RealSense recording (--bag) or a folder of frame "
                    "folders (--data).")
    src = p.add_argument_group("input (one of: files, --bag, --data)")
    src.add_argument("--color", type=Path, help="colour image (PNG/JPEG), aligned with the depth")
    src.add_argument("--depth", type=Path, help="raw depth: 16-bit PNG (see --depth-scale), EXR or .npy (metres)")
    src.add_argument("--intrinsics", type=Path,
                     help='camera JSON {"width","height","fx","fy","cx","cy"} (Open3D and RealSense ppx/ppy '
                          'layouts too) or YAML; with --data: used for frame folders without their own')
    src.add_argument("--depth-scale", type=float, default=0.001, metavar="M",
                     help="metres per unit of a 16-bit depth PNG (default 0.001 = millimetres)")
    src.add_argument("--bag", type=Path, help="RealSense recording (.bag): depth aligned to colour, scale and "
                                              "intrinsics from the file")
    src.add_argument("--frame", type=int, default=None, metavar="N",
                     help="--bag: frame index to correct (0 = first depth+colour pair, warm-up counted; "
                          "default: the first frame after the warm-up)")
    src.add_argument("--all", action="store_true", help="--bag: correct every frame after the warm-up, into "
                                                        "OUT/frame_NNNNNN/")
    src.add_argument("--warmup-frames", type=int, default=0, metavar="K",
                     help="--bag: skip the first K frames (auto-exposure settling; the thesis used 20)")
    src.add_argument("--temporal-filter", action="store_true",
                     help="--bag: librealsense's temporal filter over the frames in order (static scenes)")
    data = src.add_argument(
        "--data", type=Path, metavar="DIR",
        help="batch: every sub-folder of DIR holding a colour image, a raw depth and intrinsics (color.png|jpg, "
             "raw_depth.png|depth_raw.png|depth.png|depth.npy, camera.json|intrinsics.json: a dataset of specdepth "
             "generate --sensor or a folder of specdepth capture); results in OUT/<sub-folder>/, finished frames are "
             "skipped on a rerun")
    deprecated(src, data, "--frames")
    add_correction_options(p, overrides=True)
    p.add_argument("--scale-intrinsics", action="store_true",
                   help="rescale intrinsics given for another resolution to the depth's")
    p.add_argument("-o", "--output", type=Path, required=True, help="output folder")
    p.set_defaults(run=run)


def add_correction_options(p: argparse.ArgumentParser, overrides: bool = False) -> None:
    """The networks', removal and optimisation options (shared by complete and capture);
    ``overrides`` adds --normals/--boundaries."""
    net = p.add_argument_group("normals and boundaries")
    if overrides:
        net.add_argument("--normals", type=Path, default=None,
                         help="use these surface normals (H,W,3 EXR or .npy, OpenCV camera frame, towards the "
                              "camera) instead of the network's")
        net.add_argument("--boundaries", type=Path, default=None,
                         help="use this depth-boundary probability (H,W PNG or .npy, 1 = boundary) instead of the "
                              "network's")
    add_network_options(net)
    rem = p.add_argument_group("wrong-depth removal")
    rem.add_argument("--removal", choices=REMOVAL_CHOICES, default="learned",
                     help="learned (default): weight each raw pixel and each normal by the networks' confidences "
                          "(reliability, transparent mask, normal confidence) instead of removing any; thesis: the "
                          "thesis's yes/no removal (steps (a)-(c) below); none: complete the raw depth as it is")
    rem.add_argument("--no-cleanup", action="store_true", help="the same as --removal none")
    rem.add_argument("--no-island-fill", action="store_true",
                     help="leave regions that no raw depth reaches to the energy (which shrinks them towards 0 m) "
                          "instead of filling them from the completion without boundaries")
    rem.add_argument("--no-boundary-removal", action="store_true", help="--removal thesis: skip step (a), depth on boundaries")
    rem.add_argument("--no-normal-removal", action="store_true",
                     help="skip removal step (b), normal disagreement, also with normals given by --normals")
    rem.add_argument("--normal-removal-on-predicted", action="store_true",
                     help="run step (b) on the network's normals too (the thesis's pipeline; off by default: "
                          "on our validation scenes it removed more correct depth than wrong, see README)")
    rem.add_argument("--no-opening", action="store_true", help="skip removal step (c): morphological opening")
    rem.add_argument("--boundary-threshold", type=float, default=None, metavar="P",
                     help="boundary probability threshold for removal (default: the network's own, from its model card; "
                          "Otsu's threshold of the map when it has none)")
    rem.add_argument("--max-normal-angle", type=float, default=30.0, metavar="DEG",
                     help="remove depth whose normal differs from the given one by more than this (default 30)")
    rem.add_argument("--opening-size", type=int, default=5, metavar="PX",
                     help="disc diameter of the opening (default 5)")
    opt = p.add_argument_group("global optimisation")
    opt.add_argument("--lambda-data", type=float, default=1000.0, help="data weight lambda_D (default 1000)")
    opt.add_argument("--lambda-smooth", type=float, default=0.001, help="smoothness weight lambda_S (default 0.001)")
    opt.add_argument("--lambda-normal", type=float, default=1.0, help="normal weight lambda_N (default 1)")
    opt.add_argument("--solver", default="multigrid", metavar="NAME",
                     help="multigrid (fast, default) or direct (exact sparse LU, slow)")
    opt.add_argument("--tolerance", type=float, default=1e-8, metavar="T",
                     help="multigrid stop: relative diagonally scaled residual (default 1e-8; 1e-7 was at most "
                          "0.06 mm from the exact minimiser in our tests and took 2-4 fewer iterations)")


def add_network_options(p: argparse.ArgumentParser | argparse._ArgumentGroup, weights: bool = True) -> None:
    """--weights and --network-scale (with ``weights``) and --threads: which networks predict the
    normals and boundaries, and how (complete, capture, evaluate, demo)."""
    if weights:
        p.add_argument("--weights", type=Path, default=None,
                       help="network weights (.safetensors or .onnx with its .json card; default: the shipped "
                            "joint network, specdepth/nets/weights/)")
        p.add_argument("--network-scale", default="matched", metavar="S",
                       help="resize the colour before the network: 'matched' (to the training camera's focal "
                            "length; default), 'full' (as is) or a factor")
    p.add_argument("--threads", type=int, default=None, help="CPU threads for the network (default: all)")


def config_from_args(args: argparse.Namespace) -> CorrectionConfig:
    from specdepth.depth.cleanup import CleanupConfig
    from specdepth.depth.complete import METHODS
    from specdepth.depth.energy import CompletionWeights
    from specdepth.pipeline import CorrectionConfig

    if args.solver not in METHODS:
        raise InputError(f"--solver must be one of {', '.join(METHODS)}, got {args.solver!r}")
    try:
        cleanup = CleanupConfig(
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
    if args.no_cleanup and args.removal not in ("learned", "none"):
        raise InputError(f"--no-cleanup means --removal none; it contradicts --removal {args.removal}")
    removal = "none" if args.no_cleanup else args.removal
    return CorrectionConfig(removal=removal, cleanup=cleanup, weights=weights, solver=args.solver,
                            tolerance=args.tolerance, normals_step_on_predicted=args.normal_removal_on_predicted,
                            fill_unanchored=not args.no_island_fill)


def network_scale_arg(text: str) -> str | float:
    if text in ("matched", "full"):
        return text
    try:
        return float(text)
    except ValueError:
        raise InputError(f"--network-scale must be 'matched', 'full' or a number, got {text!r}") from None


def correct_and_write(color: np.ndarray, depth: np.ndarray, intrinsics: Intrinsics, out_dir: Path,
                      config: CorrectionConfig, predictor: GuidancePredictor | None, report: dict,
                      normals: np.ndarray | None = None, boundaries: np.ndarray | None = None,
                      truth: np.ndarray | None = None, source: object = "the depth", quiet: bool = False) -> dict:
    """Correct one frame already in memory and write its output folder; returns the report.

    color uint8 (H, W, 3) RGB aligned with depth (H, W) metres; ``report`` holds what the caller
    knows about the inputs and is completed here (:meth:`CorrectionResult.report`, coverage).
    """
    from specdepth.cli.console import stage
    from specdepth.pipeline import correct_frame

    message = f"correcting {depth.shape[1]}x{depth.shape[0]} depth ({config.solver} solver)"
    with stage(message) if not quiet else nullcontext():
        try:
            result = correct_frame(color, depth, intrinsics, config, predictor, normals, boundaries)
        except ValueError as err:
            raise InputError(f"{source}: {err}") from None
    return write_corrected(result, color, depth, intrinsics, out_dir, report, truth, quiet)


def write_corrected(result: CorrectionResult, color: np.ndarray, depth: np.ndarray, intrinsics: Intrinsics,
                    out_dir: Path, report: dict, truth: np.ndarray | None = None, quiet: bool = False) -> dict:
    """Write the output folder of a corrected frame (``result`` of :func:`specdepth.pipeline.correct_frame`
    on ``depth``); returns the report as written."""
    from specdepth import __version__
    from specdepth.cli.console import stage
    from specdepth.pipeline.outputs import write_frame_outputs

    record = result.report()
    report = {"specdepth_version": __version__, **report,
              "size": {"width": depth.shape[1], "height": depth.shape[0]}, "intrinsics": intrinsics.to_dict(),
              **record, "timings": {**record["timings"], **report.get("timings", {})}}
    with stage("writing outputs") if not quiet else nullcontext():  # the report is the last file written
        return write_frame_outputs(out_dir, color, depth, result, intrinsics, report, truth=truth)


def read_files(files: dict[str, Path], out_dir: Path, depth_scale: float = 0.001, scale_intrinsics: bool = False,
               quiet: bool = False) -> tuple[np.ndarray, np.ndarray, Intrinsics, np.ndarray | None, np.ndarray | None,
                                             dict]:
    """Check the output folder and read one frame's files (``files``: color, depth, intrinsics
    and optionally normals, boundaries; each checked, InputError naming the file): (colour,
    depth, intrinsics, normals or None, boundaries or None, report inputs)."""
    from specdepth.io.intrinsics import load_intrinsics
    from specdepth.cli.checks import check_has_depth, check_same_size, matching_intrinsics, prepare_output_dir
    from specdepth.cli.console import stage
    from specdepth.io import read_boundaries, read_color, read_depth, read_normals
    from specdepth.pipeline.outputs import OUTPUT_FILES

    if not depth_scale > 0:
        raise InputError(f"--depth-scale must be positive, got {depth_scale}")
    prepare_output_dir(out_dir, list(files.values()), OUTPUT_FILES)
    t0 = time.perf_counter()
    with stage("reading inputs") if not quiet else nullcontext():
        depth = read_depth(files["depth"], depth_scale)
        color = read_color(files["color"])
        check_same_size(depth.shape, files["depth"], color.shape, files["color"])
        normals = boundaries = None
        if "normals" in files:
            normals = read_normals(files["normals"])
            check_same_size(depth.shape, files["depth"], normals.shape, files["normals"])
        if "boundaries" in files:
            boundaries = read_boundaries(files["boundaries"])
            check_same_size(depth.shape, files["depth"], boundaries.shape, files["boundaries"])
        intrinsics = matching_intrinsics(load_intrinsics(files["intrinsics"]), depth.shape, files["intrinsics"],
                                         scale_intrinsics)
        check_has_depth(depth, files["depth"])
    report = {"inputs": {name: str(p) for name, p in files.items()}, "depth_scale_m_per_unit": depth_scale,
              "timings": {"read_inputs": round(time.perf_counter() - t0, 4)}}
    return color, depth, intrinsics, normals, boundaries, report


def compile_kernels() -> None:
    """Load the depth solver's compiled kernels before the first frame; when numba's cache holds
    none (an install without its compile step) compile them, saying so once."""
    from specdepth.cli.console import stage
    from specdepth.depth import _kernels

    if _kernels.cached():
        _kernels.warm_up()
        return
    with stage("compiling the depth solver's kernels (once: later runs load them from numba's cache)"):
        _kernels.warm_up()


def load_guidance(weights: Path | None = None, scale: str | float = "matched",
                  threads: int | None = None) -> GuidancePredictor:
    """The networks (their heads are checked from the model card before: ``check_card_heads``)."""
    from specdepth.cli.console import stage
    from specdepth.pipeline import GuidancePredictor

    with stage(f"loading the networks ({(weights or 'shipped weights')})"):
        return GuidancePredictor(weights, scale=scale, threads=threads)


def print_summary(report: dict, out_dir: Path) -> None:
    from specdepth.cli.console import console
    from specdepth.pipeline.outputs import OUTPUT_FILES

    removal = report["removal"]
    if removal and removal["kind"] == "thesis":
        counts = ", ".join(f"{k} {v}" for k, v in removal["pixels_removed"].items())
        console.print(f"removed pixels: {counts}")
    elif removal:
        console.print(f"learned removal: {removal['pixels_dropped']} raw pixels dropped "
                      f"({removal['pixels_transparent']} pixels predicted transparent); mean data confidence of "
                      f"the raw depth kept {removal['mean_data_confidence_on_kept']}")
    if removal and removal.get("skipped"):
            console.print("[yellow]the removal would have left no depth: the raw depth was completed as it is[/yellow]")
    s = report["solver"]
    t = report["timings"]
    console.print(f"solver: {s['method']}, {s['iterations']} iterations, {s['seconds']:.3f} s; "
                  f"coverage raw {100 * report['coverage']['raw']:.1f}% -> completed "
                  f"{100 * report['coverage']['completed']:.1f}%")
    console.print("wall time: " + ", ".join(f"{k} {t[k]:.3f} s" for k in ("networks", "removal", "optimisation",
                                                                         "total") if k in t))
    if s.get("unanchored_pixels") and s.get("unanchored_filled"):
        console.print(f"{s['unanchored_pixels']} pixels lie in regions no observed depth reaches (outlined by "
                      "boundaries, no raw depth inside): filled from the completion without boundaries")
    elif s.get("unanchored_pixels"):
        console.print(f"[yellow]warning:[/yellow] {s['unanchored_pixels']} pixels lie in regions no observed depth "
                      "reaches (outlined by boundaries, no raw depth inside): their depth rests on the weak "
                      "smoothness term only and may be far off")
    console.print(f"outputs in [bold]{out_dir}[/bold]: " + ", ".join(OUTPUT_FILES))


def _input_mode(args: argparse.Namespace) -> str:
    files = args.color is not None or args.depth is not None
    modes = [name for name, given in (("files", files), ("bag", args.bag is not None),
                                      ("frames", args.data is not None)) if given]
    if len(modes) != 1:
        raise InputError("give one input: --color/--depth/--intrinsics, or --bag FILE, or --data DIR")
    mode = modes[0]
    if mode == "files" and (args.color is None or args.depth is None or args.intrinsics is None):
        raise InputError("one frame from files needs --color, --depth and --intrinsics")
    if mode != "bag" and (args.frame is not None or args.all or args.warmup_frames or args.temporal_filter):
        raise InputError("--frame, --all, --warmup-frames and --temporal-filter go with --bag")
    if mode == "bag" and args.frame is not None and args.all:
        raise InputError("give --frame N or --all, not both")
    if mode != "files" and (args.normals is not None or args.boundaries is not None):
        raise InputError("--normals/--boundaries go with one frame from files (--color/--depth/--intrinsics)")
    if args.warmup_frames < 0:
        raise InputError(f"--warmup-frames must be >= 0, got {args.warmup_frames}")
    return mode


def run(args: argparse.Namespace) -> int:
    """Every input is checked (files read, the .bag opened, the frame folders listed) before the
    networks load."""
    from specdepth.pipeline.guidance import check_card_heads

    mode = _input_mode(args)
    config = config_from_args(args)
    scale = network_scale_arg(args.network_scale)
    check_card_heads(args.weights, config.needed_heads(), f"--removal {config.removal}")
    if mode == "bag":
        return run_bag(args, config, scale)
    if mode == "frames":
        return run_frames(args, config, scale)
    files = {name: getattr(args, name) for name in ("color", "depth", "intrinsics", "normals", "boundaries")
             if getattr(args, name) is not None}  # normals / boundaries not given: predicted
    color, depth, intrinsics, normals, boundaries, report = read_files(files, args.output, args.depth_scale,
                                                                       args.scale_intrinsics)
    compile_kernels()
    given = normals is not None and boundaries is not None
    predictor = None if given and not config.needed_heads() else load_guidance(args.weights, scale, args.threads)
    report = correct_and_write(color, depth, intrinsics, args.output, config, predictor, report, normals, boundaries,
                               source=files["depth"])
    print_summary(report, args.output)
    return 0


def run_bag(args: argparse.Namespace, config: CorrectionConfig, scale: str | float) -> int:
    from specdepth.cli.checks import check_has_depth, prepare_output_dir
    from specdepth.cli.console import console, stage
    from specdepth.io.realsense import read_bag
    from specdepth.io.jsonfile import write_json
    from specdepth.pipeline.outputs import OUTPUT_FILES

    require_extra("realsense", "reading a .bag")
    frames = None if args.all else ([args.frame] if args.frame is not None else 1)
    out = prepare_output_dir(args.output, [args.bag], OUTPUT_FILES)
    reports = []
    with stage(f"opening {args.bag}"):
        recording = read_bag(args.bag, frames=frames, temporal_filter=args.temporal_filter,
                             warmup_frames=args.warmup_frames)
    with recording:
        compile_kernels()
        predictor = load_guidance(args.weights, scale, args.threads)
        for frame in recording:
            frame_dir = prepare_output_dir(out / f"frame_{frame.index:06d}", [], ()) if args.all else out
            check_has_depth(frame.depth, f"{args.bag} frame {frame.index}")
            report = {"inputs": {"bag": str(args.bag), "frame": frame.index, "timestamp_ms": frame.timestamp_ms,
                                 "warmup_frames": args.warmup_frames, "temporal_filter": args.temporal_filter,
                                 "aligned_to": "color"},
                      "depth_scale_m_per_unit": frame.depth_scale}
            report = correct_and_write(frame.color, frame.depth, frame.intrinsics, frame_dir, config, predictor,
                                       report, source=f"{args.bag} frame {frame.index}", quiet=args.all)
            reports.append(report)
            if args.all:
                t = report["timings"]
                console.print(f"frame {frame.index}: coverage {100 * report['coverage']['raw']:.1f}% -> "
                              f"{100 * report['coverage']['completed']:.1f}%, {t['total']:.3f} s")
    if not reports:
        raise InputError(f"{args.bag}: no depth + colour frame after {args.warmup_frames} warm-up frames")
    if args.all:
        write_json(out / "summary.json", {"frames": [r["inputs"]["frame"] for r in reports],
                                          "reports": [str(out / f"frame_{r['inputs']['frame']:06d}" / "report.json")
                                                      for r in reports]})
        console.print(f"{len(reports)} frames corrected into [bold]{out}[/bold]")
    else:
        print_summary(reports[0], out)
    return 0


def run_frames(args: argparse.Namespace, config: CorrectionConfig, scale: str | float) -> int:
    from specdepth.cli.checks import prepare_output_dir
    from specdepth.cli.console import console, progress_bar
    from specdepth.cli.frame_sources import frame_folders, read_folder_frame
    from specdepth.io.jsonfile import write_json
    from specdepth.pipeline.outputs import OUTPUT_FILES

    folders = frame_folders(args.data, args.intrinsics)
    out = prepare_output_dir(args.output, [], ())
    if out.resolve() == args.data.resolve():
        raise InputError(f"{out}: the output folder is the input folder; choose another -o")
    todo = [f for f in folders if not _finished(out / f.name, f)]
    console.print(f"{len(folders)} frames in {args.data}; {len(folders) - len(todo)} already done")
    if todo:
        compile_kernels()
    predictor = load_guidance(args.weights, scale, args.threads) if todo else None
    with progress_bar(len(todo), "correcting frames") as advance:
        for folder in todo:
            frame_out = prepare_output_dir(out / folder.name, folder.paths(), OUTPUT_FILES)
            color, depth, intrinsics, report = read_folder_frame(folder, args.depth_scale, args.scale_intrinsics)
            correct_and_write(color, depth, intrinsics, frame_out, config, predictor, report,
                              source=folder.depth, quiet=True)
            advance()
    summary = _batch_summary(out, folders)
    write_json(out / "summary.json", summary)
    console.print(f"{len(folders)} frames in [bold]{out}[/bold]; mean total "
                  f"{summary['mean_seconds']['total']:.3f} s per frame (networks "
                  f"{summary['mean_seconds']['networks']:.3f}, optimisation "
                  f"{summary['mean_seconds']['optimisation']:.3f}); coverage raw "
                  f"{100 * summary['mean_coverage']['raw']:.1f}% -> {100 * summary['mean_coverage']['completed']:.1f}%")
    return 0


def _finished(frame_out: Path, folder: FrameFolder) -> bool:
    """A frame counts as done when its report (the last file written) names the same inputs."""
    from specdepth.io.jsonfile import read_json

    report_path = frame_out / "report.json"
    if not report_path.is_file():
        return False
    try:
        report = read_json(report_path, "a specdepth report")
    except InputError:
        return False
    return report.get("inputs", {}).get("depth") == str(folder.depth)


def _batch_summary(out: Path, folders: list[FrameFolder]) -> dict:
    import numpy as np

    from specdepth.io.jsonfile import read_json

    reports = [read_json(out / f.name / "report.json", "a specdepth report") for f in folders]
    stages = ("networks", "removal", "optimisation", "total")
    return {"frames": [f.name for f in folders],
            "mean_seconds": {s: float(np.mean([r["timings"].get(s, 0.0) for r in reports])) for s in stages},
            "mean_coverage": {k: float(np.mean([r["coverage"][k] for r in reports])) for k in ("raw", "completed")}}
