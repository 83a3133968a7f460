"""Benchmark of material estimation: inference time, preview render time, and the re-render check.

    python benchmarks/material.py --weights W.safetensors [--data DIR] [--n 8] [--threads 2]
                                  [--json out.json] [--sheet sheet.png] [--mean-from TRAIN_DIR]

- Inference: ``MaterialPredictor.predict`` on a photo + mask (crop, resize, normalise, network),
  median of 20 calls after 3 warm-up calls, float32 and bf16 autocast, milliseconds, at the
  network's input size (the card's), from a 1280x720 photo (the crop from a large photo is part of
  the cost) — and the process CPU time per call (the better estimate on a busy machine).
- Preview: :func:`specdepth.material.preview.render_previews` at the CLI's defaults (192 px, 32
  samples, sphere + a cube), seconds (Blender imported beforehand, as the CLI does it once).
- Re-render check (issue 7): for the first ``--n`` samples of ``--data`` whose object is visible,
  the sample's own scene (scene.json: same object, camera, table and light, same Cycles seed) is
  rendered with the predicted material and with the true one; PSNR (dB, 8-bit sRGB) inside the true
  mask between the two, summarised over the samples whose object is less than half pure white in
  the true render (overexposed renders match whatever the material; they are counted apart). With ``--mean-from``, the same for a constant guess — the training set's
  mean material — as a floor to compare with. ``--sheet``: rows of photo | true render |
  predicted render.
"""

from __future__ import annotations

import argparse
import copy
import json
import math
import os
import resource
import statistics
import sys
import time
from pathlib import Path

import numpy as np


def _cpu() -> float:
    r = resource.getrusage(resource.RUSAGE_SELF)
    return r.ru_utime + r.ru_stime


def time_inference(weights: Path, threads: int, repeats: int = 20) -> dict:
    from specdepth.nets.material_predict import MaterialPredictor

    rng = np.random.default_rng(0)
    photo = rng.integers(0, 256, (720, 1280, 3), dtype=np.uint8)
    mask = np.zeros((720, 1280), bool)
    mask[200:560, 450:850] = True
    out = {}
    for label, bf16 in (("fp32", False), ("bf16", True)):
        p = MaterialPredictor(weights, threads=threads, bf16=bf16)
        for _ in range(3):
            p.predict(photo, mask)
        wall, cpu = [], []
        for _ in range(repeats):
            t, c = time.perf_counter(), _cpu()
            p.predict(photo, mask)
            wall.append(time.perf_counter() - t)
            cpu.append(_cpu() - c)
        out[label] = {"wall_ms": 1000 * statistics.median(wall), "cpu_ms": 1000 * statistics.median(cpu),
                      "input": f"{p.channels}x{p.size}x{p.size}"}
    return out


def time_preview(repeats: int = 2) -> dict:
    import bpy  # noqa: F401  (imported once, as the CLI does)

    from specdepth.material.preview import render_previews

    material = {"base_color": [0.6, 0.2, 0.1], "metallic": 0.0, "roughness": 0.3}
    times = []
    for _ in range(repeats):
        t = time.perf_counter()
        render_previews(material, "cube")
        times.append(time.perf_counter() - t)
    return {"seconds_median": statistics.median(times), "seconds_all": times, "size": 192, "samples": 32}


def _psnr(a: np.ndarray, b: np.ndarray, mask: np.ndarray) -> float:
    err = np.mean((a[mask].astype(np.float64) - b[mask].astype(np.float64)) ** 2)
    return float("inf") if err == 0 else 10 * math.log10(255.0**2 / err)


def _with_material(description: dict, values: dict) -> dict:
    d = copy.deepcopy(description)
    m = d["objects"][0]["material"]
    m["base_color"] = [float(values["r"]), float(values["g"]), float(values["b"])]
    m["metallic"] = float(values.get("metallic", 0.0))
    m["roughness"] = float(values["roughness"])
    return d


