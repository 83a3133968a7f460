"""Benchmark of the depth-completion solvers: the exact direct solve (the reference) against the
multigrid-preconditioned CG, on generated scenes with known depth.

    python benchmarks/solver.py [--sizes 424x240,640x480,848x480,1280x720] [--repeats 5]

For each size and solver a fresh process loads the inputs (saved as .npy), warms the compiled
kernels up on a tiny problem, then times ``complete_depth`` from loaded arrays (assembly, warm
start and solve included). Wall time is the median of --repeats runs (the direct solve runs
once at 848x480 and above: it takes seconds). Peak memory is the process's peak RSS, and the
part the solve added on top of the process before it. Errors are over the pixels that were
holes: against the ground truth, and against the exact minimiser of the same energy.
Targets (issue 2): multigrid <= 0.03 s at 424x240, <= 0.10 s at 640x480, <= 0.35 s at
1280x720; <= 250 MB at 424x240; hole RMSE vs the exact minimiser <= 0.5 mm on every case.
Run it on a quiet machine: other processes on the 2 cores wreck the timings.
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np

KINDS = ("holes", "large_hole", "sparse")
TARGET_S = {(424, 240): 0.03, (640, 480): 0.10, (1280, 720): 0.35}


def _rss_mb() -> float:
    with open("/proc/self/status") as f:
        for line in f:
            if line.startswith("VmRSS:"):
                return int(line.split()[1]) / 1024.0
    return float("nan")


def child(case_dir: Path, method: str, repeats: int) -> None:
    """Runs in a fresh process: time one solver on every case in ``case_dir``; prints JSON."""
    import time

    from specdepth.camera import Intrinsics
    from specdepth.depth.complete import complete_depth
    from specdepth.scene.analytic import make_solver_case

    warm = make_solver_case("holes", 48, 32, 0)  # loads the compiled kernels from the cache
    complete_depth(warm.depth_observed, warm.normals, warm.boundary, warm.intrinsics, method=method)
    cases = {}
    for kind in KINDS:
        d = case_dir / kind
        cases[kind] = ({name: np.load(d / f"{name}.npy") for name in ("observed", "normals", "boundary")},
                       Intrinsics(**json.loads((d / "intrinsics.json").read_text())))
    base_mb = _rss_mb()
    out = {}
    for kind, (arrays, k) in cases.items():
        times = []
        for _ in range(repeats):
            t = time.perf_counter()
            result = complete_depth(arrays["observed"], arrays["normals"], arrays["boundary"], k, method=method)
            times.append(time.perf_counter() - t)
        np.save(case_dir / kind / f"result_{method}.npy", result.depth)
        out[kind] = {"seconds": float(np.median(times)), "runs": repeats, "iterations": result.iterations,
                     "converged": result.converged}
    peak_mb = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0
    print(json.dumps({"cases": out, "peak_mb": peak_mb, "solve_mb": peak_mb - base_mb}))


def write_cases(case_dir: Path, width: int, height: int, seed: int) -> dict:
    from specdepth.scene.analytic import make_solver_case

    truths = {}
    for kind in KINDS:
        case = make_solver_case(kind, width, height, seed, noisy=(kind == "holes"))
        d = case_dir / kind
        d.mkdir(parents=True)
        np.save(d / "observed.npy", case.depth_observed)
        np.save(d / "normals.npy", case.normals)
        np.save(d / "boundary.npy", case.boundary)
        (d / "intrinsics.json").write_text(json.dumps(case.intrinsics.to_dict()))
        truths[kind] = (case.truth, ~case.observed)
    return truths


def run_child(case_dir: Path, method: str, repeats: int) -> dict:
    cmd = [sys.executable, __file__, "--child", str(case_dir), "--method", method, "--repeats", str(repeats)]
    done = subprocess.run(cmd, check=True, capture_output=True, text=True, env=dict(os.environ))
    return json.loads(done.stdout.strip().splitlines()[-1])


def rmse_mm(a: np.ndarray, b: np.ndarray, mask: np.ndarray) -> float:
    return 1000.0 * float(np.sqrt(np.mean((a[mask].astype(np.float64) - b[mask]) ** 2)))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--sizes", default="424x240,640x480,848x480,1280x720")
    parser.add_argument("--repeats", type=int, default=5)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--child", type=Path, help=argparse.SUPPRESS)
    parser.add_argument("--method", help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.child:
        child(args.child, args.method, args.repeats)
        return
    rows = []
    print("| size | case | holes % | solver | wall s (median) | iterations | peak RSS MB | solve MB | "
          "hole RMSE vs truth mm | hole MAE vs truth mm | hole RMSE vs exact mm | target |")
    print("|---|---|---|---|---|---|---|---|---|---|---|---|")
    for size in args.sizes.split(","):
        w, h = (int(v) for v in size.split("x"))
        with tempfile.TemporaryDirectory() as tmp:
            case_dir = Path(tmp)
            truths = write_cases(case_dir, w, h, args.seed)
            direct = run_child(case_dir, "direct", args.repeats if w * h < 400_000 else 1)
            fast = run_child(case_dir, "multigrid", args.repeats)
            for kind in KINDS:
                truth, holes = truths[kind]
                exact = np.load(case_dir / kind / "result_direct.npy")
                for name, res in (("direct (SuperLU)", direct), ("multigrid PCG", fast)):
                    method = "direct" if name.startswith("direct") else "multigrid"
                    depth = np.load(case_dir / kind / f"result_{method}.npy")
                    c = res["cases"][kind]
                    target = TARGET_S.get((w, h))
                    verdict = ""
                    if method == "multigrid":
                        ok_time = target is None or c["seconds"] <= target
                        ok_err = rmse_mm(depth, exact, holes) <= 0.5
                        verdict = ("≤ %.2f s: %s; " % (target, "yes" if ok_time else "NO") if target else "") + \
                                  ("≤ 0.5 mm: %s" % ("yes" if ok_err else "NO"))
                    mae = 1000.0 * float(np.mean(np.abs(depth[holes].astype(np.float64) - truth[holes])))
                    print(f"| {w}x{h} | {kind} | {100 * holes.mean():.1f} | {name} | {c['seconds']:.4f} "
                          f"({c['runs']} run{'s' if c['runs'] > 1 else ''}) | {c['iterations']} | {res['peak_mb']:.0f} | "
                          f"{res['solve_mb']:.0f} | {rmse_mm(depth, truth, holes):.2f} | {mae:.2f} | "
                          f"{rmse_mm(depth, exact, holes):.4f} | {verdict} |", flush=True)
                    rows.append((w, h, kind, method, c["seconds"]))


if __name__ == "__main__":
    main()
