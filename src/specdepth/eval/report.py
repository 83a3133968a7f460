"""``report.md`` from the evaluation's metrics (the dict :func:`specdepth.eval.suite.run_suite`
writes to ``metrics.json``): the targets, "never worse where the camera was right" (methods x
datasets), one table per dataset and region with the methods as rows, the per-frame object RMSE
of the small (real) sets, the timings, and the figures. Methods and their labels come from the
result's "methods"; a method a dataset lacks is left out of its tables (or shown as "–")."""

from __future__ import annotations

import math
from pathlib import Path

from specdepth.eval.datasets import CLASS_RULE, REGIONS
from specdepth.io.atomic import atomic_write

REGION_TITLES = {"all": "all pixels with truth", "objects": "object pixels", "diffuse": "diffuse-object pixels",
                 "specular": "specular-object pixels", "transparent": "transparent-object pixels",
                 "holes": "pixels that were holes in the raw depth"}
#: Datasets with at most this many frames (the real ones) get a per-frame object RMSE table.
PER_FRAME_MAX_FRAMES = 10
#: The removal table's names for its methods (others: the method's label).
REMOVAL_NAMES = {"full": "learned (shipped default)", "thesis": "thesis"}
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
        m = rows.get(key, {}).get(region)
        if m is None:
            continue
        label = f"**{info['label']}**" if key == "full" else info["label"]
        if info["sparse"]:
            label += " ¹"
        lines.append(f"| {label} | {_num(m['rmse'], 1000)} | {_num(m['mae'], 1000)} | {_num(m['rel'], 100, 2)} | "
                     f"{_num(m['delta_1.05'])} | {_num(m['delta_1.10'])} | {_num(m['delta_1.25'])} | "
                     f"{_num(m['coverage'], 100)} | {m['images']} |")
    return lines


STEP_TITLES = {"boundary": "(a) boundaries", "normal_angle": "(b) normal disagreement", "opening": "(c) opening",
               "dropped": "learned: data weight 0", "any": "all steps"}


def removal_table(removal: dict, methods: dict | None = None) -> list[str]:
    """Markdown lines: per method and removal step, pixels removed and the precision / recall of
    removing wrong depth (raw off by > 10 mm), over all pixels and on the objects. Names:
    :data:`REMOVAL_NAMES`, else the label in ``methods`` (the result's), else the key."""
    lines = ["| removal | step | removed (all) | precision | recall | removed (objects) | precision | recall |",
             "|---|---|---:|---:|---:|---:|---:|---:|"]
    names = {k: v["label"] for k, v in (methods or {}).items()} | REMOVAL_NAMES
    for method, regions in removal.items():
        for step, title in STEP_TITLES.items():
            if step not in regions.get("all", {}):
                continue
            a, o = regions["all"][step], regions["objects"][step]
            lines.append(f"| {names.get(method, method)} | {title} | {a['removed']} | {_num(a['precision'], 100)} % | "
                         f"{_num(a['recall'], 100)} % | {o['removed']} | {_num(o['precision'], 100)} % | "
                         f"{_num(o['recall'], 100)} % |")
    return lines


def preservation_table(methods: dict, datasets: dict) -> list[str]:
    """Markdown lines: methods x datasets, the share of the pixels whose raw depth was right
    (within 10 mm) that each method kept (within 5 mm of the raw depth), on object pixels and
    on all pixels, pooled over each dataset's frames."""
    names = list(datasets)
    lines = ["| method | " + " | ".join(f"{n}: objects [%] | {n}: all [%]" for n in names) + " |",
             "|---|" + "---:|---:|" * len(names)]
    for key, info in methods.items():
        cells = []
        for ds in datasets.values():
            regions = ds["metrics"].get(key, {})
            cells += [_num(regions.get(r, {}).get("preserved"), 100, 2) for r in ("objects", "all")]
        label = f"**{info['label']}**" if key == "full" else info["label"]
        lines.append(f"| {label} | " + " | ".join(cells) + " |")
    return lines


def per_frame_table(methods: dict, per_frame: dict, mean: dict) -> list[str]:
    """Markdown lines: object RMSE [mm] per method (rows) and frame (columns), then the mean over
    frames (``mean``: method -> region -> aggregate, the dataset's "metrics")."""
    frames = list(per_frame)
    lines = ["| method | " + " | ".join(frames) + " | mean |", "|---|" + "---:|" * (len(frames) + 1)]
    for key, info in methods.items():
        if key not in mean and not any(key in v for v in per_frame.values()):
            continue
        cells = [_num(per_frame[f].get(key), 1000) for f in frames]
        cells.append(_num(mean.get(key, {}).get("objects", {}).get("rmse"), 1000))
        label = f"**{info['label']}**" if key == "full" else info["label"]
        lines.append(f"| {label} | " + " | ".join(cells) + " |")
    return lines


