"""Cost of the D435 simulation (issue 4): the rule level per frame, and the stereo level's IR
pair against the sample's own colour render.

    python benchmarks/sensor.py [-n 3] [--camera d435_848x480] [--samples 16] [--repeats 10]
    python benchmarks/sensor.py --analytic [--camera d435_848x480] [--repeats 10]

--analytic needs no Blender: it times the rule level alone on a ray-cast scene (a table and
three spheres: mirror, satin, matte; target 0.2 s per frame at 848x480 on a quiet machine).
Otherwise it renders N tabletop samples (seed 0, index 0..N-1) of the camera preset in one process and prints
Markdown tables:
- rules: wall-seconds of :func:`specdepth.sensor.rules.simulate_rules` per frame (median of
  ``--repeats`` calls on each sample; the first call, which loads the compiled kernels, is not
  counted);
- stereo: CPU-seconds (``time.process_time``, every thread of the process) of the colour render
  (:func:`render_passes`: build, physics, Cycles, pass EXR), of the IR pair
  (:func:`render_ir_pair`: two Cycles renders under the dot projector) and of the matching
  (:func:`stereo_raw_depth`: SGBM, triangulation, alignment to colour), and the IR pair's
  cost as a multiple of the colour render's (target <= 3x).
"""

from __future__ import annotations

import argparse
import statistics
import tempfile
import time
from pathlib import Path


# (centre m, radius m, (metallic, roughness)) on the table z = 0, seen from (0, -0.4, 0.35)
SPHERES = (((0.0, 0.0, 0.04), 0.04, (1.0, 0.03)), ((0.08, 0.03, 0.03), 0.03, (0.0, 0.2)),
           ((-0.08, 0.02, 0.03), 0.03, (0.0, 0.9)))


def analytic_sample(camera: str) -> dict:
    """SPHERES on a matte table, ray cast at the camera preset (the rule-level tests' scene)."""
    from specdepth.scene import preset
    from specdepth.scene.analytic.spheres import spheres_on_table

    return spheres_on_table(preset(camera), (0.0, -0.4, 0.35), (0.0, 0.0, 0.02), spheres=SPHERES, preset_name=camera)


def analytic(camera: str, repeats: int) -> None:
    from specdepth.sensor.rules import simulate_rules

    sample = analytic_sample(camera)
    t = time.perf_counter()
    out = simulate_rules(sample)
    first = time.perf_counter() - t  # loads (or compiles) the numba kernels
    times = []
    for _ in range(repeats):
        t = time.perf_counter()
        simulate_rules(sample)
        times.append(time.perf_counter() - t)
    h, w = out.shape
    print(f"rule level on the analytic scene (table + {len(SPHERES)} spheres), {camera} ({w}x{h}), "
          f"valid {(out > 0).mean():.3f}\n")
    print("| wall-s per frame | first call | median | min | max |")
    print("|---|---|---|---|---|")
    print(f"| {repeats} calls | {first:.3f} | {statistics.median(times):.3f} | {min(times):.3f} | {max(times):.3f} |")


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("-n", type=int, default=3)
    ap.add_argument("--camera", default="d435_848x480")
    ap.add_argument("--samples", type=int, default=16)
    ap.add_argument("--repeats", type=int, default=10)
    ap.add_argument("--analytic", action="store_true", help="the rule level alone on a ray-cast scene, no Blender")
    args = ap.parse_args(argv)
    if args.analytic:
        return analytic(args.camera, args.repeats)

    import bpy  # noqa: F401 - paid once, not counted

    from specdepth.io.intrinsics import intrinsics_from_dict
    from specdepth.scene import SamplingSettings, sample_tabletop
    from specdepth.scene.blender.ir import render_ir_pair
    from specdepth.scene.blender.render import render_passes, render_sample
    from specdepth.scene.sample import read_sample
    from specdepth.sensor.rules import simulate_rules
    from specdepth.sensor.stereo import stereo_raw_depth

    settings = SamplingSettings(camera=args.camera, render_samples=args.samples, denoise=True)
    rules_s, rows = [], []
    with tempfile.TemporaryDirectory(prefix="specdepth-bench-sensor-") as tmp:
        for i in range(args.n):
            d = sample_tabletop(0, i, settings)
            sample = read_sample(render_sample(d, Path(tmp) / f"{i:06d}"))
            simulate_rules(sample)  # loads the cached numba kernels
            times = []
            for _ in range(args.repeats):
                t = time.perf_counter()
                simulate_rules(sample)
                times.append(time.perf_counter() - t)
            rules_s.append(statistics.median(times))

            with tempfile.TemporaryDirectory() as work:
                c0 = time.process_time()
                handles, _ = render_passes(d, Path(work))
                c1 = time.process_time()
                left, right = render_ir_pair(handles, d)
                c2 = time.process_time()
                k = intrinsics_from_dict(d["camera"]["intrinsics"])
                stereo_raw_depth(left, right, k, d["camera"].get("preset"))
                c3 = time.process_time()
            rows.append({"colour": c1 - c0, "ir": c2 - c1, "match": c3 - c2})

    k = settings.intrinsics()
    print(f"{args.n} tabletop samples, {args.camera} ({k.width}x{k.height}), {args.samples} spp\n")
    print("| rules level | median | max |")
    print("|---|---|---|")
    print(f"| wall-s per frame | {statistics.median(rules_s):.3f} | {max(rules_s):.3f} |\n")
    print("| stereo level, CPU-s per sample | mean | median |")
    print("|---|---|---|")
    for key, label in (("colour", "colour render (build + physics + Cycles)"), ("ir", "IR pair (2 Cycles renders)"),
                       ("match", "SGBM + triangulation + alignment")):
        v = [r[key] for r in rows]
        print(f"| {label} | {statistics.mean(v):.2f} | {statistics.median(v):.2f} |")
    ratios = [(r["ir"] + r["match"]) / r["colour"] for r in rows]
    print(f"| **stereo level / colour render** | {statistics.mean(ratios):.2f}x | {statistics.median(ratios):.2f}x |")


if __name__ == "__main__":
    main()
