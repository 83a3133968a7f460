"""Depth-sensor statistics of real D435 captures beside simulated datasets (issue 4, item 3).

    python benchmarks/sensor_calibration.py [--realdata DIR] [--sim DIR[:LABEL]]... [--analytic N]
                                            [--json OUT] [--quick] [--edge-px PX] [--window PX]

Prints a Markdown table: one row per statistic (:mod:`specdepth.metrics.raw_depth`,
:mod:`specdepth.eval.sensor_stats`), one column per dataset. Statistics are means over a
dataset's frames; noise bins are pooled over frames, weighted by window count
(:func:`aggregate_reports`). Columns:

- ``cleargrasp_d435`` (real; ``REALDATA/cleargrasp_d435``): raw = ``N-transparent-depth-img.exr``,
  truth = ``N-opaque-depth-img.exr`` (the same scene with painted copies of the glasses: itself a
  D435 capture with holes, so the edge band is taken from the filled truth), objects =
  ``N-mask.png`` — **transparent glass**, not shiny metal (so its objects are also the
  transparent rows; it has no matte objects with truth). Depth is aligned to the 1280x720
  colour camera (fx 921); the noise model uses the IR focal length at that size, 921 x 427/615.
- ``ucn_tabletop`` (real, no truth): ``*-depth.png`` (uint16 mm); holes near edges found in the
  filled raw depth. Its ``camera_params.json`` is a colour camera (fx 612.9 at 640x480); the
  noise model takes the IR focal length as the D435's at 640x480, fx x 390.4/613.2 (the bag's
  depth/colour ratio) — the capturing camera is not stated in its source.
- ``librealsense_d435_bag`` (real, no truth): raw depth in the depth (IR) frame — ``depth_0.png``
  when the folder has one, else frame 0 of the .bag (needs pyrealsense2) — with the depth
  intrinsics of ``intrinsics.json``.
- ``--sim DIR[:LABEL]`` (repeatable): sample folders ``DIR/<index>/`` with ``raw_depth.png``
  (uint16 mm, the simulator's output), ``depth.exr`` (truth), ``mask.png`` (instance ids),
  ``camera.json``, ``scene.json``; samples without ``raw_depth.png`` are skipped (with a note).
  Objects = mask > 0; shiny = objects whose material has roughness <= 0.1 and metallic >= 0.8.
  Transparent = ``material_class.png`` == TRANSPARENT (:mod:`specdepth.truth`;
  from the mask and ``scene.json`` for a dataset without the file); matte objects = objects
  with roughness >= 0.6, metallic <= 0.2 that are not transparent, each object's mask eroded by
  3 px. Noise model fx: the IR imagers' (:func:`specdepth.sensor.ir_intrinsics` of the camera preset).
- ``--analytic N``: N scenes of the numpy ray-cast simulator (:mod:`specdepth.scene.analytic`,
  raw depth by the rules level, 424x240, seeds 0..N-1); shiny = its specular mask.

A missing real folder skips its column with a note. ``--quick`` uses fewer frames (2 ClearGrasp,
3 UCN, 8 sim samples). ``--edge-px`` is the edge band's half-width at 640 px image width, scaled
with the width of each dataset (so 8 px at 1280, 2 px at 320; at least 1). ``--window`` is the
noise statistic's plane-fit window in pixels (default 9, the same for every dataset): the noise
of a stereo camera is correlated over several pixels, so the measured RMS grows with the window
(see :func:`specdepth.eval.sensor_stats.noise_vs_distance`); compare datasets at one window.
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

from specdepth.camera import Intrinsics  # noqa: E402
from specdepth.io.intrinsics import intrinsics_from_dict  # noqa: E402
from specdepth.errors import InputError  # noqa: E402
from specdepth.eval.sensor_stats import NOISE_BINS_M, aggregate_reports, sensor_report  # noqa: E402
from specdepth.metrics.raw_depth import error_stats, valid_fraction  # noqa: E402
from specdepth.io.jsonfile import json_safe  # noqa: E402
from specdepth.truth import TRANSPARENT, class_map  # noqa: E402
from specdepth.io import read_depth, read_exr  # noqa: E402
from specdepth.io.depth import validate_depth  # noqa: E402
from specdepth.io.jsonfile import read_json, write_json  # noqa: E402

SHINY_MAX_ROUGHNESS = 0.1
SHINY_MIN_METALLIC = 0.8
#: Matte objects (issue 13): rough dielectrics, away from their silhouettes.
MATTE_MIN_ROUGHNESS = 0.6
MATTE_MAX_METALLIC = 0.2
MATTE_ERODE_PX = 3
#: D435 IR over colour focal length at 16:9 (848x480, 1280x720): 427 / 615 (specdepth.sensor.d435).
IR_OVER_COLOR_16_9 = 427.0 / 615.0
#: ... and at 640x480 (the bag: depth fx 390.43, colour fx 613.20).
IR_OVER_COLOR_4_3 = 390.43145751953125 / 613.2036743164062


def _frame(name, raw, intrinsics, truth=None, objects=None, shiny=None, fx_px=None, truth_complete=True,
           transparent=None, matte=None):
    return {"name": name, "raw": raw, "intrinsics": intrinsics, "truth": truth, "objects": objects,
            "shiny": shiny, "fx_px": fx_px, "truth_complete": truth_complete,
            "regions": {"transparent": transparent, "matte": matte}}


def _exr_depth_nan_as_zero(path: Path) -> tuple[np.ndarray, int]:
    """A depth EXR (ClearGrasp: 3 equal channels) with NaN read as 0 = no depth; (depth, NaN count).
    ``read_depth`` refuses NaN (files must use 0), and ClearGrasp's opaque depth has some."""
    channels = read_exr(path)
    depth = channels["R"] if "R" in channels else next(iter(channels.values()))
    depth = np.array(depth, dtype=np.float32)
    bad = ~np.isfinite(depth)
    depth[bad] = 0.0
    return validate_depth(depth, str(path)), int(bad.sum())


