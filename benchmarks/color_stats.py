"""Colour-image statistics of real D435 frames beside simulated datasets (issue 13, item 6).

    python benchmarks/color_stats.py [--realdata DIR] --sim DIR[:LABEL] [DIR[:LABEL] ...]
                                     [--height H] [--stream] [--max-frames N] [--json OUT]

Prints a Markdown table: one row per statistic (:mod:`specdepth.eval.color_stats`), one column
per dataset; noise and sharpness are medians over a dataset's frames, the other statistics means,
and noise-by-brightness bins are pooled over the frames' flat patches. Columns:

- ``cleargrasp_d435`` (real): ``N-transparent-rgb-img.jpg``, 1280x720 JPEG.
- ``ucn_tabletop`` (real): ``*-color.png``, 640x480 PNG.
- ``librealsense_d435_bag`` (real): the colour frame of the .bag (640x480, uncompressed RGB),
  read with :func:`specdepth.io.read_bag` (needs pyrealsense2; skipped with a note without it).
- ``--sim DIR[:LABEL]``: sample folders ``DIR/<index>/color.png`` (the generator's render).
- ``--stream``: each sim dataset once more through
  :func:`specdepth.sensor.color_stream.apply_color_stream` with the default
  :class:`~specdepth.sensor.color_stream.ColorStreamParams`, sample i drawing from
  :func:`~specdepth.sensor.color_stream.color_stream_rng` (the dataset's seed, i).

Noise and edge width are per pixel, so frames are compared at one image height: every frame is
resized to ``--height`` (default: the first sim frame's), keeping its aspect, with area averaging
when shrinking (as the pipeline shrinks real frames for a network) and bilinear when enlarging.
Blockiness is measured before resizing (resizing destroys the 8x8 grid). A missing real folder
skips its column with a note.
"""

from __future__ import annotations

import argparse
import math
import sys
import time
from pathlib import Path

import cv2
import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "src"))  # run from a checkout without installing

from specdepth.errors import InputError  # noqa: E402
from specdepth.eval.color_stats import (  # noqa: E402
    BRIGHTNESS_BINS,
    REPORT_KEYS,
    blockiness,
    color_report,
    flat_patches,
    noise_by_brightness,
)
from specdepth.io import read_color  # noqa: E402
from specdepth.io.jsonfile import read_json, write_json  # noqa: E402
from specdepth.sensor.color_stream import ColorStreamParams, apply_color_stream, color_stream_rng  # noqa: E402


def load_cleargrasp(folder: Path) -> list[tuple[str, np.ndarray]]:
    return [(p.name, read_color(p)) for p in sorted(folder.glob("*-transparent-rgb-img.jpg"))]


def load_ucn(folder: Path) -> list[tuple[str, np.ndarray]]:
    return [(p.name, read_color(p)) for p in sorted(folder.glob("*-color.png"))]


def load_bag(folder: Path) -> list[tuple[str, np.ndarray]]:
    bags = sorted(folder.glob("*.bag"))
    if not bags:
        raise InputError(f"{folder}: no .bag file")
    from specdepth.io import read_bag

    with read_bag(bags[0], align_to_color=False) as frames:
        return [(f"{bags[0].name}#{f.index}", f.color) for f in frames]


def load_sim(folder: Path) -> list[tuple[str, np.ndarray]]:
    return [(p.parent.name, read_color(p)) for p in sorted(folder.glob("*/color.png"))]


def dataset_seed(folder: Path) -> int:
    """The dataset's seed from ``dataset.json`` (``settings.seed``; 0 when absent)."""
    path = folder / "dataset.json"
    info = read_json(path, "the generator's dataset.json") if path.is_file() else {}
    return int(info.get("settings", {}).get("seed", 0))


def streamed(frames: list[tuple[str, np.ndarray]], seed: int) -> list[tuple[str, np.ndarray]]:
    """Sim frames (named by their 6-digit index) through the default colour stream."""
    params = ColorStreamParams()
    return [(name, apply_color_stream(im, color_stream_rng(seed, int(name) if name.isdigit() else i), params))
            for i, (name, im) in enumerate(frames)]


def resize_to_height(image: np.ndarray, height: int) -> np.ndarray:
    """uint8 (H, W, 3) -> uint8 (height, round(W · height / H), 3); area when shrinking."""
    h, w = image.shape[:2]
    if h == height:
        return image
    width = max(1, int(round(w * height / h)))
    return cv2.resize(image, (width, height), interpolation=cv2.INTER_AREA if height < h else cv2.INTER_LINEAR)


#: Statistics summarised by their median over frames (one textured or blown-out frame would
#: dominate a mean); the others by their mean.
MEDIAN_KEYS = ("noise_r", "noise_g", "noise_b", "noise_2x", "noise_4x", "edge_width_px", "sharpest_edge_width_px",
               "edge_overshoot")