def _target_value(row: dict) -> tuple[str, str]:
    unit = row["unit"]
    if unit == "fraction":
        return f"{_num(row['value'], 100)} %", f"≥ {_num(row['required'], 100)} %"
    if unit == "m":
        return f"{_num(row['value'], 1000)} mm", f"≤ {_num(row['required'], 1000)} mm"
    if unit == "s":
        return f"{_num(row['value'], 1, 3)} s", f"≤ {row['required']} s"
    if unit == "frames":
        lost = f" (lost: {', '.join(row['frames_lost'])})" if row.get("frames_lost") else ""
        return f"{row['value']} of {row['required']} frames{lost}", f"all {row['required']}"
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
            "- Regions: all pixels with truth; object pixels; the object pixels of each material class, the "
            "ground truth's rule (`specdepth.truth.material_class`): transparent with transmission ≥ "
            f"{CLASS_RULE['transparent_min_transmission']}, else specular with metallic ≥ "
            f"{CLASS_RULE['specular_min_metallic']} or roughness ≤ {CLASS_RULE['specular_max_roughness']}, else "
            "diffuse (ClearGrasp: every glass is transparent); pixels that were holes in the raw depth.",
            "- *Preserved*: of the pixels whose raw depth was within 10 mm of the truth, the share whose "
            "corrected depth stayed within 5 mm of the raw depth (a pixel left without depth is not kept), "
            "the counts summed over the frames.",
            "- Oracle rows use ground-truth normals and boundaries (ClearGrasp: its normals and the truth depth's "
            "discontinuities): what better networks could give at most with this removal and optimisation.", ""]
    for key, info in methods.items():
        out.append(f"- *{info['label']}*: {info['description']}.")
    out += ["", "## Targets", "", "| dataset | target | measured | required | met |", "|---|---|---:|---:|:---:|"]
    for row in result["targets"]:
        value, required = _target_value(row)
        target = f"{row['target']} (stretch)" if row.get("stretch") else row["target"]
        met = "yes" if row["met"] else ("not yet" if row.get("stretch") else "**no**")
        out.append(f"| {row['dataset']} | {target} | {value} | {required} | {met} |")
    out += ["", "The full pipeline's numbers. RMSE and δ1.05 targets apply to the simulated sets, the per-frame "
            "and 39 mm ones (ClearGrasp's own result on its real frames) to the real frames, the preservation "
            "target to every set; latency is as measured during the evaluation, the benchmark is the real number "
            "(see Timings).",
            "", "## Never worse where the camera was right", "",
            "Of the pixels whose raw depth was within 10 mm of the truth, the share each method kept within 5 mm "
            "of the raw depth (pooled over the frames); raw depth itself keeps 100 %.", ""]
    out += preservation_table(methods, result["datasets"])
    for name, ds in result["datasets"].items():
        size = "×".join(map(str, ds["size"])) if ds.get("size") else "mixed sizes"
        net = "×".join(map(str, ds["network_size"])) if ds.get("network_size") else "?"
        out += ["", f"## {name}", "", f"{ds['frames']} frames, {size} ({ds['kind']}; `{ds['path']}`); "
                f"networks ran at {net}.", ""]
        empty = [r for r in REGIONS if not any(m.get(r, {}).get("frames") for m in ds["metrics"].values())]
        for region in (r for r in REGIONS if r not in empty):
            out += [f"### {name}: {REGION_TITLES[region]}", ""] + metrics_table(methods, ds["metrics"], region) + [""]
        if empty:
            out += [f"No {', '.join(REGION_TITLES[r] for r in empty)} in {name}.", ""]
        per_frame = ds.get("per_frame_object_rmse") or {}
        if per_frame and len(per_frame) <= PER_FRAME_MAX_FRAMES:
            out += [f"### {name}: object RMSE per frame [mm]", ""] + per_frame_table(methods, per_frame, ds["metrics"])
            out.append("")
        if ds.get("removal"):
            out += [f"### {name}: what the removal took", "",
                    "Pixels (with truth) each step removed, summed over the frames; precision = share of them whose "
                    "raw depth was wrong (> 10 mm off), recall = share of the wrong raw pixels the step removed.", ""]
            out += removal_table(ds["removal"], methods) + [""]
        if ds.get("unanchored"):
            out += [f"### {name}: unanchored pixels", "",
                    "Pixels the solver could not tie to any observed depth (closed by boundaries, all their depth "
                    "removed or missing): the energy alone pulls them towards 0 m, so every method but "
                    "\"learned − island fill\" fills them from the boundary-free energy given their surroundings. "
                    "Mean share per frame, and in how many frames there were any.", "",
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