def _read_yaml_numbers(path: Path) -> dict[str, float]:
    out = {}
    for line in path.read_text().splitlines():
        key, sep, value = line.split("#")[0].partition(":")
        try:
            out[key.strip()] = float(value)
        except ValueError:
            pass
    return out


def load_cleargrasp(folder: Path, quick: bool) -> tuple[list, list]:
    notes = []
    k = _read_yaml_numbers(folder / "camera_intrinsics.yaml")
    intr = Intrinsics(int(k["xres"]), int(k["yres"]), k["fx"], k["fy"], k["cx"], k["cy"])
    names = sorted(p.name[: -len("-transparent-depth-img.exr")] for p in folder.glob("*-transparent-depth-img.exr"))
    if quick:
        names = names[:2]
    frames = []
    for n in names:
        raw = read_depth(folder / f"{n}-transparent-depth-img.exr")
        truth, nan = _exr_depth_nan_as_zero(folder / f"{n}-opaque-depth-img.exr")
        if nan:
            notes.append(f"cleargrasp {n}: {nan} NaN pixels in the opaque (truth) depth read as no depth")
        mask = cv2.imread(str(folder / f"{n}-mask.png"), cv2.IMREAD_GRAYSCALE) > 0
        frames.append(_frame(n, raw, intr, truth, mask, None, intr.fx * IR_OVER_COLOR_16_9, truth_complete=False,
                             transparent=mask))
    return frames, notes


def load_ucn(folder: Path, quick: bool) -> tuple[list, list]:
    p = read_json(folder / "camera_params.json", "UCN camera parameters")
    intr = Intrinsics(int(p["img_width"]), int(p["img_height"]), p["fx"], p["fy"], p["x_offset"], p["y_offset"])
    paths = sorted(folder.glob("*-depth.png"))[: 3 if quick else None]
    frames = [_frame(f.name[:-10], read_depth(f), intr, fx_px=intr.fx * IR_OVER_COLOR_4_3) for f in paths]
    return frames, []


def load_bag(folder: Path, quick: bool) -> tuple[list, list]:
    info = read_json(folder / "intrinsics.json", "the bag's intrinsics.json")
    intr = intrinsics_from_dict(info["depth_intrinsics"], str(folder / "intrinsics.json"))
    scale = float(info.get("depth_scale_m", 0.001))
    png = folder / "depth_0.png"
    if png.is_file():
        return [_frame("depth_0", read_depth(png, scale), intr)], []
    bags = sorted(folder.glob("*.bag"))
    if not bags:
        raise InputError(f"{folder}: neither depth_0.png nor a .bag file")
    from specdepth.io import read_bag

    with read_bag(bags[0], frames=1, align_to_color=False) as frames:
        frame = next(frames)
    note = f"bag: depth_0.png absent; frame 0 of {bags[0].name} read with pyrealsense2 (depth frame, not aligned)"
    return [_frame("bag_frame_0", frame.depth, frame.intrinsics)], [note]