def rerender_check(weights: Path, data: Path, n: int, threads: int, mean_from: Path | None, sheet: Path | None) -> dict:
    from specdepth.io.jsonfile import read_json
    from specdepth.metrics.material import truth_vector
    from specdepth.material.preview import render_description
    from specdepth.nets.material import find_material_samples, read_material_sample
    from specdepth.nets.material_predict import MaterialPredictor

    predictor = MaterialPredictor(weights, threads=threads)
    mean_values = None
    if mean_from is not None:
        vecs = [truth_vector(read_json(f / "material.json", "material"), predictor.outputs)
                for f in find_material_samples(mean_from)]
        mean_values = dict(zip(predictor.outputs, np.mean(vecs, axis=0)))
    rows, sheet_rows = [], []
    for folder in find_material_samples(data):
        if len(rows) >= n:
            break
        color, mask, material = read_material_sample(folder)
        if mask.sum() < 50:
            continue
        description = read_json(folder / "scene.json", "a scene.json")
        pred = predictor.predict(color, mask)
        true_render, true_mask = render_description(description)
        pred_render, _ = render_description(_with_material(description, pred))
        row = {"sample": folder.name, "shape": description["objects"][0]["shape"], "pred": pred,
               "truth": dict(zip(predictor.outputs, truth_vector(material, predictor.outputs).tolist())),
               "white_fraction": float((true_render[mask].min(axis=1) >= 250).mean()),
               "psnr_pred": _psnr(pred_render, true_render, mask),
               "psnr_photo_vs_true_render": _psnr(color, true_render, mask)}
        if mean_values is not None:
            mean_render, _ = render_description(_with_material(description, mean_values))
            row["psnr_mean_material"] = _psnr(mean_render, true_render, mask)
        rows.append(row)
        sheet_rows.append(np.concatenate([color, true_render, pred_render], axis=1))
        print(f"{folder.name} {row['shape']:>11}: PSNR predicted {row['psnr_pred']:.2f} dB"
              + (f", mean material {row['psnr_mean_material']:.2f} dB" if mean_values is not None else ""), flush=True)
    if sheet is not None and sheet_rows:
        from specdepth.io import write_color

        write_color(sheet, np.concatenate(sheet_rows, axis=0))
    # statistics over the usable samples: the object less than half pure white in the true render
    # (overexposed renders compare white with white whatever the material) and finite PSNRs
    usable = [r for r in rows if r["white_fraction"] < 0.5 and math.isfinite(r["psnr_pred"])
              and math.isfinite(r.get("psnr_mean_material", 0.0))]
    finite = [r["psnr_pred"] for r in usable]
    out = {"data": str(data), "samples": len(rows), "usable": len(usable),
           "psnr_pred_mean": float(np.mean(finite)) if finite else None,
           "psnr_pred_median": float(np.median(finite)) if finite else None, "rows": rows}
    if mean_values is not None:
        m = [r["psnr_mean_material"] for r in usable]
        out |= {"psnr_mean_material_mean": float(np.mean(m)) if m else None,
                "psnr_mean_material_median": float(np.median(m)) if m else None,
                "mean_material": {k: float(v) for k, v in mean_values.items()}}
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--weights", type=Path, required=True)
    ap.add_argument("--data", type=Path, default=None, help="material dataset for the re-render check")
    ap.add_argument("--n", type=int, default=8)
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--mean-from", type=Path, default=None, help="training set: the mean-material baseline")
    ap.add_argument("--skip-timing", action="store_true")
    ap.add_argument("--json", type=Path, default=None)
    ap.add_argument("--sheet", type=Path, default=None)
    args = ap.parse_args(argv)
    report: dict = {"weights": str(args.weights), "load_before": os.getloadavg()}
    if not args.skip_timing:
        report["inference"] = time_inference(args.weights, args.threads)
        print("inference:", json.dumps(report["inference"]), flush=True)
        report["preview"] = time_preview()
        print("preview:", json.dumps(report["preview"]), flush=True)
    if args.data is not None:
        report["rerender"] = rerender_check(args.weights, args.data, args.n, args.threads, args.mean_from, args.sheet)
        r = report["rerender"]
        print(f"re-render: {r['samples']} samples ({r['usable']} not overexposed), PSNR in mask predicted {r['psnr_pred_mean']:.2f} dB mean"
              + (f", mean material {r['psnr_mean_material_mean']:.2f} dB" if "psnr_mean_material_mean" in r else ""))
    report["load_after"] = os.getloadavg()
    if args.json is not None:
        from specdepth.io.jsonfile import write_json

        write_json(args.json, report)
    return 0


if __name__ == "__main__":
    sys.exit(main())
