"""Floors for the material network (issue 7): the MSE a guess without a network gets.

    python benchmarks/material_baselines.py --train DIR --test DIR [DIR ...] [--outputs 4|5] [--json out.json]

- ``mean material``: every object gets the training set's mean material.
- ``median colour, linear fit``: the base colour from the median linear colour of the object's
  pixels (the true mask), through a per-channel linear fit (least squares with an intercept,
  fitted on the training set, clipped to [0, 1]); metallic and roughness the training means.

Metrics are :func:`specdepth.metrics.material.material_metrics` (MSE over outputs and samples,
MAE per parameter), the definitions ``eval-nets --task material`` reports for the networks.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np

from specdepth.colorspace import srgb_to_linear
from specdepth.metrics.material import PARAMETERS, material_metrics, truth_vector
from specdepth.nets.material import find_material_samples, read_material_sample


def read_set(root: Path, names: tuple[str, ...]) -> tuple[np.ndarray, np.ndarray]:
    """(true values (N, O), median linear colour of the object's pixels (N, 3)) of a dataset."""
    truths, medians = [], []
    for folder in find_material_samples(root):
        color, mask, material = read_material_sample(folder)
        truths.append(truth_vector(material, names))
        pixels = srgb_to_linear(color[mask].astype(np.float64) / 255.0) if mask.any() else np.full((1, 3), 0.5)
        medians.append(np.median(pixels, axis=0))
    return np.array(truths), np.array(medians)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--train", type=Path, required=True, help="training dataset (means and the fit)")
    ap.add_argument("--test", type=Path, nargs="+", required=True, help="datasets to score")
    ap.add_argument("--outputs", type=int, choices=(4, 5), default=5, help="5: with metallic; 4: without")
    ap.add_argument("--json", type=Path, default=None)
    args = ap.parse_args(argv)
    names = PARAMETERS if args.outputs == 5 else PARAMETERS[1:]
    colour = [names.index(c) for c in ("r", "g", "b")]
    train_truth, train_median = read_set(args.train, names)
    mean = train_truth.mean(axis=0)
    # per channel: truth ~ a * median + b
    fit = [np.polyfit(train_median[:, k], train_truth[:, j], 1) for k, j in enumerate(colour)]
    rows = []
    print(f"| dataset | samples | MSE, mean material | MSE, median colour + linear fit | MAE of the fit ({' / '.join(names)}) |")
    print("|---|---:|---:|---:|---|")
    for root in args.test:
        truth, median = read_set(root, names)
        guess_mean = np.tile(mean, (len(truth), 1))
        guess_fit = guess_mean.copy()
        for k, j in enumerate(colour):
            guess_fit[:, j] = np.clip(np.polyval(fit[k], median[:, k]), 0.0, 1.0)
        a, b = material_metrics(guess_mean, truth, names), material_metrics(guess_fit, truth, names)
        rows.append({"data": str(root), "mean_material": a, "median_colour_fit": b})
        print(f"| {root.name} | {a['samples']} | {a['mse']:.4f} | {b['mse']:.4f} | "
              + " / ".join(f"{b['mae'][n]:.3f}" for n in names) + " |")
    if args.json is not None:
        args.json.write_text(json.dumps({"train": str(args.train), "outputs": list(names), "results": rows}, indent=2))
    return 0


if __name__ == "__main__":
    sys.exit(main())