def _shiny_ids(scene: dict) -> list[int]:
    ids = []
    for obj in scene.get("objects", []):
        m = obj.get("material", {})
        if m.get("roughness", 1.0) <= SHINY_MAX_ROUGHNESS and m.get("metallic", 0.0) >= SHINY_MIN_METALLIC:
            ids.append(int(obj["pass_index"]))
    return ids


def _classes(folder: Path, mask: np.ndarray, scene: dict) -> np.ndarray:
    """uint8 (H, W) material classes: ``material_class.png``, or (a dataset older than
    generator version 6) from the instance mask and the scene description."""
    png = folder / "material_class.png"
    classes = cv2.imread(str(png), cv2.IMREAD_UNCHANGED) if png.is_file() else None
    return class_map(mask, scene) if classes is None else (classes if classes.ndim == 2 else classes[..., 0])


def _matte(mask: np.ndarray, scene: dict, classes: np.ndarray) -> np.ndarray:
    """bool (H, W): the matte objects (roughness >= MATTE_MIN_ROUGHNESS, metallic <=
    MATTE_MAX_METALLIC, not transparent), each object's mask eroded by MATTE_ERODE_PX."""
    out = np.zeros(mask.shape, bool)
    disc = cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (2 * MATTE_ERODE_PX + 1,) * 2)
    for obj in scene.get("objects", []):
        m, i = obj.get("material", {}), int(obj["pass_index"])
        if m.get("roughness", 0.0) >= MATTE_MIN_ROUGHNESS and m.get("metallic", 1.0) <= MATTE_MAX_METALLIC:
            out |= cv2.erode((mask == i).astype(np.uint8), disc, borderValue=0) > 0
    return out & (classes != TRANSPARENT)


def load_sim(folder: Path, quick: bool) -> tuple[list, list]:
    from specdepth.sensor import ir_intrinsics

    samples = sorted(p for p in folder.iterdir() if p.is_dir() and (p / "depth.exr").is_file())
    if not samples:
        raise InputError(f"{folder}: no sample folders (<index>/depth.exr)")
    with_raw = [p for p in samples if (p / "raw_depth.png").is_file()]
    notes = []
    if len(with_raw) < len(samples):
        notes.append(f"{folder.name}: {len(samples) - len(with_raw)} of {len(samples)} samples have no raw_depth.png: skipped")
    frames = []
    for p in with_raw[: 8 if quick else None]:
        try:
            camera = read_json(p / "camera.json", "a sample's camera.json")
            scene = read_json(p / "scene.json", "a sample's scene.json")
            intr = intrinsics_from_dict(camera, str(p / "camera.json"))
            mask = cv2.imread(str(p / "mask.png"), cv2.IMREAD_UNCHANGED)
            if mask is None:
                raise InputError(f"{p / 'mask.png'}: not readable")
            mask = mask if mask.ndim == 2 else mask[..., 0]
            shiny = np.isin(mask, _shiny_ids(scene)) & (mask > 0)
            preset = scene.get("camera", {}).get("preset")
            classes = _classes(p, mask, scene)
            frames.append(_frame(p.name, read_depth(p / "raw_depth.png"), intr, read_depth(p / "depth.exr"),
                                 mask > 0, shiny, ir_intrinsics(intr, preset).fx,
                                 transparent=classes == TRANSPARENT, matte=_matte(mask, scene, classes)))
        except InputError as err:
            notes.append(f"{folder.name}/{p.name}: skipped ({err})")
    return frames, notes


def load_analytic(n: int, quick: bool) -> tuple[list, list]:
    from specdepth.scene.analytic import make_tabletop_scene

    frames = []
    for seed in range(min(n, 8) if quick else n):
        s = make_tabletop_scene(424, 240, seed=seed)
        frames.append(_frame(f"seed{seed}", s.raw_depth, s.intrinsics, s.depth, s.object_mask > 0, s.specular_mask))
    return frames, []


def _region_report(raw: np.ndarray, truth: np.ndarray | None, region: np.ndarray) -> dict | None:
    """Valid fraction and :func:`error_stats` inside one region of a frame; None when the frame
    has no such pixels (it then does not count in the mean over frames)."""
    if not region.any():
        return None
    out = {"valid_fraction": valid_fraction(raw, region)}
    if truth is not None:
        out.update(error_stats(raw, truth, region))
    return json_safe(out)


