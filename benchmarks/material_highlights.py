"""Do a material scene's highlights reveal its roughness and metallic (issue 13, item 7)?

    python benchmarks/material_highlights.py --data DIR [DIR ...] [--json out.json]

For each ``specdepth generate --mode material`` dataset, two statistics of the object's pixels
(mask.png > 127) in linear brightness (color.png through srgb_to_linear, mean of R, G, B) are
ranked against the true roughness and metallic (material.json), with Spearman's rho
(scipy.stats.spearmanr):

- ``bright``: the share of object pixels brighter than BRIGHT_LINEAR (a highlight);
- ``peak/median``: the 99.5th percentile over the median (how much a highlight stands out).

A network can only learn roughness from the image if such statistics move with it; |rho| near 0
means the renders hide it. Exposure is reported beside them: the share of objects with more than
20 % and 50 % of their pixels white (every channel >= 250, as the README's exposure figures),
which should stay near 0.
Metallic columns are "-" for datasets whose metallic does not vary.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np
from scipy.stats import spearmanr

from specdepth.colorspace import srgb_to_linear
from specdepth.nets.material import find_material_samples, read_material_sample

BRIGHT_LINEAR = 0.9
PEAK_PERCENTILE = 99.5
WHITE_SHARES = (0.2, 0.5)
WHITE_LEVEL = 250  # uint8, every channel


def object_statistics(color: np.ndarray, mask: np.ndarray) -> dict:
    """``bright``, ``peak_over_median`` and ``white`` (share of white pixels) of the object's
    pixels; colour uint8 (H, W, 3), mask bool (H, W) with at least one pixel."""
    pixels = color[mask]
    linear = srgb_to_linear(pixels.astype(np.float64) / 255.0).mean(axis=1)
    median = float(np.median(linear))
    return {"bright": float(np.mean(linear > BRIGHT_LINEAR)),
            "peak_over_median": float(np.percentile(linear, PEAK_PERCENTILE)) / max(median, 1e-4),
            "white": float(np.mean(np.all(pixels >= WHITE_LEVEL, axis=1)))}


def read_dataset(root: Path) -> dict:
    """Arrays (N,) of roughness, metallic and the statistics over a dataset's samples whose
    object is visible; ``skipped`` counts the others."""
    rows, skipped = [], 0
    for folder in find_material_samples(root):
        color, mask, material = read_material_sample(folder)
        if not mask.any():
            skipped += 1
            continue
        rows.append({"roughness": material["roughness"], "metallic": material["metallic"]}
                    | object_statistics(color, mask))
    return {k: np.array([r[k] for r in rows]) for k in rows[0]} | {"skipped": skipped}


def _rho(x: np.ndarray, y: np.ndarray) -> float | None:
    if np.ptp(x) == 0 or np.ptp(y) == 0:
        return None
    return float(spearmanr(x, y).statistic)


def summarise(data: dict) -> dict:
    out = {"scenes": int(len(data["roughness"])), "skipped": data["skipped"]}
    for param in ("roughness", "metallic"):
        for stat in ("bright", "peak_over_median"):
            out[f"rho_{stat}_{param}"] = _rho(data[param], data[stat])
    for share in WHITE_SHARES:
        out[f"white_over_{share:g}"] = float(np.mean(data["white"] > share))
    out["median_bright"] = float(np.median(data["bright"]))
    return out


def _fmt(v: float | None) -> str:
    return "-" if v is None else f"{v:+.3f}"


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--data", type=Path, nargs="+", required=True, help="material-mode datasets")
    ap.add_argument("--json", type=Path, default=None, help="also write the numbers here")
    args = ap.parse_args(argv)
    print(f"| dataset | scenes | rho(bright > {BRIGHT_LINEAR:g}, roughness) | rho(p{PEAK_PERCENTILE:g}/median, "
          "roughness) | rho(bright, metallic) | rho(p/median, metallic) | "
          + " | ".join(f"objects > {s:.0%} white" for s in WHITE_SHARES) + " |")
    print("|---|---:|---:|---:|---:|---:|" + "---:|" * len(WHITE_SHARES))
    results = []
    for root in args.data:
        s = summarise(read_dataset(root))
        results.append({"data": str(root)} | s)
        print(f"| {root.name} | {s['scenes']} | {_fmt(s['rho_bright_roughness'])} | "
              f"{_fmt(s['rho_peak_over_median_roughness'])} | {_fmt(s['rho_bright_metallic'])} | "
              f"{_fmt(s['rho_peak_over_median_metallic'])} | "
              + " | ".join(f"{s[f'white_over_{w:g}']:.1%}" for w in WHITE_SHARES) + " |")
    if args.json is not None:
        args.json.write_text(json.dumps({"results": results}, indent=2))
    return 0


if __name__ == "__main__":
    sys.exit(main())