def dataset_stats(frames: list[tuple[str, np.ndarray]], height: int) -> dict:
    """:func:`color_report` at ``height`` (blockiness at native size) summarised over frames
    (median or mean, :data:`MEDIAN_KEYS`), and the noise-by-brightness curve pooled over every
    frame's flat patches. NaN statistics of a frame are left out."""
    reports, patches = [], []
    for _, image in frames:
        small = resize_to_height(image, height)
        r = color_report(small)
        r["blockiness"] = blockiness(image)
        reports.append(r)
        patches.append(flat_patches(small))
    agg = {}
    for k in REPORT_KEYS:
        values = [r[k] for r in reports if math.isfinite(r[k])]
        agg[k] = float((np.median if k in MEDIAN_KEYS else np.mean)(values)) if values else math.nan
    agg["edges"] = float(sum(r["edges"] for r in reports))
    agg["noise_by_brightness"] = noise_by_brightness(patches).tolist()
    agg["frames"] = len(frames)
    agg["native_size"] = sorted({f"{im.shape[1]}x{im.shape[0]}" for _, im in frames})
    return agg


_ROWS = (
    ("noise σ R / G / B (levels)", ("noise_r", "noise_g", "noise_b"), 2, 1.0),
    ("noise σ of 2x2 / 4x4 block means (levels; white: ½, ¼ of full)", ("noise_2x", "noise_4x"), 2, 1.0),
    ("edge 10–90 % width, median (px)", ("edge_width_px",), 2, 1.0),
    ("edge 10–90 % width, sharpest 10 % (px)", ("sharpest_edge_width_px",), 2, 1.0),
    ("edge overshoot (% of step)", ("edge_overshoot",), 1, 100.0),
    ("edges measured", ("edges",), 0, 1.0),
    ("JPEG blockiness (1 = none; native size)", ("blockiness",), 3, 1.0),
    ("grey world R/G, B/G", ("wb_r_over_g", "wb_b_over_g"), 3, 1.0),
    ("mean luma (levels)", ("mean_luma",), 1, 1.0),
    ("luma std (levels)", ("luma_std",), 1, 1.0),
    ("% pixels clipped at 255 / at 0", ("clipped_high_fraction", "clipped_low_fraction"), 2, 100.0),
    ("mean HSV saturation", ("saturation",), 3, 1.0),
)


def _fmt(x: float, digits: int, scale: float = 1.0) -> str:
    return "—" if x is None or not math.isfinite(x) else f"{x * scale:.{digits}f}"


def markdown(aggs: dict[str, dict], height: int) -> str:
    cols = list(aggs.values())
    lines = ["| statistic | " + " | ".join(aggs) + " |", "|---|" + "---|" * len(aggs)]
    sizes = [f"{a['frames']} ({', '.join(a['native_size'])})" for a in cols]
    lines.append("| frames (native size) | " + " | ".join(sizes) + " |")
    for name, keys, digits, scale in _ROWS:
        cells = [" / ".join(_fmt(a[k], digits, scale) for k in keys) for a in cols]
        lines.append(f"| {name} | " + " | ".join(cells) + " |")
    for i, (lo, hi) in enumerate(zip(BRIGHTNESS_BINS, BRIGHTNESS_BINS[1:])):
        cells = [_fmt(a["noise_by_brightness"][i], 2) for a in cols]
        lines.append(f"| noise σ, luma {lo:g}–{hi:g} (levels) | " + " | ".join(cells) + " |")
    return "\n".join(lines) + f"\n\nAll statistics but blockiness at image height {height} px."


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--realdata", type=Path, default=ROOT.parent / "shared" / "realdata")
    ap.add_argument("--sim", nargs="+", action="extend", default=[], metavar="DIR[:LABEL]")
    ap.add_argument("--height", type=int, default=None,
                    help="compare at this image height (default: the first sim frame's)")
    ap.add_argument("--stream", action="store_true", help="also each sim dataset through apply_color_stream (defaults)")
    ap.add_argument("--max-frames", type=int, default=None, metavar="N", help="at most N frames per dataset")
    ap.add_argument("--json", type=Path, metavar="OUT")
    args = ap.parse_args(argv)

    t0 = time.perf_counter()
    notes: list[str] = []
    loaded: dict[str, list] = {}
    for label, load, folder in (("cleargrasp_d435 (real)", load_cleargrasp, args.realdata / "cleargrasp_d435"),
                                ("ucn_tabletop (real)", load_ucn, args.realdata / "ucn_tabletop"),
                                ("d435 .bag (real)", load_bag, args.realdata / "librealsense_d435_bag")):
        if not folder.is_dir():
            notes.append(f"{label}: skipped ({folder} not found)")
            continue
        try:
            loaded[label] = load(folder)[: args.max_frames]
        except (InputError, OSError) as err:
            notes.append(f"{label}: skipped ({err})")
    for spec in args.sim:
        folder, _, label = spec.partition(":")
        label = f"sim {label or Path(folder).name}"
        frames = load_sim(Path(folder))[: args.max_frames]
        if not frames:
            notes.append(f"{label}: skipped (no */color.png in {folder})")
            continue
        loaded[label] = frames
        if args.stream:
            loaded[f"{label} + stream"] = streamed(frames, dataset_seed(Path(folder)))
    sims = [v for k, v in loaded.items() if k.startswith("sim ")]
    height = args.height or (sims[0][0][1].shape[0] if sims else 240)
    aggs = {label: dataset_stats(frames, height) for label, frames in loaded.items() if frames}
    elapsed = time.perf_counter() - t0
    print(markdown(aggs, height) if aggs else "no dataset found")
    for note in notes:
        print(f"- note: {note}")
    print(f"({elapsed:.1f} s)")
    if args.json:
        write_json(args.json, {"datasets": aggs, "height_px": height, "notes": notes, "seconds": elapsed})
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
