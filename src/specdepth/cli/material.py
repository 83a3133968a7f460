"""``specdepth material``: an object's base colour, roughness and metallic from one photo (thesis IV).

Writes into OUTDIR: ``material.json``, ``material.gltf`` (glTF 2.0 pbrMetallicRoughness
material), ``material.mtl``, ``mask.png`` (the mask used, 255 = object) and ``preview.png`` (the
input crop | a Cycles sphere | the object's rough shape class, with the estimated material).
The code is in :mod:`specdepth.material`.
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

from specdepth.cli.options import deprecated, required
from specdepth.extras import require_extra
from specdepth.errors import InputError

SHAPE_CHOICES = ("auto", "uv_sphere", "cube", "cylinder", "cone", "torus", "monkey", "rounded_box", "tube",
                 "ico_sphere")


def add_parser(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "material", help="estimate an object's material (base colour, roughness, metallic) from one photo",
        description="Estimate the base colour (linear RGB and sRGB hex), roughness and metallic of the object in a "
                    "photo with the material network (thesis IV.3), and render a preview of the result with Blender "
                    "Cycles. The object mask: --mask if given; else, with --depth and --intrinsics, the region "
                    "nearest the camera standing on the table plane (plane fitted to the depth by RANSAC; needs the "
                    "depth aligned to the photo, same size); else GrabCut from a centred rectangle covering 80 % of "
                    "the photo (so the object should be in the middle and not touch the borders). The mask used is "
                    "written as OUTDIR/mask.png: check it. Outputs: material.json, material.gltf, material.mtl, "
                    "mask.png, preview.png.")
    color = p.add_argument("--color", type=Path, default=None, metavar="PHOTO", help="colour photo (PNG/JPEG, RGB)")
    deprecated(p, color, "--image")
    p.add_argument("--mask", type=Path, default=None, metavar="MASK",
                   help="object mask of the photo's size (PNG/JPEG; object = pixels >= 128)")
    p.add_argument("--depth", type=Path, default=None, metavar="DEPTH",
                   help="depth aligned to the photo (16-bit PNG x --depth-scale m, EXR or .npy metres) to find the "
                        "mask when there is no --mask")
    p.add_argument("--intrinsics", type=Path, default=None, metavar="J",
                   help="camera intrinsics JSON of the depth ({width, height, fx, fy, cx, cy}); needed with --depth")
    p.add_argument("--depth-scale", type=float, default=0.001, metavar="M",
                   help="metres per unit of a PNG depth (default 0.001)")
    p.add_argument("--weights", type=Path, default=None, metavar="W",
                   help="material network (.safetensors with its model card; default the shipped one)")
    p.add_argument("--outputs", type=int, choices=(4, 5), default=None,
                   help="pick the shipped network with 5 outputs (metallic, roughness, colour) or 4 (roughness, "
                        "colour; metallic written as 0) (default 5 when shipped)")
    p.add_argument("--shape", choices=SHAPE_CHOICES, default="auto",
                   help="preview shape beside the sphere (default auto: the rough class of the mask's silhouette)")
    p.add_argument("--no-preview", action="store_true", help="skip the Blender preview render")
    p.add_argument("--preview-size", type=int, default=192, metavar="PX", help="preview panel size (default 192)")
    p.add_argument("--preview-samples", type=int, default=32, metavar="SPP", help="Cycles samples (default 32)")
    p.add_argument("--threads", type=int, default=1, metavar="T",
                   help="network CPU threads (default 1: a 128x128 regression takes 24-36 ms on one core; two "
                        "threads took 800 ms on a 2-core machine busy with other jobs)")
    p.add_argument("--seed", type=int, default=0, help="seed of the RANSAC plane fit and GrabCut (default 0)")
    p.add_argument("-o", "--output", type=Path, required=True, metavar="OUTDIR", help="output folder (created)")
    p.set_defaults(run=run)


def _mask(args: argparse.Namespace, color):
    from specdepth.material.mask import check_mask, mask_from_depth, mask_grabcut, read_mask

    shape = color.shape[:2]
    if args.mask is not None:
        return read_mask(args.mask, shape), "file"
    if args.depth is not None:
        if args.intrinsics is None:
            raise InputError("--depth needs --intrinsics J (the depth camera's intrinsics JSON)")
        from specdepth.io.intrinsics import load_intrinsics
        from specdepth.io import read_depth

        k = load_intrinsics(args.intrinsics)
        depth = read_depth(args.depth, args.depth_scale)
        if depth.shape != shape:
            raise InputError(f"{args.depth}: is {depth.shape[1]}x{depth.shape[0]} but the photo is {shape[1]}x{shape[0]}; "
                             "give depth aligned to the photo")
        if k.shape != depth.shape:
            raise InputError(f"{args.intrinsics}: is for {k.width}x{k.height} but the depth is {shape[1]}x{shape[0]}")
        return check_mask(mask_from_depth(depth, k, seed=args.seed), shape, f"{args.depth} (mask from depth)"), "depth"
    if args.intrinsics is not None:
        raise InputError("--intrinsics is used with --depth; give --depth too (or drop --intrinsics)")
    return check_mask(mask_grabcut(color, seed=args.seed), shape, f"{args.color} (GrabCut mask)"), "grabcut"


OUTPUT_FILES = ("material.json", "material.gltf", "material.mtl", "mask.png", "preview.png")


def _check_outputs(args: argparse.Namespace) -> None:
    """Refuse outputs that would overwrite an input, or a material.json that specdepth material did not write
    (a generated sample's ground truth)."""
    inputs = {Path(p).resolve(): flag for flag, p in (("--color", args.color), ("--mask", args.mask),
                                                      ("--depth", args.depth), ("--intrinsics", args.intrinsics),
                                                      ("--weights", args.weights)) if p is not None}
    for name in OUTPUT_FILES:
        target = (args.output / name).resolve()
        if target in inputs:
            raise InputError(f"{args.output / name}: the output would overwrite {inputs[target]}; choose another -o")
    existing = args.output / "material.json"
    if existing.is_file():
        import json

        try:
            ours = "model" in json.loads(existing.read_text())
        except (OSError, ValueError):
            ours = False
        if not ours:
            raise InputError(f"{existing}: exists and was not written by specdepth material (a dataset sample's "
                             "ground truth?); choose another -o")


def run(args: argparse.Namespace) -> int:
    required(args, "color", "--color")
    import numpy as np

    from specdepth.cli.console import console
    from specdepth.io import write_color
    from specdepth.material.estimate import estimate_material, load_photo
    from specdepth.material.export import material_record, write_outputs
    from specdepth.nets.material_inputs import crop_preview
    from specdepth.material.shape import shape_class

    out = args.output
    if out.exists() and not out.is_dir():
        raise InputError(f"{out}: is a file; -o needs a folder")
    if args.preview_size < 32 or args.preview_samples < 1:
        raise InputError("--preview-size must be >= 32 and --preview-samples >= 1")
    if args.threads is not None and args.threads < 1:
        raise InputError(f"--threads must be >= 1, got {args.threads}")
    _check_outputs(args)
    if not args.no_preview:
        require_extra("render", "the preview render", instead="pass --no-preview")
    color = load_photo(args.color)
    t0 = time.perf_counter()
    mask, source = _mask(args, color)
    mask_s = time.perf_counter() - t0
    est = estimate_material(color, mask, args.weights, args.outputs, args.threads)
    shape = shape_class(mask) if args.shape == "auto" else args.shape
    record = material_record(est.values, est.model, {
        "inputs": {"image": str(args.color), "size": [int(color.shape[1]), int(color.shape[0])],
                   "mask": {"source": source, "file": str(args.mask) if args.mask else None, "pixels": int(mask.sum())}},
        "shape_class": shape, "seconds": {"mask": round(mask_s, 3), "network": round(est.seconds, 4)}})
    out.mkdir(parents=True, exist_ok=True)
    write_color(out / "mask.png", np.where(mask, 255, 0).astype(np.uint8))
    if not args.no_preview:
        from specdepth.material.preview import preview_sheet, render_previews

        t1 = time.perf_counter()
        material = {"base_color": record["base_color"]["linear_rgb"], "metallic": record["metallic"],
                    "roughness": record["roughness"]}
        renders = render_previews(material, shape, args.preview_size, args.preview_samples)
        record["seconds"]["preview"] = round(time.perf_counter() - t1, 2)
        write_color(out / "preview.png", preview_sheet(crop_preview(color, mask, args.preview_size), renders))
    paths = write_outputs(out, record)
    metal = f"{record['metallic']:.2f}" if record["metallic_estimated"] else "0 (not estimated)"
    console.print(f"base colour {record['base_color']['srgb_hex']} (linear {record['base_color']['linear_rgb']}), "
                  f"roughness {record['roughness']:.2f}, metallic {metal}; mask from {source}, {est.model}")
    console.print(f"wrote {', '.join(p.name for p in paths)}, mask.png"
                  f"{', preview.png' if not args.no_preview else ''} in [bold]{out}[/bold]")
    return 0
