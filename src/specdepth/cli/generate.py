"""``specdepth generate``: render a synthetic dataset (Blender Cycles, CPU), resumable.

Sample ``i`` is drawn from (seed, i) only (:mod:`specdepth.scene.sampling`) and rendered with a
noise seed from (seed, i) and a fixed thread count, so one command gives the same files whatever
the worker count or the order: byte-identical, except that OpenImageDenoise (on by default) is
not bit-exact across processes (measured at 256x256: at most 1 level on ~0.001 % of the colour
pixels; --no-denoise colour is byte-identical) and normals are quantised to 1e-4. Each sample
appears as ``OUT/<6-digit index>/`` only once complete (rendered into a temporary folder, then
renamed); a run that is stopped leaves complete samples only, and the same command again renders
only the missing ones. The workers: :mod:`specdepth.cli.render_pool` (processes on this
machine) or, with ``--ray``, :mod:`specdepth.scene.distributed` (Ray actors).
"""

from __future__ import annotations

import argparse
import os
import sys
from pathlib import Path
from typing import TYPE_CHECKING

from specdepth.cli.options import deprecated_positional, required, resolution
from specdepth.extras import require_extra
from specdepth.errors import InputError

if TYPE_CHECKING:
    from specdepth.scene import SamplingSettings

DEFAULT_FOV_DEG = 40.0


def add_parser(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "generate", help="render a synthetic dataset (Blender), resumable and deterministic",
        description="Render COUNT synthetic samples into OUT/<6-digit index>/ (color.png, depth.exr, normals.exr, "
                    "mask.png, boundary.png, camera.json, scene.json) plus OUT/dataset.json. Sample i depends only "
                    "on (--seed, i): the same command gives the same samples on any machine and any worker count "
                    "(depth, mask, boundary and JSON byte-identical; colour too with --no-denoise, and within 1 level "
                    "on ~0.001 % of pixels with the denoiser, which is not bit-exact across processes; normals "
                    "within 1e-4). Stopped runs keep their complete samples; run the same command again to render the "
                    "missing ones.", arguments=_arguments)
    p.set_defaults(run=run)


