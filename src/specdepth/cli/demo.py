"""``specdepth demo``: the whole correction on the bundled example frames, measured against truth.

The example (``specdepth/data/demo/``, 752 KB) is three frames of ``specdepth generate --camera
d435_424x240 --sensor stereo --samples 32 --seed 900`` (samples 0, 2, 3): Blender renders of
objects on a table, the simulated D435 raw depth (holes and wrong depth on shiny objects) and the
ground truth. Each frame runs the shipped networks, the removal and the optimisation exactly as
``specdepth complete`` does; the metrics put the result beside the raw depth, OpenCV's Telea
inpainting, Zhang & Funkhouser's optimisation without removal and the thesis's removal (the same
guidance: the networks run once per frame).
"""

from __future__ import annotations

import argparse
from pathlib import Path

from specdepth.cli.complete import add_network_options

DEMO_DATA = Path(__file__).resolve().parents[1] / "data" / "demo"
METHODS = (("raw", "raw D435"), ("telea", "Telea inpainting"), ("zhang_funkhouser", "Zhang & Funkhouser"),
           ("thesis", "thesis removal"), ("completed", "specdepth"))


def add_parser(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("demo", help="run the correction on the bundled example frames and measure it",
                       description="Correct the three bundled synthetic D435 frames (networks, removal, "
                                   "optimisation) into OUT/<frame>/, write OUT/demo_comparison.png (colour | raw | "
                                   "cleaned | completed | ground truth per frame) and OUT/metrics.json, and print "
                                   "the error against the truth beside the baselines.")
    p.add_argument("-o", "--output", type=Path, default=Path("demo_output"), help="output folder (default demo_output)")
    add_network_options(p, weights=False)
    p.set_defaults(run=run)


def stack_figures(paths: list[Path], out: Path) -> None:
    """The per-frame comparison PNGs one above the other (padded white to the widest)."""
    import cv2

    from specdepth.io.atomic import atomic_write

    images = [cv2.imread(str(p), cv2.IMREAD_COLOR) for p in paths]
    width = max(im.shape[1] for im in images)
    rows = [cv2.copyMakeBorder(im, 0, 0, 0, width - im.shape[1], cv2.BORDER_CONSTANT, value=(255, 255, 255))
            for im in images]
    with atomic_write(out) as tmp:
        if not cv2.imwrite(str(tmp), cv2.vconcat(rows)):
            raise OSError(f"{out}: could not write the figure")


def mean_metrics(per_frame: list[dict]) -> dict:
    """method -> region -> metric: the mean over frames (NaN-free frames only)."""
    import numpy as np

    from specdepth.eval.datasets import REGIONS

    out: dict = {}
    for method, _ in METHODS:
        out[method] = {}
        for region in REGIONS:
            rows = [f[method][region] for f in per_frame]
            out[method][region] = {k: float(np.nanmean([r[k] for r in rows])) if any(np.isfinite(r[k]) for r in rows)
                                   else float("nan") for k in rows[0]}
    return out


def run(args: argparse.Namespace) -> int:
    from specdepth.cli.checks import prepare_output_dir
    from dataclasses import replace

    from specdepth.cli.complete import compile_kernels, load_guidance, write_corrected
    from specdepth.cli.console import console, progress_bar
    from specdepth.eval.baselines import telea_fill
    from specdepth.eval.datasets import generator_sources
    from specdepth.eval.runner import region_metrics
    from specdepth.io import read_depth
    from specdepth.io.jsonfile import write_json
    from specdepth.pipeline import CorrectionConfig, correct_depth, correct_frame
    from specdepth.pipeline.guidance import check_card_heads

    out = prepare_output_dir(args.output, [], ())
    sources = generator_sources(DEMO_DATA, dataset="demo")
    compile_kernels()
    config = CorrectionConfig()
    check_card_heads(None, config.needed_heads(), f"--removal {config.removal}")
    predictor = load_guidance(threads=args.threads)
    per_frame, figures = [], []
    with progress_bar(len(sources), "correcting the example frames") as advance:
        for source in sources:
            frame = source.load()
            frame_out = prepare_output_dir(out / frame.name, [], ())
            report = {"inputs": {"demo_frame": str(DEMO_DATA / frame.name)}, "depth_scale_m_per_unit": 0.001}
            result = correct_frame(frame.color, frame.raw, frame.intrinsics, config, predictor)
            report = write_corrected(result, frame.color, frame.raw, frame.intrinsics, frame_out, report,
                                     truth=frame.truth, quiet=True)
            completed = read_depth(frame_out / "depth_completed.npy")
            # The same guidance for the other rows (the networks ran once): only the removal differs.
            others = {key: correct_depth(frame.raw, result.normals, result.boundaries, frame.intrinsics,
                                         replace(result.config, removal=removal)).completed
                      for key, removal in (("zhang_funkhouser", "none"), ("thesis", "thesis"))}
            maps = {"raw": frame.raw, "telea": telea_fill(frame.raw), **others, "completed": completed}
            per_frame.append({m: region_metrics(maps[m], frame, sparse=(m == "raw")) for m, _ in METHODS})
            per_frame[-1]["timings"] = report["timings"]
            figures.append(frame_out / "comparison.png")
            advance()
    stack_figures(figures, out / "demo_comparison.png")
    metrics = {"frames": [s.name for s in sources], "mean_over_frames": mean_metrics(per_frame),
               "per_frame": per_frame}
    write_json(out / "metrics.json", metrics)
    print_table(metrics["mean_over_frames"], per_frame)
    console.print(f"figure: [bold]{out / 'demo_comparison.png'}[/bold]; per frame: {out}/<frame>/; "
                  f"metrics: {out / 'metrics.json'}")
    return 0


def print_table(mean: dict, per_frame: list[dict]) -> None:
    import numpy as np

    from specdepth.cli.console import console
    from specdepth.eval.datasets import REGIONS

    console.print("RMSE against ground truth, mm, mean over the 3 frames (raw: on its valid pixels); kept: of the "
                  "object pixels whose raw depth was right (within 10 mm), the share still within 5 mm of it:")
    console.print(f"  {'method':<20}" + "".join(f"{r:>12}" for r in REGIONS) + f"{'coverage':>10}{'kept':>8}")
    for method, label in METHODS:
        cells = "".join(f"{1000 * mean[method][r]['rmse']:>12.1f}" if np.isfinite(mean[method][r]["rmse"])
                        else f"{'–':>12}" for r in REGIONS)
        right = sum(f[method]["objects"]["raw_right"] for f in per_frame)
        kept = sum(f[method]["objects"]["raw_kept"] for f in per_frame)
        console.print(f"  {label:<20}{cells}{100 * mean[method]['all']['coverage']:>9.1f}%"
                      f"{100 * kept / max(right, 1):>7.1f}%")
    totals = [f["timings"]["total"] for f in per_frame]
    console.print(f"wall time per frame: {np.mean(totals):.3f} s (networks "
                  f"{np.mean([f['timings']['networks'] for f in per_frame]):.3f} s, optimisation "
                  f"{np.mean([f['timings']['optimisation'] for f in per_frame]):.3f} s)")
