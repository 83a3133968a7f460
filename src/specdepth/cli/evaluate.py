"""``specdepth evaluate``: every baseline, the pipeline and its ablations on datasets with ground
truth, in one run, into a report folder (metrics.json, report.md, figures). Resumable: per-frame
results are cached in REPORT_DIR/frames and reused when the settings are the same."""

from __future__ import annotations

import argparse
import shlex
from dataclasses import replace
from pathlib import Path
from typing import TYPE_CHECKING

from specdepth.cli.complete import REMOVAL_CHOICES, add_network_options
from specdepth.cli.options import at_least, deprecated
from specdepth.errors import InputError

if TYPE_CHECKING:
    from specdepth.eval.suite import DatasetSpec

REAL_KINDS = ("cleargrasp",)


def add_parser(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("evaluate", help="measure the pipeline, its ablations and the baselines against ground truth",
                       description="Run raw depth, Telea inpainting, nearest and joint-bilateral fill, Zhang & "
                                   "Funkhouser's optimisation, the full pipeline, each removal step ablated and "
                                   "the oracle (true normals/boundaries) on every frame; write metrics.json, "
                                   "report.md and figures. An interrupted run continues where it stopped.")
    p.add_argument("--data", type=Path, action="append", default=[], metavar="DIR",
                   help="a dataset made by specdepth generate --sensor (raw_depth.png + ground truth); repeatable")
    p.add_argument("--real", nargs=2, action="append", default=[], metavar=("KIND", "DIR"),
                   help="real frames with ground truth: 'cleargrasp DIR' (N-transparent-depth-img.exr raw, "
                        "N-opaque-depth-img.exr truth, N-mask.png, camera_intrinsics.yaml); repeatable")
    p.add_argument("-o", "--output", type=Path, required=True, metavar="REPORT_DIR", help="report folder")
    count = p.add_argument("--count", type=int, default=None, metavar="N",
                           help="only the first N frames of each dataset")
    deprecated(p, count, "--limit")
    add_network_options(p)
    p.add_argument("--removal", choices=REMOVAL_CHOICES, default="learned",
                   help="the removal of the row 'full pipeline' (default learned, the shipped default); the other "
                        "rows are the same whatever it is")
    p.add_argument("--boundary-threshold", type=float, default=None, metavar="P",
                   help="boundary probability threshold of the removal (default: the network's own, from its model "
                        "card; Otsu's when it has none)")
    p.add_argument("--figures", type=int, default=3, metavar="N", help="figures for the first N frames of each dataset (default 3)")
    p.set_defaults(run=run)


def _dataset_specs(args: argparse.Namespace) -> list[DatasetSpec]:
    """Every dataset's frames, listed (and their files checked) before anything is written."""
    from specdepth.eval.datasets import cleargrasp_sources, generator_sources
    from specdepth.eval.suite import DatasetSpec

    if not args.data and not args.real:
        raise InputError("nothing to evaluate: pass --data DIR and/or --real cleargrasp DIR")
    at_least(args.count, 1, "--count")
    if args.figures < 0:
        raise InputError(f"--figures must be 0 or more, got {args.figures}")
    specs: list[DatasetSpec] = []
    names: set[str] = set()

    def unique(name: str) -> str:
        base, i = name, 2
        while name in names:
            name, i = f"{base}-{i}", i + 1
        names.add(name)
        return name

    for root in args.data:
        name = unique(root.resolve().name or "data")
        specs.append(DatasetSpec(name, "generator", root, generator_sources(root, name, args.count)))
    for kind, root in args.real:
        if kind not in REAL_KINDS:
            raise InputError(f"--real {kind}: unknown kind; supported: {', '.join(REAL_KINDS)}")
        name = unique(kind)
        specs.append(DatasetSpec(name, kind, Path(root), cleargrasp_sources(root, name, args.count)))
    return specs


def command_line(args: argparse.Namespace) -> str:
    """The command as the report records it (options that differ from their defaults)."""
    words = ["specdepth", "evaluate"]
    for root in args.data:
        words += ["--data", str(root)]
    for kind, root in args.real:
        words += ["--real", kind, str(root)]
    words += ["-o", str(args.output)]
    for option, value, default in (("--count", args.count, None), ("--weights", args.weights, None),
                                   ("--network-scale", args.network_scale, "matched"),
                                   ("--removal", args.removal, "learned"),
                                   ("--boundary-threshold", args.boundary_threshold, None),
                                   ("--figures", args.figures, 3)):
        if value != default:
            words += [option, str(value)]
    return " ".join(shlex.quote(w) for w in words)


def run(args: argparse.Namespace) -> int:
    from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn, TimeRemainingColumn

    from specdepth import __version__
    from specdepth.cli.checks import prepare_output_dir
    from specdepth.cli.complete import compile_kernels, load_guidance, network_scale_arg
    from specdepth.cli.console import console
    from specdepth.depth.cleanup import CleanupConfig
    from specdepth.eval.runner import Evaluator
    from specdepth.eval.suite import run_suite
    from specdepth.pipeline import CorrectionConfig
    from specdepth.pipeline.guidance import check_card_heads

    specs = _dataset_specs(args)
    if args.output.exists() and not args.output.is_dir():
        raise InputError(f"{args.output}: the output folder is a file; pass a folder with -o")
    try:
        config = CorrectionConfig(removal=args.removal, cleanup=CleanupConfig(boundary_threshold=args.boundary_threshold))
    except ValueError as err:
        raise InputError(f"--boundary-threshold: {err}") from None
    scale = network_scale_arg(args.network_scale)
    check_card_heads(args.weights, replace(config, removal="learned").needed_heads(), "the evaluation's learned rows")
    compile_kernels()
    # every method runs, the learned removal's ablations too: the network needs its heads whatever --removal says
    predictor = load_guidance(args.weights, scale, args.threads)
    config = config.for_network_boundaries(predictor.boundary_threshold)
    out_dir = prepare_output_dir(args.output, [], ())
    evaluator = Evaluator(predictor.predict, config, describe=predictor.describe())
    total = sum(len(s.sources) for s in specs)
    columns = (TextColumn("{task.description}"), BarColumn(), MofNCompleteColumn(), TimeElapsedColumn(),
               TextColumn("eta"), TimeRemainingColumn())
    with Progress(*columns, console=console, transient=False) as bar:
        task = bar.add_task("evaluating", total=total)
        result = run_suite(specs, out_dir, evaluator, figures=args.figures,
                           progress=lambda dataset, frame: bar.update(task, advance=1, description=f"{dataset} {frame}"),
                           context={"command": command_line(args), "version": __version__})
    for row in result["targets"]:
        mark = "[green]met[/green]" if row["met"] else "[red]missed[/red]"
        console.print(f"  {row['dataset']}: {row['target']}: {mark}")
    console.print(f"report: [bold]{out_dir / 'report.md'}[/bold]; metrics: {out_dir / 'metrics.json'}")
    return 0
