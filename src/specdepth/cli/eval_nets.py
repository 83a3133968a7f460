"""``specdepth eval-nets``: score trained normal/boundary networks on a generated dataset and,
optionally, on ClearGrasp's real D435 frames (ground-truth normals).

Normals: mean, median, % below 11.25/22.5/30 degrees, pooled over pixels and averaged per image,
on all pixels, the table, the objects and each material class (samples with mask.png), and on
ClearGrasp's frames over all pixels and the glass. Boundaries: precision/recall/F1 at 2 px
tolerance (threshold 0.5), ODS and OIS F. Raw-depth reliability (samples with raw_depth.png,
ClearGrasp's raw and true depth): the share of pixels whose raw depth is missing or wrong and the
"raw depth is missing" baseline's P/R/F1/AUC. Definitions: :mod:`specdepth.metrics`. ``.onnx``
weights run with ONNX Runtime (no PyTorch needed).

``--task material``: the material network on datasets of ``specdepth generate --mode material``
(``--data`` and each ``--extra-data``, e.g. held-out seeds and held-out shapes): MSE over the
outputs and samples and MAE per parameter (thesis IV.3; :mod:`specdepth.metrics.material`).
"""

from __future__ import annotations

import argparse
from pathlib import Path

from specdepth.cli.options import at_least, deprecated, resolution
from specdepth.extras import require_extra
from specdepth.errors import InputError


def add_parser(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "eval-nets", help="metrics of trained normal/boundary networks on a dataset (and ClearGrasp real frames)",
        description="Run the networks on every sample of --data at its stored size and report normal angle errors "
                    "(pooled and per image; all pixels, table, objects, each material class), boundary P/R/F1 at 2 px "
                    "and ODS F, and where samples have raw_depth.png the share of raw depth that is missing or wrong; "
                    "with --cleargrasp the same on ClearGrasp's real D435 frames (all pixels and the glass).")
    p.add_argument("--task", choices=("maps", "material"), default="maps",
                   help="maps: normal/boundary networks (default); material: the material network (MSE and MAE per "
                        "parameter on --data and every --extra-data)")
    p.add_argument("--extra-data", type=Path, action="append", default=[], metavar="DIR",
                   help="material: a further dataset to score (e.g. held-out shapes); repeatable")
    p.add_argument("--weights", type=Path, action="append", required=True, metavar="W",
                   help="<name>.safetensors or <name>.onnx with its model card; give it twice for a normals and a "
                        "boundaries network")
    p.add_argument("--data", type=Path, metavar="DIR", help="dataset folder (specdepth generate output)")
    p.add_argument("--cleargrasp", type=Path, metavar="DIR",
                   help="ClearGrasp folder (N-transparent-rgb-img.jpg, N-normals.exr, N-mask.png)")
    p.add_argument("--cleargrasp-size", default="424x240", metavar="WxH",
                   help="resize ClearGrasp frames to WxH (or S, square) before inference, or 'native' (default 424x240, "
                        "the thesis' D435 stream)")
    p.add_argument("--backend", choices=("auto", "torch", "onnx"), default="auto",
                   help="auto: ONNX Runtime for .onnx, PyTorch for .safetensors")
    p.add_argument("--bf16", action="store_true", help="PyTorch backend: bfloat16 autocast + channels_last")
    p.add_argument("--threads", type=int, default=None, metavar="T", help="inference threads")
    count = p.add_argument("--count", type=int, default=None, metavar="N", help="only the first N samples of --data")
    deprecated(p, count, "--max-samples")
    p.add_argument("--per-image", action="store_true", help="also write per-image rows into the JSON")
    output = p.add_argument("-o", "--output", type=Path, default=None, metavar="JSON",
                            help="write all results to this JSON file")
    deprecated(p, output, "--json")
    p.add_argument("--examples", type=Path, default=None, metavar="PNG",
                   help="maps: also write a sheet of example predictions of --data (colour | true normals | predicted | "
                        "angle error | true boundaries | predicted probability)")
    p.add_argument("--examples-count", type=int, default=6, metavar="N",
                   help="samples on the --examples sheet, spread evenly over the dataset (default 6)")
    p.set_defaults(run=run)


def _predictor(args):
    from specdepth.nets.predict import CombinedPredictor, load_predictor

    normals = boundary = None
    for path in args.weights:
        predictor = load_predictor(path, args.backend, bf16=args.bf16, threads=args.threads)
        if "normals" in predictor.outputs and normals is None:
            normals = predictor
        if "boundary" in predictor.outputs and boundary is None:
            boundary = predictor
    if normals is boundary:
        return normals, tuple(o for o in normals.outputs if o in ("normals", "boundary"))
    combined = CombinedPredictor(normals, boundary)
    return combined, combined.outputs


