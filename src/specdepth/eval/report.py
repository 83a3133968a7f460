"""``report.md`` from the evaluation's metrics (the dict :func:`specdepth.eval.suite.run_suite`
writes to ``metrics.json``): the targets, one table per dataset and region with the methods as
rows, the timings, and the figures."""

from __future__ import annotations

import math
from pathlib import Path

from specdepth.eval.datasets import REGIONS, SPECULAR_MAX_ROUGHNESS
from specdepth.io.atomic import atomic_write

REGION_TITLES = {"all": "all pixels with truth", "objects": "object pixels", "specular": "specular-object pixels",
                 "holes": "pixels that were holes in the raw depth"}
TIMING_COLUMNS = (("networks", None, "networks"), ("full", "removal", "removal"),
                  ("full", "optimisation", "optimisation"), ("full", "total", "full total"),
                  ("zhang_funkhouser", "optimisation", "Z&F optimisation"), ("telea", None, "Telea"),
                  ("nearest", None, "nearest"), ("joint_bilateral", None, "joint-bilateral"))


def _num(value, scale: float = 1.0, digits: int = 1) -> str:
    if value is None or (isinstance(value, float) and not math.isfinite(value)):
        return "–"
    return f"{value * scale:.{digits}f}"


def metrics_table(methods: dict, rows: dict, region: str) -> list[str]:
    """Markdown lines: one row per method of ``rows`` (method -> region -> aggregate)."""
    lines = ["| method | RMSE [mm] | MAE [mm] | REL [%] | δ1.05 [%] | δ1.10 [%] | δ1.25 [%] | coverage [%] | frames |",
             "|---|---:|---:|---:|---:|---:|---:|---:|---:|"]
    for key, info in methods.items():
        m = rows[key][region]
        label = f"**{info['label']}**" if key == "full" else info["label"]
        if info["sparse"]:
            label += " ¹"
        lines.append(f"| {label} | {_num(m['rmse'], 1000)} | {_num(m['mae'], 1000)} | {_num(m['rel'], 100, 2)} | "
                     f"{_num(m['delta_1.05'])} | {_num(m['delta_1.10'])} | {_num(m['delta_1.25'])} | "
                     f"{_num(m['coverage'], 100)} | {m['images']} |")
    return lines


STEP_TITLES = {"boundary": "(a) boundaries", "normal_angle": "(b) normal disagreement", "opening": "(c) opening",
               "any": "all steps"}


def removal_table(removal: dict) -> list[str]:
    """Markdown lines: per method and removal step, pixels removed and the precision / recall of
    removing wrong depth (raw off by > 10 mm), over all pixels and on the objects."""
    lines = ["| guidance | step | removed (all) | precision | recall | removed (objects) | precision | recall |",
             "|---|---|---:|---:|---:|---:|---:|---:|"]
    names = {"full": "predicted (shipped default)", "with_normal_removal": "predicted, + step (b)",
             "oracle": "true (oracle)"}
    for method, regions in removal.items():
        for step, title in STEP_TITLES.items():
            if step not in regions.get("all", {}):
                continue
            a, o = regions["all"][step], regions["objects"][step]
            lines.append(f"| {names.get(method, method)} | {title} | {a['removed']} | {_num(a['precision'], 100)} % | "
                         f"{_num(a['recall'], 100)} % | {o['removed']} | {_num(o['precision'], 100)} % | "
                         f"{_num(o['recall'], 100)} % |")
    return lines


def _target_value(row: dict) -> tuple[str, str]:
    unit = row["unit"]
    if unit == "fraction":
        return f"{_num(row['value'], 100)} %", f"≥ {_num(row['required'], 100)} %"
    if unit == "m":
        extra = f" ({row['best_baseline']})" if "best_baseline" in row else ""
        return f"{_num(row['value'], 1000)} mm", f"< {_num(row['required'], 1000)} mm{extra}"
    if unit == "s":
        return f"{_num(row['value'], 1, 3)} s", f"≤ {row['required']} s"
    return f"{_num(row['value'])} {unit}", f"≥ {row['required']} {unit}"


