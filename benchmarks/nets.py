"""Benchmark of the normal + boundary networks' inference (and, optionally, a training step).

    python benchmarks/nets.py [--encoders resnet18,resnet34,mobilenet_v2,efficientnet-b0]
                              [--size 424x240] [--threads 2] [--repeats 9] [--train]

Inference: the full ``Predictor.predict`` of specdepth.nets.predict on a uint8 colour image
(normalisation, reflection padding to the stride — 424x240 runs as 448x256 —, the network,
unpadding, renormalisation), for both maps, with random weights (timing does not depend on
them), through the real weights files (.safetensors + model card, and the exported .onnx):

- ``joint``: one U-Net with a shared encoder and decoder and two heads (one pass);
- ``joint-sep``: one shared encoder, a decoder per head (one pass);
- ``two nets``: a normals network and a boundaries network, one after the other.

Backends: PyTorch float32 eager, PyTorch bf16 autocast + channels_last, ONNX Runtime float32
(opset 18), and ONNX Runtime on the float16-weights graph (``export-onnx --fp16``: computes in float32). Times are the median of --repeats calls after 2 warm-up calls, milliseconds, with
--threads intra-op threads, and the median CPU time of the process (with --threads 1 on a busy
machine the better estimate of the time the call takes alone). Target (issue 5): both maps within 120 ms at 424x240 on 2 cores.

``--train``: seconds per training step (forward + backward + Adam, batch 8, joint loss) of the
joint U-Net at 128x128 and 256x256, float32 and bf16 + channels_last.

Run it on a quiet machine: other processes on the 2 cores wreck the timings (the table prints
the load average before and after).
"""

from __future__ import annotations

import argparse
import os
import statistics
import sys
import tempfile
import time
import warnings
from pathlib import Path

import numpy as np

ENCODERS = ("resnet18", "resnet34", "mobilenet_v2", "efficientnet-b0")
VARIANTS = {"joint": [("joint", "shared")], "joint-sep": [("joint", "separate")],
            "two nets": [("normals", "shared"), ("boundaries", "shared")]}
BACKENDS = ("torch fp32", "torch bf16+cl", "onnxruntime", "onnxruntime fp16")
TARGET_MS = 120.0


def _times_ms(fn, repeats: int, warmup: int = 2) -> tuple[float, float]:
    """(median wall, median CPU) milliseconds of ``fn()`` over ``repeats`` calls after ``warmup``.

    CPU time is this process's (all its threads); with one thread on a busy machine it is close
    to the wall time the call would take alone, which the wall time no longer is."""
    for _ in range(warmup):
        fn()
    wall, cpu = [], []
    for _ in range(repeats):
        t, c = time.perf_counter(), time.process_time()
        fn()
        wall.append(time.perf_counter() - t)
        cpu.append(time.process_time() - c)
    return 1000.0 * statistics.median(wall), 1000.0 * statistics.median(cpu)


def _weights(folder: Path, task: str, encoder: str, joint_decoder: str) -> Path:
    """Random-weight files of a network (.safetensors + card), as the training run writes them."""
    from specdepth.nets.models import save_weights
    from specdepth.nets.config import IMAGENET_MEAN, IMAGENET_STD
    from specdepth.nets.models import build_model

    model = build_model(task, "unet", encoder, joint_decoder, seed=0)
    path = folder / f"{task}-{joint_decoder}-{encoder}.safetensors"
    save_weights(model, path, {"input": {"mean": list(IMAGENET_MEAN), "std": list(IMAGENET_STD),
                                         "normalization": "imagenet"}, "note": "random weights, for timing"})
    return path


def inference_rows(encoders, size, threads: int, repeats: int, variants=tuple(VARIANTS)) -> list[dict]:
    from specdepth.nets.export import export_onnx
    from specdepth.nets.predict import load_predictor

    w, h = size
    color = np.random.default_rng(0).integers(0, 256, (h, w, 3), dtype=np.uint8)
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        folder = Path(tmp)
        for encoder in encoders:
            for variant in variants:
                nets = VARIANTS[variant]
                paths = [_weights(folder, task, encoder, dec) for task, dec in nets]
                row = {"encoder": encoder, "variant": variant}
                for backend in BACKENDS:
                    if backend.startswith("onnxruntime"):
                        half = backend.endswith("fp16")
                        onnx_paths = [p.with_name(p.stem + ("-fp16" if half else "") + ".onnx") for p in paths]
                        for p, out in zip(paths, onnx_paths):
                            with warnings.catch_warnings():
                                warnings.simplefilter("ignore")
                                export_onnx(p, out, half=half)
                        predictors = [load_predictor(p, threads=threads) for p in onnx_paths]
                    else:
                        predictors = [load_predictor(p, bf16=backend.endswith("+cl"), threads=threads) for p in paths]

                    def both_maps(predictors=predictors):
                        for predictor in predictors:
                            predictor.predict(color)

                    row[backend], row[backend + " cpu"] = _times_ms(both_maps, repeats)
                rows.append(row)
                print(_row_text(row), file=sys.stderr, flush=True)
    return rows