def _arguments(p: argparse.ArgumentParser) -> None:
    """The options; their defaults and choices are the generator's own (:mod:`specdepth.scene`)."""
    from specdepth.scene import HDRI_SUFFIXES, PRESET_NAMES, TEXTURE_SUFFIXES, SamplingSettings
    from specdepth.scene.dataset import MODES
    from specdepth.scene.settings import MATERIAL_ENVIRONMENTS

    defaults = SamplingSettings()
    output = p.add_argument("-o", "--output", type=Path, default=None, metavar="OUT",
                            help="dataset folder (created if needed)")
    deprecated_positional(p, output, "OUT")
    p.add_argument("--count", type=int, required=True, metavar="N", help="number of samples (indices 0 .. N-1)")
    p.add_argument("--seed", type=int, default=0, metavar="S", help="dataset seed (default 0)")
    p.add_argument("--mode", choices=MODES, default="depth",
                   help="depth: objects dropped on a table (thesis III.2); material: one object, random "
                        "material (thesis IV.2) (default depth)")
    p.add_argument("--camera", choices=PRESET_NAMES, default=None, metavar="PRESET",
                   help=f"camera preset: {', '.join(PRESET_NAMES)} (default {defaults.camera}); "
                        "or use --resolution/--fov")
    p.add_argument("--resolution", default=None, metavar="WxH|S",
                   help="custom centred pinhole camera of W x H pixels, or S x S (instead of --camera)")
    p.add_argument("--fov", type=float, default=None, metavar="DEG",
                   help=f"horizontal field of view of the --resolution camera (default {DEFAULT_FOV_DEG:g})")
    p.add_argument("--samples", type=int, default=defaults.render_samples, metavar="SPP",
                   help=f"Cycles samples per pixel (default {defaults.render_samples})")
    p.add_argument("--no-denoise", action="store_true", help="switch off OpenImageDenoise")
    p.add_argument("--shapes", choices=("train", "heldout"), default="train",
                   help="shape split: train or heldout (shapes never seen in training) (default train)")
    p.add_argument("--textures", type=Path, default=None, metavar="DIR",
                   help=f"folder of texture images ({', '.join(TEXTURE_SUFFIXES)}); default scikit-image's images")
    p.add_argument("--hdris", type=Path, default=None, metavar="DIR",
                   help=f"folder of HDRI environments ({', '.join(HDRI_SUFFIXES)}); default none")
    p.add_argument("--sensor", choices=("rules", "stereo"), default=None,
                   help="also simulate what a RealSense D435 would have measured: raw_depth.png (uint16 mm, aligned "
                        "to color.png, 0 = no depth). rules: from the ground-truth passes (fast); stereo: renders the "
                        "two IR views under the dot projector and stereo-matches them (about 3x the render cost)")
    p.add_argument("--keep-ir", action="store_true",
                   help="with --sensor stereo: keep the IR pair as ir_left.png and ir_right.png")
    p.add_argument("--no-metallic", action="store_true",
                   help="material mode: metallic 0 for every object (the thesis's second material experiment, "
                        "with --point-light-probability 1)")
    p.add_argument("--point-light-probability", type=float, default=defaults.point_light_probability, metavar="P",
                   help="material mode: probability of a point light near the camera (default "
                        f"{defaults.point_light_probability:g}; thesis IV.3: 0 in the first experiment, 1 in the second)")
    p.add_argument("--transparent-fraction", type=float, default=defaults.transparent_fraction, metavar="F",
                   help="tabletop mode: expected share of transparent objects (glass, clear plastic), in [0, 1] "
                        f"(default {defaults.transparent_fraction:.2f})")
    p.add_argument("--material-environment", choices=MATERIAL_ENVIRONMENTS, default=defaults.material_environment,
                   help="material mode's lighting: studio (softboxes, strip lights and windows whose reflections "
                        "show roughness) or legacy (generator version 5's sky, studio and emitters) (default "
                        f"{defaults.material_environment})")
    p.add_argument("--clean-color", action="store_true",
                   help="tabletop mode: keep color.png the clean render instead of a D435 colour-stream photo "
                        "(noise, blur and sharpening, exposure and white-balance error, YUYV, sometimes JPEG)")
    p.add_argument("--settle-frames", type=int, default=defaults.settle_frames, metavar="F",
                   help=f"physics frames to let objects settle (depth mode; default {defaults.settle_frames})")
    p.add_argument("--workers", type=int, default=None, metavar="K",
                   help="render processes (each renders with 2 threads; default 1, with --ray one per CPU "
                        "of the cluster)")
    p.add_argument("--ray", default=None, metavar="ADDRESS",
                   help="render on Ray: 'auto' starts a local Ray instance (or joins RAY_ADDRESS's cluster), "
                        "HOST:PORT joins the cluster whose head node is there. OUT (and --textures/--hdris) must "
                        "be on a filesystem every node shares, at the same path; every node needs "
                        "specdepth[render]. Needs the extra: pip install 'specdepth[distributed]'")
    p.add_argument("--force", action="store_true",
                   help="write into a folder of other settings or another generator version (mixes datasets; "
                        "existing samples are never overwritten)")


def _camera(args: argparse.Namespace):
    from specdepth.scene import SamplingSettings, custom

    if args.resolution is None:
        if args.fov is not None:
            raise InputError("--fov needs --resolution WxH (presets have a fixed field of view)")
        return args.camera or SamplingSettings().camera
    if args.camera is not None:
        raise InputError("give either --camera or --resolution, not both")
    width, height = resolution(args.resolution)
    return custom(width, height, DEFAULT_FOV_DEG if args.fov is None else args.fov)