def render_report(result: dict) -> str:
    """The Markdown text of the report."""
    methods = result["methods"]
    guidance = result["settings"].get("guidance", {})
    out = ["# specdepth evaluation", ""]
    if result.get("command"):
        out += [f"Made by `{result['command']}` (specdepth {result.get('version', '?')}); every number is in "
                "`metrics.json`.", ""]
    out += ["Every method ran on the same frames in the same run; the networks ran once per frame and their "
            f"guidance served every pipeline variant (networks: `{guidance.get('name', '?')}`, "
            f"sha256 `{str(guidance.get('sha256'))[:12]}`, backend {guidance.get('backend', '?')}, "
            f"input scale \"{guidance.get('scale', '?')}\").", "",
            "- Metrics as in DESIGN.md \"Metrics\": RMSE and MAE in mm, REL = mean(|d − d̂| / d), δ_t = % of "
            "pixels with max(d/d̂, d̂/d) < t; over the region's pixels with ground truth. "
            f"Aggregation: {result['aggregation']}. *frames* = frames averaged.",
            "- ¹ Sparse maps (raw depth, the cleaned depth before completion) are scored on their valid pixels "
            "only; *coverage* says how many that is. Dense maps are scored on every pixel of the region.",
            "- Regions: all pixels with truth; object pixels (mask id > 0); specular-object pixels (generator "
            f"objects with roughness ≤ {SPECULAR_MAX_ROUGHNESS}; ClearGrasp: the transparent objects' mask); "
            "pixels that were holes in the raw depth.",
            "- Oracle rows use ground-truth normals and boundaries (ClearGrasp: its normals and the truth depth's "
            "discontinuities): what better networks could give at most with this removal and optimisation.", ""]
    for key, info in methods.items():
        out.append(f"- *{info['label']}*: {info['description']}.")
    out += ["", "## Targets (issue 6)", "", "| dataset | target | measured | required | met |", "|---|---|---:|---:|:---:|"]
    for row in result["targets"]:
        value, required = _target_value(row)
        out.append(f"| {row['dataset']} | {row['target']} | {value} | {required} | {'yes' if row['met'] else '**no**'} |")
    out += ["", "\"Every baseline\": raw depth (on its valid pixels), Telea, nearest and joint-bilateral fill, "
            "Zhang & Funkhouser; the required value is the best of them on object RMSE. The accuracy targets apply "
            "to the simulated sets, the Telea one to the real frames; latency is indicative only (see Timings)."]
    for name, ds in result["datasets"].items():
        size = "×".join(map(str, ds["size"])) if ds.get("size") else "mixed sizes"
        net = "×".join(map(str, ds["network_size"])) if ds.get("network_size") else "?"
        out += ["", f"## {name}", "", f"{ds['frames']} frames, {size} ({ds['kind']}; `{ds['path']}`); "
                f"networks ran at {net}.", ""]
        for region in REGIONS:
            out += [f"### {name}: {REGION_TITLES[region]}", ""] + metrics_table(methods, ds["metrics"], region) + [""]
        if ds.get("removal"):
            out += [f"### {name}: what the removal took", "",
                    "Pixels (with truth) each step removed, summed over the frames; precision = share of them whose "
                    "raw depth was wrong (> 10 mm off), recall = share of the wrong raw pixels the step removed.", ""]
            out += removal_table(ds["removal"]) + [""]
        if ds.get("unanchored"):
            out += [f"### {name}: unanchored pixels", "",
                    "Pixels the solver could not tie to any observed depth (closed by boundaries, all their depth "
                    "removed or missing): their depth drifts towards 0 m. Mean share per frame, and in how many "
                    "frames there were any.", "",
                    "| method | all pixels [%] | frames with any | object pixels [%] | frames with any |",
                    "|---|---:|---:|---:|---:|"]
            for key, regions in ds["unanchored"].items():
                a, o = regions.get("all", {}), regions.get("objects", {})
                out.append(f"| {methods.get(key, {}).get('label', key)} | {_num(a.get('mean'), 100, 2)} | "
                           f"{a.get('frames_with_any', '–')}/{a.get('frames', '–')} | {_num(o.get('mean'), 100, 2)} | "
                           f"{o.get('frames_with_any', '–')}/{o.get('frames', '–')} |")
            out.append("")
    out += ["## Timings", "", "Mean wall seconds per frame, measured during the evaluation on a shared machine "
            "(not a quiet benchmark); *full total* = networks + removal + optimisation.", "",
            "| dataset | " + " | ".join(c[2] for c in TIMING_COLUMNS) + " |",
            "|---|" + "---:|" * len(TIMING_COLUMNS)]
    for name, ds in result["datasets"].items():
        t = ds["timings"]
        cells = []
        for key, sub, _ in TIMING_COLUMNS:
            value = t.get(key)
            value = value.get(sub) if isinstance(value, dict) else value
            cells.append(_num(value, 1, 3))
        out.append(f"| {name} | " + " | ".join(cells) + " |")
    out += ["", "## Figures", "", "Per frame: colour | raw | cleaned | Zhang & Funkhouser | full pipeline | truth "
            "(one depth scale, black = no depth), then the absolute errors (grey = no truth, objects outlined).", ""]
    for name, ds in result["datasets"].items():
        for path in ds.get("figures", []):
            out.append(f"![{name} {Path(path).stem}]({path})")
            out.append("")
    return "\n".join(out).rstrip() + "\n"


def write_report(path: str | Path, result: dict) -> None:
    """Write :func:`render_report` of ``result`` to ``path`` atomically."""
    text = render_report(result)
    with atomic_write(path) as tmp:
        Path(tmp).write_text(text)
