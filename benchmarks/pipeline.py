"""Latency of the whole correction per stage: networks, wrong-depth removal, optimisation.

    python benchmarks/pipeline.py [--data DIR] [--sizes 424x240,640x480,848x480,1280x720]
                                  [--frames 3] [--repeats 3] [--threads 2] [--backends torch,onnx]
                                  [--removal learned|thesis|none]

Inputs: frames of a generated dataset with simulated D435 raw depth (``specdepth generate
--sensor stereo``; default: the first frames of DIR), resized to each size (colour by area /
bilinear, depth by nearest neighbour, intrinsics scaled); without --data, the analytic synthetic
scene of each size. Each case is warmed up once (compiled kernels, the network's first call),
then timed --repeats times; the table shows the median over frames of the median over repeats.
Backends: "torch" (the shipped .safetensors, bf16 autocast) and "onnx" (the shipped .onnx, ONNX
Runtime, the default of ``specdepth complete``). The network runs at the training
camera's scale ("matched", the default of ``specdepth complete``).
The default correction (the learned removal: all heads, the wrong-depth classifier, the solve
and its island fill) unless --removal says otherwise. Targets (issue 15): total <= 0.1 s at
424x240, <= 0.6 s at 1280x720, on 2 CPU cores.
Run it on a quiet machine: other processes on the 2 cores wreck the timings.
"""

from __future__ import annotations

import argparse
import statistics
import sys
import time
from pathlib import Path

import cv2
import numpy as np

TARGET_S = {(424, 240): 0.1, (1280, 720): 0.6}


def parse_sizes(text: str) -> list[tuple[int, int]]:
    return [tuple(int(v) for v in s.lower().split("x")) for s in text.split(",")]


def load_frames(data: Path | None, count: int):
    """[(colour uint8 (H, W, 3), raw depth (H, W) m, intrinsics)] at the data's own size."""
    from specdepth.io.intrinsics import load_intrinsics
    from specdepth.io import read_color, read_depth
    from specdepth.scene.analytic import make_tabletop_scene

    if data is None:
        scene = make_tabletop_scene(424, 240, 3)
        return [(scene.color, scene.raw_depth, scene.intrinsics)]
    frames = []
    for sample in sorted(p for p in data.iterdir() if (p / "raw_depth.png").is_file())[:count]:
        frames.append((read_color(sample / "color.png"), read_depth(sample / "raw_depth.png"),
                       load_intrinsics(sample / "camera.json")))
    if not frames:
        sys.exit(f"{data}: no samples with raw_depth.png (generate with --sensor stereo)")
    return frames


def resized(frame, size):
    color, depth, intrinsics = frame
    w, h = size
    if (w, h) == (intrinsics.width, intrinsics.height):
        return frame
    shrink = w * h < intrinsics.width * intrinsics.height
    color = cv2.resize(color, (w, h), interpolation=cv2.INTER_AREA if shrink else cv2.INTER_LINEAR)
    depth = cv2.resize(depth, (w, h), interpolation=cv2.INTER_NEAREST)
    return color, depth, intrinsics.scaled(w, h)


def predictor_for(backend: str, threads: int):
    """The shipped joint network with PyTorch (its .safetensors, bf16) or ONNX Runtime (its .onnx)."""
    from specdepth.nets.card import WEIGHTS_DIR
    from specdepth.pipeline import DEFAULT_WEIGHTS, GuidancePredictor

    if backend == "torch":
        return GuidancePredictor(WEIGHTS_DIR / (DEFAULT_WEIGHTS.stem + ".safetensors"), threads=threads)
    return GuidancePredictor(WEIGHTS_DIR / (DEFAULT_WEIGHTS.stem + ".onnx"), threads=threads)


def time_case(predictor, frame, repeats: int, config) -> dict[str, float]:
    from specdepth.pipeline import correct_frame

    color, depth, intrinsics = frame
    correct_frame(color, depth, intrinsics, config, predictor=predictor)  # warm-up
    runs = []
    for _ in range(repeats):
        start = time.perf_counter()
        result = correct_frame(color, depth, intrinsics, config, predictor=predictor)
        wall = time.perf_counter() - start
        runs.append({"wrong_depth_classifier": 0.0, **result.timings, "wall": wall})
    return {k: statistics.median(r[k] for r in runs) for k in runs[0]}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--data", type=Path, default=None)
    ap.add_argument("--sizes", default="424x240,640x480,848x480,1280x720")
    ap.add_argument("--frames", type=int, default=3)
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--backends", default="torch,onnx")
    ap.add_argument("--removal", default="learned", choices=("learned", "thesis", "none"))
    args = ap.parse_args()
    from specdepth.pipeline import CorrectionConfig

    config = CorrectionConfig(removal=args.removal)
    cv2.setNumThreads(args.threads)
    frames = load_frames(args.data, args.frames)
    rows = []
    for backend in args.backends.split(","):
        predictor = predictor_for(backend, args.threads)
        for size in parse_sizes(args.sizes):
            cases = [time_case(predictor, resized(f, size), args.repeats, config) for f in frames]
            med = {k: statistics.median(c[k] for c in cases) for k in cases[0]}
            color, depth, intrinsics = resized(frames[0], size)
            net_size = predictor.predict(color, intrinsics, depth).network_size
            rows.append((backend, size, net_size, med))
    print(f"\nPipeline latency (--removal {args.removal}), median over {len(frames)} frame(s) x {args.repeats} "
          f"repeats, {args.threads} threads (seconds; networks include the wrong-depth classifier)\n")
    print("| backend | size | network input | networks | of them classifier | removal | optimisation | total | target |")
    print("|---|---|---|---|---|---|---|---|---|")
    for backend, (w, h), (nw, nh), med in rows:
        target = TARGET_S.get((w, h))
        verdict = "" if target is None else f"{target:.2f} {'met' if med['total'] <= target else 'missed'}"
        print(f"| {backend} | {w}x{h} | {nw}x{nh} | {med['networks']:.3f} | {med['wrong_depth_classifier']:.3f} | "
              f"{med['removal']:.3f} | {med['optimisation']:.3f} | {med['total']:.3f} | {verdict} |")


if __name__ == "__main__":
    main()