def settings_from_args(args: argparse.Namespace) -> SamplingSettings:
    from specdepth.scene import HDRI_SUFFIXES, TEXTURE_SUFFIXES, SamplingSettings, scan_asset_folder

    if args.count <= 0:
        raise InputError(f"--count must be positive, got {args.count}")
    if args.seed < 0:
        raise InputError(f"--seed must not be negative, got {args.seed}")
    if args.workers is not None and args.workers < 1:
        raise InputError(f"--workers must be at least 1, got {args.workers}")
    if args.samples < 1:
        raise InputError(f"--samples must be at least 1, got {args.samples}")
    if args.settle_frames < 1:
        raise InputError(f"--settle-frames must be at least 1, got {args.settle_frames}")
    textures = tuple(scan_asset_folder(args.textures, TEXTURE_SUFFIXES)) if args.textures else ()
    hdris = tuple(scan_asset_folder(args.hdris, HDRI_SUFFIXES)) if args.hdris else ()
    p_light = getattr(args, "point_light_probability", None)
    if p_light is not None and not 0.0 <= p_light <= 1.0:
        raise InputError(f"--point-light-probability must be in [0, 1], got {p_light}")
    material_only = getattr(args, "no_metallic", False) or (
        p_light is not None and p_light != SamplingSettings().point_light_probability)
    if material_only and getattr(args, "mode", "material") != "material":
        raise InputError("--no-metallic and --point-light-probability are for --mode material")
    if args.keep_ir and args.sensor != "stereo":
        raise InputError("--keep-ir needs --sensor stereo (only the stereo level renders IR images)")
    transparent = getattr(args, "transparent_fraction", SamplingSettings().transparent_fraction)
    if not 0.0 <= transparent <= 1.0:  # also NaN
        raise InputError(f"--transparent-fraction must be in [0, 1] (the expected share of transparent objects), "
                         f"got {transparent}")
    return SamplingSettings(split=args.shapes, camera=_camera(args), texture_files=textures, hdri_files=hdris,
                            render_samples=args.samples, denoise=not args.no_denoise,
                            settle_frames=args.settle_frames, sensor=args.sensor, keep_ir=args.keep_ir,
                            material_metallic=not getattr(args, "no_metallic", False),
                            point_light_probability=getattr(args, "point_light_probability",
                                                            SamplingSettings().point_light_probability),
                            transparent_fraction=transparent,
                            material_environment=getattr(args, "material_environment",
                                                         SamplingSettings().material_environment),
                            color_stream=not getattr(args, "clean_color", False))


def _first_line_of_error(tb: str) -> str:
    lines = [line for line in tb.strip().splitlines() if line.strip()]
    return lines[-1] if lines else tb


def run(args: argparse.Namespace) -> int:
    from specdepth.scene.dataset import dataset_settings

    required(args, "output", "-o/--output")
    settings = settings_from_args(args)
    require_extra("render", "specdepth generate")
    ident = dataset_settings(args.mode, args.seed, settings)
    if args.ray is None:
        return _run(args, settings, ident, None)
    require_extra("distributed", "--ray")
    from specdepth.scene.distributed import connect

    with connect(args.ray) as cluster:  # before the dataset: a bad address creates nothing
        return _run(args, settings, ident, cluster)


def _run(args: argparse.Namespace, settings: SamplingSettings, ident: dict, cluster) -> int:
    from specdepth.cli.console import console
    from specdepth.cli.render_pool import render_indices, render_indices_ray
    from specdepth.scene.dataset import open_dataset

    with open_dataset(args.output, ident, force=args.force, count=args.count) as ds:
        todo = [i for i in ds.missing() if i < args.count]
        present = args.count - len(todo)
        k = settings.intrinsics()
        workers = args.workers or (max(1, cluster.cpus) if cluster else 1)
        where = f" Ray worker(s) on {cluster.description}" if cluster else " worker(s)"
        console.print(f"dataset [bold]{args.output}[/bold]: {args.mode} mode, seed {args.seed}, "
                      f"{k.width}x{k.height}, {settings.render_samples} spp; {present} of {args.count} present, "
                      f"{len(todo)} to render with {min(workers, max(len(todo), 1))}{where}")
        try:
            if cluster is None:
                result = render_indices(args.output, todo, args.count, args.mode, args.seed, settings, workers)
            else:
                result = render_indices_ray(cluster, args.output, todo, args.count, args.mode, args.seed, settings,
                                            ds.manifest["settings"], workers)
        finally:
            manifest = ds.write_manifest()
    rate = f", {60.0 * len(result.rendered) / result.seconds:.1f} samples/min" if result.rendered else ""
    console.print(f"rendered {len(result.rendered)} new samples in {result.seconds:.1f} s{rate}; "
                  f"{manifest['complete']} of {manifest['count']} complete in [bold]{args.output}[/bold] "
                  f"(dataset.json)")
    if result.failed:
        first = next(iter(result.failed.values()))
        failed = sorted(i for i in result.failed if i >= 0)
        console.print(f"[red]error:[/red] {len(result.failed)} sample(s) failed ({failed[:10]}"
                      f"{' ...' if len(failed) > 10 else ''}): {_first_line_of_error(first)}")
        if os.environ.get("SPECDEPTH_DEBUG"):
            print(first, file=sys.stderr)
        return 1
    if result.interrupted:
        raise KeyboardInterrupt
    return 0
