"""Whole-sample generation cost: N tabletop samples in one long-running process.

    python benchmarks/generate.py [-n 10] [--size 256] [--samples 16] [--no-denoise] [--threads T]
                                  [--sensor rules|stereo] [--transparent-fraction F]

Renders samples (seed 0, index 0..N-1, train split) at SIZE x SIZE into a temporary folder and
prints a Markdown table: CPU-seconds per stage (build, physics, render, write), total CPU-s and
wall-s per sample (mean, median), samples per core-hour, peak RSS and RSS growth from sample 1
to N. ``import bpy`` is paid before the first sample and not counted. CPU time is
``time.process_time`` (all threads of this process, so Cycles' render threads are included).

Stages: build = scene construction (build_scene minus settle); physics = rigid-body settle;
render = render configuration + Cycles + reading the pass EXR (and the depth behind the glass);
write = converting and writing the sample's files (and the sensor simulation, with --sensor).
"""

from __future__ import annotations

import argparse
import json
import resource
import statistics
import tempfile
import time
from pathlib import Path


def _rss_mb() -> float:
    with open("/proc/self/statm") as f:
        return int(f.read().split()[1]) * resource.getpagesize() / 2**20


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("-n", type=int, default=10)
    ap.add_argument("--size", type=int, default=256)
    ap.add_argument("--samples", type=int, default=16)
    ap.add_argument("--no-denoise", action="store_true")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--threads", type=int, default=None, help="Cycles threads (default: the render module's)")
    ap.add_argument("--sensor", choices=("rules", "stereo"), default=None, help="simulate the D435 too")
    ap.add_argument("--transparent-fraction", type=float, default=None,
                    help="expected share of transparent objects (default: the generator's)")
    args = ap.parse_args(argv)

    t_import = time.perf_counter()
    import bpy  # noqa: F401 - paid once

    import_s = time.perf_counter() - t_import
    from specdepth.scene import SamplingSettings, custom, sample_tabletop
    from specdepth.scene.blender import build as build_mod
    from specdepth.scene.blender import cycles as cycles_mod
    from specdepth.scene.blender import render as render_mod

    if args.threads is not None:
        cycles_mod.THREADS = args.threads
    acc: dict[str, float] = {}

    def timed(name, fn):
        def wrapper(*a, **k):
            t = time.process_time()
            try:
                return fn(*a, **k)
            finally:
                acc[name] = acc.get(name, 0.0) + time.process_time() - t
        return wrapper

    build_mod.settle = timed("physics", build_mod.settle)
    render_mod.build_scene = timed("build+physics", render_mod.build_scene)
    render_mod.render_passes = timed("passes", render_mod.render_passes)

    # The default camera (square256, 39.6 deg FOV); other sizes keep its field of view.
    camera = "square256" if args.size == 256 else custom(args.size, args.size, 39.6)
    extra = {} if args.transparent_fraction is None else {"transparent_fraction": args.transparent_fraction}
    settings = SamplingSettings(camera=camera, render_samples=args.samples, denoise=not args.no_denoise,
                                sensor=args.sensor, **extra)
    rows = []
    rest = []
    with tempfile.TemporaryDirectory(prefix="specdepth-bench-") as tmp:
        for i in range(args.n):
            d = sample_tabletop(args.seed, i, settings)
            acc.clear()
            c0, w0 = time.process_time(), time.perf_counter()
            out = render_mod.render_sample(d, Path(tmp) / f"{i:05d}")
            c1, w1 = time.process_time(), time.perf_counter()
            settled = json.loads((out / "scene.json").read_text())["settled"]
            rest.append(max(p["rest_displacement_m"] for p in settled))
            rows.append({
                "build": acc["build+physics"] - acc["physics"], "physics": acc["physics"],
                "render": acc["passes"] - acc["build+physics"], "write": (c1 - c0) - acc["passes"],
                "total": c1 - c0, "wall": w1 - w0, "rss": _rss_mb(), "objects": len(d["objects"]),
            })
    peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024

    def stat(key):
        v = [r[key] for r in rows]
        return statistics.mean(v), statistics.median(v)

    print(f"{args.n} tabletop samples, {args.size}x{args.size}, {args.samples} spp, "
          f"denoise {'off' if args.no_denoise else 'on'}, threads {cycles_mod.THREADS}, sensor {args.sensor}, "
          f"transparent fraction {settings.transparent_fraction:.2f}; "
          f"import bpy {import_s:.2f} s (not counted); objects per sample "
          f"{min(r['objects'] for r in rows)}-{max(r['objects'] for r in rows)}; "
          f"max rest displacement {max(rest) * 1000:.3f} mm\n")
    print("| per sample | mean | median |")
    print("|---|---|---|")
    for key, label in (("build", "build CPU-s"), ("physics", "physics CPU-s"), ("render", "render CPU-s"),
                       ("write", "write CPU-s"), ("total", "**total CPU-s**"), ("wall", "wall-s")):
        m, md = stat(key)
        print(f"| {label} | {m:.3f} | {md:.3f} |")
    m, md = stat("total")
    print(f"| samples per core-hour | {3600 / m:.0f} | {3600 / md:.0f} |")
    print(f"\npeak RSS {peak:.0f} MB; RSS after sample 1 {rows[0]['rss']:.0f} MB, after sample {args.n} "
          f"{rows[-1]['rss']:.0f} MB (growth {rows[-1]['rss'] - rows[0]['rss']:+.0f} MB)")


if __name__ == "__main__":
    main()