def _report(frames: list, edge_px_640: float, window_px: int = 9) -> tuple[dict, list]:
    per_frame = []
    for f in frames:
        width = f["raw"].shape[1]
        edge = max(1, int(round(edge_px_640 * width / 640)))
        r = sensor_report(f["raw"], f["intrinsics"], f["truth"], f["objects"], f["shiny"], fx_px=f["fx_px"],
                          truth_complete=f["truth_complete"], edge_width_px=edge, window_px=window_px)
        r["regions"] = {name: _region_report(f["raw"], f["truth"], region)
                        for name, region in f["regions"].items() if region is not None}
        r["name"] = f["name"]
        per_frame.append(r)
    return aggregate_reports(per_frame), per_frame


# ---- the table ---------------------------------------------------------------------------------

def _get(d, *keys):
    for k in keys:
        if not isinstance(d, dict) or d.get(k) is None:
            return None
        d = d[k]
    return d


def _fmt(x, digits=1, scale=1.0):
    return "—" if x is None or (isinstance(x, float) and not math.isfinite(x)) else f"{x * scale:.{digits}f}"


#: (key, row name, digits, scale) of the per-region rows (transparent, matte objects).
REGION_ROWS = (("valid_fraction", "valid %", 1, 100.0), ("median_abs_mm", "median \\|raw − truth\\| mm", 1, 1.0),
               ("pct_wrong", "% wrong > 10 mm", 1, 1.0), ("pct_wrong_too_far", "% of wrong too far", 0, 1.0),
               ("pct_missing", "% missing", 1, 1.0))


def _rows(aggs: dict[str, dict]) -> list[tuple[str, list[str]]]:
    cols = list(aggs.values())
    rows = [("frames", [str(a.get("frames", 0)) for a in cols]),
            ("image size (H×W)", ["×".join(map(str, a["size"])) if isinstance(a.get("size"), list) else str(a.get("size"))
                                  for a in cols]),
            ("valid % (whole image)", [_fmt(_get(a, "valid_fraction"), 1, 100) for a in cols]),
            ("valid % (objects)", [_fmt(_get(a, "valid_fraction_objects"), 1, 100) for a in cols]),
            ("valid % (shiny objects)", [_fmt(_get(a, "valid_fraction_shiny"), 1, 100) for a in cols]),
            ("invalid left band (px)", [_fmt(_get(a, "invalid_left_band_px"), 1) for a in cols]),
            ("edge band: reference, half-width px",
             [f"{_get(a, 'holes_near_edges', 'reference')}, {_fmt(_get(a, 'holes_near_edges', 'width_px'), 0)}" for a in cols]),
            ("hole % in edge band", [_fmt(_get(a, "holes_near_edges", "band_rate"), 1, 100) for a in cols]),
            ("hole % outside edge band", [_fmt(_get(a, "holes_near_edges", "outside_rate"), 1, 100) for a in cols])]
    for region, label in (("all", "all"), ("objects", "objects"), ("outside_objects", "outside objects"), ("shiny", "shiny")):
        if not any(_get(a, "errors", region) for a in cols):
            continue
        for key, name, digits in (("median_abs_mm", "median \\|raw − truth\\| mm", 1), ("p90_abs_mm", "p90 \\|raw − truth\\| mm", 1),
                                  ("pct_wrong", "% wrong > 10 mm", 1), ("pct_wrong_too_far", "% of wrong too far", 0),
                                  ("pct_missing", "% missing", 1)):
            rows.append((f"{label}: {name}", [_fmt(_get(a, "errors", region, key), digits) for a in cols]))
    for region, label, stats in (("transparent", "transparent", REGION_ROWS),
                                 ("matte", "matte objects", REGION_ROWS[:2])):
        if not any(_get(a, "regions", region) for a in cols):
            continue
        for key, name, digits, scale in stats:
            rows.append((f"{label}: {name}", [_fmt(_get(a, "regions", region, key), digits, scale) for a in cols]))
    for lo, hi in zip(NOISE_BINS_M, NOISE_BINS_M[1:]):
        cells = []
        for a in cols:
            b = next((b for b in _get(a, "noise", "bins") or [] if b["z_lo_m"] == lo and b["z_hi_m"] == hi), None)
            cells.append("—" if not b or not b["windows"] else
                         f"{_fmt(b['rms_mm'], 2)} / {_fmt(b['model_mm'], 2)} ({_short(b['windows'])})")
        if any(c != "—" for c in cells):
            rows.append((f"noise {lo:g}–{hi:g} m: rms / model mm (windows)", cells))
    rows.append(("noise: implied subpixel RMS px, all bins (model 0.08)", [_fmt(_pooled_subpixel(a), 3) for a in cols]))
    rows.append(("noise model fx (px)", [_fmt(_get(a, "noise", "fx_px"), 0) for a in cols]))
    return rows


