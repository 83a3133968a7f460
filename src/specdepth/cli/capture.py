"""``specdepth capture``: save RGB-D frames from a connected RealSense camera, optionally corrected."""

from __future__ import annotations

import argparse
from pathlib import Path

from specdepth.cli.complete import add_correction_options
from specdepth.cli.options import deprecated
from specdepth.extras import require_extra
from specdepth.errors import InputError

FRAME_FILES = ("color.png", "depth_raw.png", "intrinsics.json")
PNG_DEPTH_SCALE = 0.001  # saved raw depth is millimetres, whatever the camera's depth unit


def add_parser(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "capture", help="save (and optionally correct) frames from a connected RealSense camera",
        description="Stream depth and colour from a RealSense camera, align depth to colour, skip the warm-up "
                    "frames and save each frame as OUT/frame_NNNNNN/{color.png, depth_raw.png (uint16 mm), "
                    "intrinsics.json}, a folder `specdepth complete --data OUT` reads. With --correct each "
                    "frame is also corrected into its folder.")
    p.add_argument("-o", "--output", type=Path, required=True, help="output folder")
    count = p.add_argument("--count", type=int, default=10, metavar="N", help="frames to save (default 10)")
    deprecated(p, count, "--frames")
    p.add_argument("--warmup-frames", type=int, default=30, metavar="K",
                   help="frames to skip first while auto-exposure settles (default 30; the thesis skipped 20)")
    p.add_argument("--width", type=int, default=848, help="stream width (default 848, the D435's best depth mode)")
    p.add_argument("--height", type=int, default=480, help="stream height (default 480)")
    p.add_argument("--fps", type=int, default=30, help="frame rate (default 30)")
    p.add_argument("--serial", default=None, help="camera serial number, when several are connected")
    p.add_argument("--temporal-filter", action="store_true",
                   help="librealsense's temporal filter (static scenes: steadier depth, fewer holes)")
    p.add_argument("--from-bag", type=Path, default=None, metavar="FILE",
                   help="play this recording through the camera pipeline instead of a camera (for trying it out)")
    p.add_argument("--correct", action="store_true", help="also correct every frame (as specdepth complete)")
    add_correction_options(p)
    p.set_defaults(run=run)


def run(args: argparse.Namespace) -> int:
    if args.count < 1:
        raise InputError(f"--count must be >= 1, got {args.count}")
    if args.warmup_frames < 0:
        raise InputError(f"--warmup-frames must be >= 0, got {args.warmup_frames}")
    require_extra("realsense", "specdepth capture")
    from specdepth.io.intrinsics import save_intrinsics
    from specdepth.cli.checks import check_has_depth, prepare_output_dir
    from specdepth.cli.complete import compile_kernels, config_from_args, correct_and_write, load_guidance, \
        network_scale_arg
    from specdepth.cli.console import console, progress_bar
    from specdepth.io import write_color, write_depth_png
    from specdepth.io.capture import open_camera
    from specdepth.io.realsense import frames_from_pipeline
    from specdepth.io.jsonfile import write_json

    config = config_from_args(args) if args.correct else None
    scale = network_scale_arg(args.network_scale)
    if config is not None:
        from specdepth.pipeline.guidance import check_card_heads

        check_card_heads(args.weights, config.needed_heads(), f"--removal {config.removal}")
    if args.from_bag is not None and not args.from_bag.is_file():
        raise InputError(f"{args.from_bag}: file not found; expected a RealSense recording (.bag)")
    out = prepare_output_dir(args.output, [p for p in [args.from_bag] if p], ())
    if config is not None:
        compile_kernels()
    predictor = load_guidance(args.weights, scale, args.threads) if args.correct else None
    saved = []
    with open_camera(args.width, args.height, args.fps, args.serial, args.from_bag) as (pipeline, profile):
        source = str(args.from_bag) if args.from_bag else "RealSense camera"
        frames = frames_from_pipeline(pipeline, profile, frames=args.count, temporal_filter=args.temporal_filter,
                                      warmup_frames=args.warmup_frames, source=source)
        with progress_bar(args.count, "capturing frames") as advance:
            for frame in frames:
                frame_dir = prepare_output_dir(out / f"frame_{frame.index:06d}", [], ())
                write_color(frame_dir / "color.png", frame.color)
                write_depth_png(frame_dir / "depth_raw.png", frame.depth, PNG_DEPTH_SCALE)
                save_intrinsics(frame.intrinsics, frame_dir / "intrinsics.json")
                if config is not None:
                    check_has_depth(frame.depth, frame_dir / "depth_raw.png")
                    report = {"inputs": {"source": source, "frame": frame.index, "timestamp_ms": frame.timestamp_ms,
                                         "depth": str(frame_dir / "depth_raw.png")},
                              "depth_scale_m_per_unit": frame.depth_scale}
                    correct_and_write(frame.color, frame.depth, frame.intrinsics, frame_dir, config, predictor,
                                      report, source=f"{source} frame {frame.index}", quiet=True)
                saved.append({"frame": frame.index, "timestamp_ms": frame.timestamp_ms, "folder": frame_dir.name})
                advance()
    if not saved:
        raise InputError(f"{source}: no depth + colour frame arrived after {args.warmup_frames} warm-up frames")
    write_json(out / "capture.json", {"source": source, "width": args.width, "height": args.height, "fps": args.fps,
                                      "warmup_frames": args.warmup_frames, "temporal_filter": args.temporal_filter,
                                      "depth_png_scale_m_per_unit": PNG_DEPTH_SCALE, "frames": saved})
    console.print(f"{len(saved)} frames saved in [bold]{out}[/bold]"
                  + (" and corrected" if config is not None else f"; correct them with specdepth complete --data {out} -o OUT"))
    return 0
