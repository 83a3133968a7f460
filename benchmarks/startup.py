"""How fast specdepth starts: ``specdepth --version``, ``--help`` and ``complete --help`` as whole
processes (median of --runs), and the per-frame time of a first and a second ``specdepth demo``
after numba's cache is wiped and the install step (``python -m specdepth.depth._kernels``) ran,
with the number of files the first demo added to numba's cache (0: it compiled nothing).

    python benchmarks/startup.py [--runs 7] [--demo-repeats 1] [--baseline OLD/src] [--no-demo]

Prints a Markdown table (demo figures: the median over --demo-repeats wipes). ``--baseline`` times another tree the same way beside this one (e.g. an
older commit unpacked with ``git archive REV | tar -x -C OLD``; its first demo has no install
step to run if it predates it). Processes run as an installed package does: bytecode cached
(``PYTHONPYCACHEPREFIX`` in a temporary folder, ``PYTHONDONTWRITEBYTECODE`` unset), one untimed
run first. Targets (issue 16): ``--version`` and ``--help`` <= 0.3 s; the first demo's per-frame
time within 20 % of the second's. Other processes on the machine inflate every figure: the
table states the load average.
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
COMMANDS = (("--version",), ("--help",), ("complete", "--help"))


def _env(src: Path, tmp: Path, numba_cache: Path | None = None) -> dict:
    env = {k: v for k, v in os.environ.items() if k != "PYTHONDONTWRITEBYTECODE"}
    env["PYTHONPATH"] = str(src)
    env["PYTHONPYCACHEPREFIX"] = str(tmp / "pycache")
    if numba_cache is not None:
        env["NUMBA_CACHE_DIR"] = str(numba_cache)
    return env


def _specdepth(*args: str) -> list[str]:
    return [sys.executable, "-c", "import sys; from specdepth.cli.main import main; sys.exit(main())", *args]


def _wall(cmd: list[str], env: dict) -> float:
    start = time.perf_counter()
    subprocess.run(cmd, env=env, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, check=True)
    return time.perf_counter() - start


def startup_times(src: Path, tmp: Path, runs: int) -> dict[str, float]:
    """Median whole-process seconds of each of COMMANDS."""
    env = _env(src, tmp)
    out = {}
    for args in COMMANDS:
        _wall(_specdepth(*args), env)  # writes the bytecode cache
        out[" ".join(args)] = statistics.median(_wall(_specdepth(*args), env) for _ in range(runs))
    return out


def demo_times(src: Path, tmp: Path) -> dict[str, float]:
    """Seconds per frame (the demo's mean ``total``) of a first and a second demo after a fresh
    numba cache and the install step, the install step's own seconds (NaN where the tree has
    none) and the files the first demo added to the cache."""
    cache = tmp / "numba"
    shutil.rmtree(cache, ignore_errors=True)
    cache.mkdir()
    env = _env(src, tmp, cache)
    install = float("nan")
    if 'if __name__ == "__main__"' in (src / "specdepth" / "depth" / "_kernels.py").read_text():
        install = _wall([sys.executable, "-m", "specdepth.depth._kernels"], env)
    before = sum(1 for _ in cache.rglob("*.nb*"))
    per_frame, added = [], 0
    for run in ("first", "second"):
        out = tmp / f"demo_{run}"
        shutil.rmtree(out, ignore_errors=True)
        _wall(_specdepth("demo", "-o", str(out)), env)
        frames = json.loads((out / "metrics.json").read_text())["per_frame"]
        per_frame.append(statistics.fmean(f["timings"]["total"] for f in frames))
        if run == "first":
            added = sum(1 for _ in cache.rglob("*.nb*")) - before
    return {"install": install, "first": per_frame[0], "second": per_frame[1], "compiled": added}


def _s(x: float) -> str:
    return "—" if x != x else f"{x:.2f} s"


def _median(runs: list[dict]) -> dict:
    return {k: statistics.median(r[k] for r in runs) for k in runs[0]}


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--runs", type=int, default=7, help="timed runs per command (default 7)")
    ap.add_argument("--baseline", type=Path, default=None, metavar="SRC",
                    help="the src/ folder of another tree to time beside this one")
    ap.add_argument("--demo-repeats", type=int, default=1, metavar="N",
                    help="wipe the cache and run the two demos N times; medians (default 1)")
    ap.add_argument("--no-demo", action="store_true", help="leave out the demo runs")
    args = ap.parse_args()
    trees = {"this tree": ROOT / "src"}
    if args.baseline is not None:
        trees[f"baseline ({args.baseline})"] = args.baseline.resolve()
    load_before = os.getloadavg()[0]
    results = {}
    for name, src in trees.items():
        with tempfile.TemporaryDirectory(prefix="specdepth-startup-") as tmp:
            results[name] = startup_times(src, Path(tmp), args.runs)
            if not args.no_demo:
                demos = _median([demo_times(src, Path(tmp)) for _ in range(args.demo_repeats)])
                results[name].update({f"demo {k}": v for k, v in demos.items()})
    rows = [(f"`specdepth {' '.join(c)}` (median of {args.runs})", " ".join(c)) for c in COMMANDS]
    if not args.no_demo:
        rows += [("install step `python -m specdepth.depth._kernels` (fresh numba cache)", "demo install"),
                 ("first `specdepth demo` after it, s per frame", "demo first"),
                 ("kernel cache files the first demo wrote (0: it compiled nothing)", "demo compiled"),
                 ("second `specdepth demo`, s per frame", "demo second")]
    print("| | " + " | ".join(trees) + " |")
    print("|---|" + "---|" * len(trees))
    for label, key in rows:
        print(f"| {label} | " + " | ".join(str(int(results[t][key])) if key == "demo compiled" else _s(results[t][key])
                                          for t in trees) + " |")
    if not args.no_demo:
        print("| first / second demo | " + " | ".join(f"{results[t]['demo first'] / results[t]['demo second']:.2f}"
                                                    for t in trees) + " |")
    print(f"\n{os.cpu_count()} CPUs, load average {load_before:.1f} before and {os.getloadavg()[0]:.1f} after; "
          f"Python {sys.version.split()[0]}.")
    return 0


if __name__ == "__main__":
    sys.exit(main())
