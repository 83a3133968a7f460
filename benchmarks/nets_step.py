"""Seconds per training step of the normal network's U-Net, per encoder and resolution.

    python benchmarks/nets_step.py [--encoders resnet18,timm-tf_efficientnet_lite0,...]
                                   [--sizes 192,256] [--batch 8] [--repeats 5] [--threads N]

One step: forward, 1 - cos loss, backward, Adam, float32 on the CPU, with --threads intra-op
threads (default: all cores), on random input (timing does not depend on it); the median of
--repeats steps after 2 warm-up steps. The EfficientNet-Lite encoders start from their ImageNet
weights (``pretrained=True``) where installed, resnet18 from scratch. Prints a Markdown table
with the CPU seconds of the process beside the wall time and the load average before and after:
other processes on the cores inflate the wall time.
"""

from __future__ import annotations

import argparse
import os
import statistics
import sys
import time
import warnings
from pathlib import Path

ENCODERS = ("resnet18", "timm-tf_efficientnet_lite0", "timm-tf_efficientnet_lite1", "timm-tf_efficientnet_lite2")


def _load() -> str:
    try:
        return " ".join(Path("/proc/loadavg").read_text().split()[:3])
    except OSError:
        return "?"


def step_seconds(encoder: str, size: int, batch: int, repeats: int, warmup: int = 2) -> tuple[float, float, bool]:
    """(median wall seconds of one training step, median CPU seconds of this process (all its
    threads) per step, whether the encoder started from ImageNet weights)."""
    import torch

    from specdepth.nets.losses import task_loss
    from specdepth.nets.models import build_model
    from specdepth.nets.pretrained import has_pretrained

    pretrained = has_pretrained(encoder)
    model = build_model("normals", "unet", encoder, seed=0, pretrained=pretrained).train()
    optimizer = torch.optim.Adam(model.parameters(), lr=1e-4)
    g = torch.Generator().manual_seed(0)
    x = torch.randn(batch, 3, size, size, generator=g)
    target = {"normals": torch.nn.functional.normalize(torch.randn(batch, 3, size, size, generator=g), dim=1)}

    def step() -> None:
        loss, _ = task_loss(model(x), target)
        optimizer.zero_grad(set_to_none=True)
        loss.backward()
        optimizer.step()

    wall, cpu = [], []
    for i in range(warmup + repeats):
        start, start_cpu = time.perf_counter(), time.process_time()
        step()
        if i >= warmup:
            wall.append(time.perf_counter() - start)
            cpu.append(time.process_time() - start_cpu)
    return statistics.median(wall), statistics.median(cpu), pretrained


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--encoders", default=",".join(ENCODERS))
    parser.add_argument("--sizes", default="192,256", help="comma-separated square training resolutions")
    parser.add_argument("--batch", type=int, default=8)
    parser.add_argument("--repeats", type=int, default=5)
    parser.add_argument("--threads", type=int, default=os.cpu_count() or 1)
    args = parser.parse_args(argv)

    import torch

    torch.set_num_threads(args.threads)
    warnings.filterwarnings("ignore", category=DeprecationWarning)  # smp: "timm- encoders are deprecated"
    encoders = [e for e in args.encoders.split(",") if e]
    sizes = [int(s) for s in args.sizes.split(",") if s]
    before = _load()
    rows = []
    for encoder in encoders:
        cells, init = [], "scratch"
        for size in sizes:
            seconds, cpu, pretrained = step_seconds(encoder, size, args.batch, args.repeats)
            init = "ImageNet" if pretrained else "scratch"
            cells.append(f"{seconds:.2f} ({cpu:.2f})")
            print(f"{encoder} {size}²: {seconds:.3f} s/step, {cpu:.3f} CPU s", file=sys.stderr, flush=True)
        rows.append(f"| {encoder} | {init} | " + " | ".join(cells) + " |")
    print(f"U-Net training step (forward + backward + Adam, batch {args.batch}, float32, {args.threads} threads), "
          f"wall seconds (CPU seconds of all threads), median of {args.repeats} after 2 warm-up steps; "
          f"load average before/after: {before} / {_load()}\n")
    print("| encoder | init | " + " | ".join(f"{s}² s/step" for s in sizes) + " |")
    print("|" + "---|" * (len(sizes) + 2))
    print("\n".join(rows))
    return 0


if __name__ == "__main__":
    sys.exit(main())