def run(args: argparse.Namespace) -> int:
    from specdepth.cli.console import console
    from specdepth.io.jsonfile import write_json

    if args.task == "material":
        return run_material(args)
    if args.data is None and args.cleargrasp is None:
        raise InputError("give --data DIR and/or --cleargrasp DIR to evaluate on")
    at_least(args.count, 1, "--count")
    _check_output_file(args.output, "a JSON file path")
    _check_output_file(args.examples, "a PNG file path")
    if args.examples is not None and (args.data is None or args.examples_count < 1):
        raise InputError("--examples needs --data DIR and --examples-count >= 1")
    size = None
    if args.cleargrasp is not None and args.cleargrasp_size != "native":
        size = resolution(args.cleargrasp_size, "--cleargrasp-size")
    folders = None
    if args.data is not None:
        from specdepth.nets.samples import find_samples

        folders = find_samples(args.data, None, args.count)  # the folder is checked before loading networks
    predictor, outputs = _predictor(args)
    report: dict = {"weights": [str(p) for p in args.weights], "outputs": list(outputs)}
    if folders is not None:
        from specdepth.nets.evaluate import evaluate_folders
        from specdepth.nets.samples import find_samples

        task = "joint" if set(outputs) == {"normals", "boundary"} else ("normals" if "normals" in outputs else "boundaries")
        folders = find_samples(args.data, task, args.count, inputs=predictor.layout)
        from rich.progress import Progress

        with Progress(console=console, transient=True) as progress:
            bar = progress.add_task(f"evaluating {len(folders)} samples", total=len(folders))
            metrics = evaluate_folders(predictor.predict_all, folders, outputs,
                                       progress=lambda i: progress.update(bar, completed=i),
                                       depth_input=predictor.layout == "rgbd")
        report["data"] = {"path": str(args.data), "samples": len(folders), **metrics.result(per_image=args.per_image)}
        if args.examples is not None:
            _write_examples(args.examples, predictor, folders, task, args.examples_count)
            console.print(f"examples: [bold]{args.examples}[/bold]")
    if args.cleargrasp is not None:
        if "normals" not in outputs:
            raise InputError("--cleargrasp scores normals; give a normals or joint network")
        from specdepth.nets.evaluate import evaluate_cleargrasp

        report["cleargrasp"] = evaluate_cleargrasp(predictor.predict_all, args.cleargrasp, size,
                                                   depth_input=predictor.layout == "rgbd")
    _print_report(console, report)
    if args.output is not None:
        write_json(args.output, report)
        console.print(f"results: [bold]{args.output}[/bold]")
    return 0


def _check_output_file(path: Path | None, what: str) -> None:
    if path is not None and (path.is_dir() or not path.parent.is_dir()):
        raise InputError(f"{path}: {'is a folder' if path.is_dir() else 'its folder does not exist'}; give {what}")


def _write_examples(path: Path, predictor, folders: list[Path], task: str, count: int) -> None:
    """The example sheet of ``count`` samples spread evenly over ``folders``."""
    import numpy as np

    from specdepth.nets.samples import read_item
    from specdepth.viz.network_examples import ExampleRow, network_examples_figure

    picks = sorted({int(i) for i in np.linspace(0, len(folders) - 1, min(count, len(folders)))})
    rows = []
    for i in picks:
        item = read_item(folders[i], task, ("raw_depth",) if predictor.layout == "rgbd" else ())
        normals, boundary = predictor.predict(item["color"], item.get("raw_depth"))
        rows.append(ExampleRow(folders[i].name, item["color"], item.get("normals"), normals, item.get("boundary"),
                               boundary))
    network_examples_figure(path, rows, title=f"{folders[0].parent.name}: example predictions")


def _print_report(console, report: dict) -> None:
    """The tables of an eval-nets report: normals and reliability with one row per region
    (dataset and ClearGrasp side by side), then the boundaries."""
    data, cg = report.get("data", {}), report.get("cleargrasp")
    _print_normals(console, data, cg)
    if "boundaries" in data:
        _print_boundaries(console, data)
    _print_reliability(console, data, cg)


def _normal_rows(data: dict, cg: dict | None) -> list[tuple[str, dict]]:
    """(label, {"pooled", "per_image_mean"}) of each region, in table order."""
    rows = []
    if "normals" in data:
        rows.append(("all pixels", data["normals"]))
        rows += [(key, m) for key, m in data.get("normal_regions", {}).items()]
    if cg is not None:
        rows.append(("ClearGrasp all", cg["all_pixels"]))
        if "inside_mask" in cg:
            rows.append(("ClearGrasp glass", cg["inside_mask"]))
    return rows


def _print_normals(console, data: dict, cg: dict | None) -> None:
    from rich.table import Table

    rows = _normal_rows(data, cg)
    if not rows:
        return
    where = [f"{data['samples']} samples" if "normals" in data else "",
             f"ClearGrasp {cg['frames']} real frames at {cg['size']}" if cg is not None else ""]
    for key, how in (("pooled", "pooled over pixels"), ("per_image_mean", "mean over images")):
        table = Table(title=f"normals, {how} ({', '.join(w for w in where if w)})")
        for col in ("pixels", "images", "mean °", "median °", "<11.25° %", "<22.5° %", "<30° %"):
            table.add_column(col, justify="right")
        for label, m in rows:
            table.add_row(label, str(m["per_image_mean"]["images"]),
                          *(f"{m[key][k]:.1f}" for k in ("mean", "median", "pct_11_25", "pct_22_5", "pct_30")))
        console.print(table)