def _pooled_subpixel(agg: dict) -> float | None:
    """Disparity noise implied by the measurement, pooled over every bin (window-weighted)."""
    bins = [b for b in _get(agg, "noise", "bins") or [] if b["windows"] and b["subpixel_px"] is not None]
    n = sum(b["windows"] for b in bins)
    return math.sqrt(sum(b["windows"] * b["subpixel_px"] ** 2 for b in bins) / n) if n else None


def _short(n: int) -> str:
    return f"{n / 1000:.0f}k" if n >= 10000 else str(n)


def markdown(aggs: dict[str, dict]) -> str:
    rows = _rows(aggs)
    lines = ["| statistic | " + " | ".join(aggs) + " |", "|---|" + "---|" * len(aggs)]
    lines += [f"| {name} | " + " | ".join(cells) + " |" for name, cells in rows]
    return "\n".join(lines)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--realdata", type=Path, default=ROOT.parent / "shared" / "realdata")
    ap.add_argument("--sim", action="append", default=[], metavar="DIR[:LABEL]")
    ap.add_argument("--analytic", type=int, default=0, metavar="N", help="add N analytic-simulator scenes as a column")
    ap.add_argument("--json", type=Path, metavar="OUT")
    ap.add_argument("--quick", action="store_true")
    ap.add_argument("--edge-px", type=float, default=4.0, help="edge band half-width at 640 px width (default 4)")
    ap.add_argument("--window", type=int, default=9, help="plane-fit window of the noise statistic, px (default 9)")
    args = ap.parse_args(argv)

    t0 = time.perf_counter()
    sources = [
        ("cleargrasp_d435 (real, transparent glass)", load_cleargrasp, args.realdata / "cleargrasp_d435"),
        ("ucn_tabletop (real, no truth)", load_ucn, args.realdata / "ucn_tabletop"),
        ("librealsense_d435_bag (real, no truth)", load_bag, args.realdata / "librealsense_d435_bag"),
    ]
    for spec in args.sim:
        folder, _, label = spec.partition(":")
        sources.append((f"sim {label or Path(folder).name}", load_sim, Path(folder)))
    notes: list[str] = []
    aggs: dict[str, dict] = {}
    details: dict[str, dict] = {}
    jobs = [(label, lambda loader=loader, folder=folder: loader(folder, args.quick), folder) for label, loader, folder in sources]
    if args.analytic > 0:
        jobs.append(("sim analytic (numpy rules)", lambda: load_analytic(args.analytic, args.quick), None))
    for label, load, folder in jobs:
        if folder is not None and not folder.is_dir():
            notes.append(f"{label}: skipped ({folder} not found)")
            continue
        try:
            frames, more = load()
        except (InputError, OSError, KeyError, ValueError) as err:
            notes.append(f"{label}: skipped ({err})")
            continue
        notes += more
        if not frames:
            notes.append(f"{label}: skipped (no frames)")
            continue
        agg, per_frame = _report(frames, args.edge_px, args.window)
        aggs[label], details[label] = agg, {"aggregate": agg, "frames": per_frame}
    elapsed = time.perf_counter() - t0
    if aggs:
        print(markdown(aggs))
    else:
        print("no dataset found")
    print()
    print(f"Means over frames; noise bins pooled over frames (window-weighted), {args.window}x{args.window} plane fits, "
          "model σZ = Z²·0.08/(fx·0.05 m) with the IR focal length in the last row.")
    for note in notes:
        print(f"- note: {note}")
    print(f"({elapsed:.1f} s)")
    if args.json:
        write_json(args.json, {"datasets": details, "notes": notes, "edge_px_at_640": args.edge_px,
                               "window_px": args.window, "seconds": elapsed})
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