def train_rows(encoders, sizes, batch: int, repeats: int) -> list[dict]:
    import torch

    from specdepth.nets.losses import task_loss
    from specdepth.nets.models import build_model

    rows = []
    for encoder in encoders:
        row = {"encoder": encoder}
        for s in sizes:
            for bf16 in (False, True):
                model = build_model("joint", "unet", encoder, seed=0).train()
                if bf16:
                    model = model.to(memory_format=torch.channels_last)
                opt = torch.optim.Adam(model.parameters(), lr=1e-4)
                g = torch.Generator().manual_seed(0)
                x = torch.randn(batch, 3, s, s, generator=g)
                if bf16:
                    x = x.contiguous(memory_format=torch.channels_last)
                target = {"normals": torch.nn.functional.normalize(torch.randn(batch, 3, s, s, generator=g), dim=1),
                          "boundary": (torch.rand(batch, 1, s, s, generator=g) > 0.9).float()}

                def step():
                    with torch.autocast("cpu", dtype=torch.bfloat16, enabled=bf16):
                        out = model(x)
                    loss, _ = task_loss(out, target)
                    opt.zero_grad(set_to_none=True)
                    loss.backward()
                    opt.step()

                row[f"{s}² {'bf16+cl' if bf16 else 'fp32'}"] = _times_ms(step, repeats, warmup=2)[0] / 1000.0
        rows.append(row)
        print(row, file=sys.stderr, flush=True)
    return rows


def _row_text(row: dict) -> str:
    return "  ".join(f"{k} {v:.1f}" if isinstance(v, float) else f"{k} {v}" for k, v in row.items() if not k.endswith(" cpu"))


def markdown(rows: list[dict], size, threads: int, load: tuple[str, str]) -> str:
    w, h = size
    head = ["encoder", "variant"] + [f"{b} ms" for b in BACKENDS] + [f"≤ {TARGET_MS:.0f} ms (median)"]
    lines = [f"Both maps at {w}x{h} (runs as {-(-w // 32) * 32}x{-(-h // 32) * 32}), {threads} thread(s), "
             f"median wall ms (median CPU ms); load average before/after: {load[0]} / {load[1]}", "",
             "| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for r in rows:
        best = min(r[b] for b in BACKENDS)
        ok = [b.replace("onnxruntime", "ort").replace("torch ", "") for b in BACKENDS if r[b] <= TARGET_MS]
        lines.append(f"| {r['encoder']} | {r['variant']} | " + " | ".join(f"{r[b]:.0f} ({r[b + ' cpu']:.0f})" for b in BACKENDS)
                     + f" | {'yes (' + ', '.join(ok) + ')' if ok else 'NO (best ' + f'{best:.0f})'} |")
    return "\n".join(lines)


def train_markdown(rows: list[dict], batch: int) -> str:
    keys = [k for k in rows[0] if k != "encoder"]
    lines = [f"Training step of the joint U-Net (forward + backward + Adam, batch {batch}), seconds, median", "",
             "| encoder | " + " | ".join(keys) + " |", "|" + "---|" * (len(keys) + 1)]
    for r in rows:
        lines.append(f"| {r['encoder']} | " + " | ".join(f"{r[k]:.3f}" for k in keys) + " |")
    return "\n".join(lines)


def _load() -> str:
    try:
        return " ".join(Path("/proc/loadavg").read_text().split()[:3])
    except OSError:
        return "?"


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--encoders", default=",".join(ENCODERS))
    parser.add_argument("--variants", default=",".join(VARIANTS), help="comma-separated: " + ", ".join(VARIANTS))
    parser.add_argument("--size", default="424x240", help="WxH of the colour image")
    parser.add_argument("--threads", type=int, default=2)
    parser.add_argument("--repeats", type=int, default=9)
    parser.add_argument("--train", action="store_true", help="also time a training step")
    parser.add_argument("--train-sizes", default="128,256")
    parser.add_argument("--train-batch", type=int, default=8)
    parser.add_argument("--no-inference", action="store_true")
    args = parser.parse_args(argv)

    import torch

    torch.set_num_threads(args.threads)
    os.environ.setdefault("OMP_NUM_THREADS", str(args.threads))
    encoders = [e for e in args.encoders.split(",") if e]
    size = tuple(int(v) for v in args.size.lower().split("x"))
    if not args.no_inference:
        before = _load()
        rows = inference_rows(encoders, size, args.threads, args.repeats, [v for v in args.variants.split(",") if v])
        print(markdown(rows, size, args.threads, (before, _load())))
    if args.train:
        before = _load()
        rows = train_rows(encoders, [int(s) for s in args.train_sizes.split(",")], args.train_batch, max(3, args.repeats // 2))
        print()
        print(train_markdown(rows, args.train_batch) + f"\n\nload average before/after: {before} / {_load()}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