def _print_reliability(console, data: dict, cg: dict | None) -> None:
    from rich.table import Table

    from specdepth.truth import WRONG_DEPTH_M, WRONG_DEPTH_REL

    rows = [(f"{label}{key}", reg) for label, r in (("", data.get("raw_depth_reliability")),
                                                    ("ClearGrasp ", (cg or {}).get("raw_depth_reliability"))) if r
            for key, reg in r["regions"].items()]
    if not rows:
        return
    table = Table(title=f"raw depth vs truth, over pixels with true depth (wrong: > {1000 * WRONG_DEPTH_M:g} mm "
                        f"and > {100 * WRONG_DEPTH_REL:g} %)")
    for col in ("pixels", "images", "with truth", "missing %", "wrong %", "unreliable %"):
        table.add_column(col, justify="right")
    for label, reg in rows:
        lab = reg["labels"]
        table.add_row(label, str(lab["images"]), str(lab["count"]),
                      *(f"{100 * lab[k]:.1f}" for k in ("missing_fraction", "wrong_fraction", "unreliable_fraction")))
    console.print(table)
    predicted = any("predicted" in reg for _, reg in rows)
    table = Table(title="predicting 'unreliable' (missing or wrong): from raw = 0 (baseline)"
                        + (" | from the network" if predicted else ""))
    for col in ("pixels", "P", "R", "F1", "AUC") + (("| P", "R", "F1", "AUC") if predicted else ()):
        table.add_column(col, justify="right")
    for label, reg in rows:
        cells = [f"{reg['baseline_raw_missing'][k]:.3f}" for k in ("precision", "recall", "f1", "auc")]
        if predicted:
            net = reg.get("predicted")
            cells += [f"{net[k]:.3f}" for k in ("precision", "recall", "f1", "auc")] if net else ["—"] * 4
        table.add_row(label, *cells)
    console.print(table)
    if not predicted:
        console.print("reliability: the network has no reliability output (label statistics and the baseline only)")


def _print_boundaries(console, data: dict) -> None:
    from rich.table import Table

    if "boundaries" in data:
        b = data["boundaries"]
        table = Table(title=f"boundaries, {data['samples']} samples, {b['tolerance_px']:g} px tolerance")
        for col in ("", "precision", "recall", "F1"):
            table.add_column(col, justify="right")
        for label, m in ((f"pooled, threshold {b['threshold']:g}", b["pooled"]), ("mean over images", b["per_image_mean"])):
            table.add_row(label, f"{m['precision']:.3f}", f"{m['recall']:.3f}", f"{m['f1']:.3f}")
        table.add_row(f"ODS (threshold {b['ods_threshold']:.2f})", f"{b['ods_precision']:.3f}", f"{b['ods_recall']:.3f}",
                      f"{b['ods_f']:.3f}")
        table.add_row("OIS", "", "", f"{b['ois_f']:.3f}")
        console.print(table)


def run_material(args: argparse.Namespace) -> int:
    """``eval-nets --task material``: MSE and MAE per parameter of each material network on each dataset."""
    from rich.table import Table

    from specdepth.cli.console import console
    from specdepth.io.jsonfile import write_json

    datasets = ([args.data] if args.data is not None else []) + list(args.extra_data)
    if not datasets:
        raise InputError("give --data DIR (and optionally --extra-data DIR ...) to evaluate on")
    at_least(args.count, 1, "--count")
    _check_output_file(args.output, "a JSON file path")
    from specdepth.nets.material import find_material_samples

    folders = {str(d): find_material_samples(d, args.count) for d in datasets}  # checked before loading
    require_extra("train", "eval-nets --task material")
    from specdepth.metrics.material import PARAMETERS
    from specdepth.nets.material_predict import MaterialPredictor
    from specdepth.nets.material_task import evaluate_material

    report: dict = {"task": "material", "results": []}
    table = Table(title="material networks (MSE over outputs and samples; MAE per parameter)")
    for col in ("weights", "data", "samples", "MSE", *(f"MAE {p}" for p in PARAMETERS)):
        table.add_column(col, justify="right")
    for weights in args.weights:
        predictor = MaterialPredictor(weights, threads=args.threads, bf16=args.bf16)
        for path, dirs in folders.items():
            m = evaluate_material(predictor, dirs, bf16=args.bf16)
            report["results"].append({"weights": str(weights), "model": predictor.name, "data": path, **m})
            table.add_row(predictor.name, path, str(m["samples"]), f"{m['mse']:.4f}",
                          *(f"{m['mae'][p]:.3f}" if p in m["mae"] else "—" for p in PARAMETERS))
    console.print(table)
    if args.output is not None:
        write_json(args.output, report)
        console.print(f"results: [bold]{args.output}[/bold]")
    return 0
