"""Evaluation frames: colour, raw depth, ground truth and the regions the metrics are taken over.

Two sources, one :class:`EvalFrame` each frame:

- a generator dataset (``specdepth generate ... --sensor``): per sample folder ``color.png``,
  ``raw_depth.png`` (uint16 mm, the simulated D435, 0 = no depth), ``depth.exr`` (truth, planar
  metres), ``mask.png`` (instance ids = the objects' ``pass_index``, 0 = table/background),
  ``normals.exr``, ``boundary.png``, ``camera.json`` and ``scene.json`` (the materials);
- ClearGrasp's real D435 frames (``N-transparent-rgb-img.jpg``, raw ``N-transparent-depth-img.exr``,
  truth ``N-opaque-depth-img.exr`` = the same scene with painted copies of the glasses,
  ``N-mask.png`` the glasses, ``N-normals.exr``, one ``camera_intrinsics.yaml``).

Regions (bool (H, W), always inside "pixels with truth", truth > 0):

- ``all``: every pixel with truth;
- ``objects``: object pixels (mask id > 0; ClearGrasp: the glasses' mask);
- ``specular``: pixels of specular objects, defined once by :func:`is_specular` (ClearGrasp: the
  glasses, all transparent);
- ``holes``: pixels where the raw depth had no depth (raw = 0).

Ground-truth guidance for the oracle: the generator's ``normals.exr`` and ``boundary.png``;
for ClearGrasp its ``N-normals.exr`` and the discontinuities of the truth depth (4-neighbours
whose depth differs by more than :data:`specdepth.eval.sensor_stats.REL_JUMP`, as the
generator's boundaries), since ClearGrasp ships no boundary maps.
"""

from __future__ import annotations

import re
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

import cv2
import numpy as np

from specdepth.camera import Intrinsics, load_intrinsics
from specdepth.camera.intrinsics import intrinsics_from_dict
from specdepth.errors import InputError
from specdepth.io import read_color, read_depth, read_normals
from specdepth.jsonfile import read_json

REGIONS = ("all", "objects", "specular", "holes")

#: A generator object is specular when its Principled BSDF roughness is at most this. It covers
#: the "mirror" finish (roughness <= 0.08, metallic >= 0.85) and the "glossy" one (0.05-0.35),
#: and is where the sensor model's mirror rule ends (mirror strength is 0 above roughness 0.3,
#: :class:`specdepth.sensor.rules.RulesParams`): metallic or not, such a surface shows
#: highlights or reflections that the D435's stereo matching gets wrong.
SPECULAR_MAX_ROUGHNESS = 0.3

GENERATOR_FILES = ("color.png", "raw_depth.png", "depth.exr", "mask.png", "normals.exr", "boundary.png",
                   "camera.json", "scene.json")
_CLEARGRASP_RE = re.compile(r"^(\d+)-transparent-rgb-img\.jpg$")
_CLEARGRASP_PARTS = ("transparent-rgb-img.jpg", "transparent-depth-img.exr", "opaque-depth-img.exr", "mask.png")


@dataclass
class EvalFrame:
    """One frame to evaluate. color: uint8 (H, W, 3) RGB; raw, truth: float32 (H, W) planar
    metres, 0 = no depth; regions: name -> bool (H, W) (see the module docstring);
    true_normals: float32 (H, W, 3) OpenCV frame, towards the camera, zero where unknown;
    true_boundaries: float32 (H, W) in {0, 1}."""

    dataset: str
    name: str
    color: np.ndarray
    raw: np.ndarray
    truth: np.ndarray
    intrinsics: Intrinsics
    regions: dict[str, np.ndarray]
    true_normals: np.ndarray
    true_boundaries: np.ndarray
    info: dict = field(default_factory=dict)


@dataclass(frozen=True)
class FrameSource:
    """A frame that is listed (its files exist) but not read yet: ``load()`` reads it."""

    dataset: str
    name: str
    load: Callable[[], EvalFrame]


def is_specular(material: dict) -> bool:
    """Whether a generator object's material (scene.json ``material``) is specular: roughness
    <= :data:`SPECULAR_MAX_ROUGHNESS`."""
    return float(material.get("roughness", 1.0)) <= SPECULAR_MAX_ROUGHNESS


def make_regions(raw: np.ndarray, truth: np.ndarray, objects: np.ndarray, specular: np.ndarray) -> dict[str, np.ndarray]:
    """The evaluation regions (bool (H, W) each) from raw and true depth (metres, 0 = none) and
    the object and specular-object masks (bool (H, W))."""
    has_truth = truth > 0
    return {"all": has_truth, "objects": has_truth & objects, "specular": has_truth & specular,
            "holes": has_truth & ~(raw > 0)}


def _check_folder(root: Path, what: str) -> None:
    if not root.is_dir():
        raise InputError(f"{root}: {'not a folder' if root.exists() else 'folder not found'}; pass {what}")


def _read_gray(path: Path) -> np.ndarray:
    image = cv2.imread(str(path), cv2.IMREAD_UNCHANGED)
    if image is None:
        raise InputError(f"{path}: not readable as an image")
    return image if image.ndim == 2 else image[..., 0]


def _same_size(shape: tuple[int, ...], reference: tuple[int, int], path: Path, reference_name: str) -> None:
    if tuple(shape[:2]) != tuple(reference):
        raise InputError(f"{path}: size {shape[1]}x{shape[0]} differs from {reference_name} "
                         f"({reference[1]}x{reference[0]}); the frame's files must be aligned and of one size")


# ---------------------------------------------------------------------------------------------
# Generator datasets


def generator_sources(root: str | Path, dataset: str | None = None, limit: int | None = None) -> list[FrameSource]:
    """The sample folders of a generator dataset with simulated raw depth, in index order
    (the first ``limit``). Raises InputError for a missing folder, no samples, or a sample that
    lacks one of :data:`GENERATOR_FILES`."""
    from specdepth.scene.dataset import sample_folders

    root = Path(root)
    folders = sample_folders(root, limit, made_by="specdepth generate --sensor")
    for folder in folders:
        missing = [name for name in GENERATOR_FILES if not (folder / name).is_file()]
        if missing:
            hint = " (simulate the sensor with specdepth sensor)" if "raw_depth.png" in missing else ""
            raise InputError(f"{folder}: missing {', '.join(missing)}; evaluation needs {', '.join(GENERATOR_FILES)}{hint}")
    dataset = dataset or root.name
    return [FrameSource(dataset, f.name, lambda f=f: load_generator_frame(f, dataset)) for f in folders]


def load_generator_frame(folder: str | Path, dataset: str = "") -> EvalFrame:
    """Read one generator sample folder into an :class:`EvalFrame`."""
    from specdepth.nets.samples import read_boundary_png

    folder = Path(folder)
    color = read_color(folder / "color.png")
    shape = color.shape[:2]
    raw = read_depth(folder / "raw_depth.png", 0.001)
    truth = read_depth(folder / "depth.exr")
    ids = _read_gray(folder / "mask.png")
    normals = read_normals(folder / "normals.exr", shape)
    boundary = read_boundary_png(folder / "boundary.png")
    for path, array in ((folder / "raw_depth.png", raw), (folder / "depth.exr", truth), (folder / "mask.png", ids),
                        (folder / "boundary.png", boundary)):
        _same_size(array.shape, shape, path, "color.png")
    camera = read_json(folder / "camera.json", "a sample's camera.json")
    intrinsics = intrinsics_from_dict(camera.get("intrinsics", camera) if isinstance(camera, dict) else camera,
                                      source=str(folder / "camera.json"))
    if intrinsics.shape != shape:
        raise InputError(f"{folder / 'camera.json'}: intrinsics are for {intrinsics.width}x{intrinsics.height} "
                         f"but color.png is {shape[1]}x{shape[0]}")
    scene = read_json(folder / "scene.json", "a sample's scene.json")
    try:
        objects = scene["objects"]
        specular_ids = sorted(int(o["pass_index"]) for o in objects if is_specular(o["material"]))
    except (KeyError, TypeError, ValueError):
        raise InputError(f"{folder / 'scene.json'}: no objects with pass_index and material; "
                         "expected a scene.json written by specdepth generate") from None
    specular = np.isin(ids, specular_ids) if specular_ids else np.zeros(shape, dtype=bool)
    return EvalFrame(dataset=dataset, name=folder.name, color=color, raw=raw, truth=truth, intrinsics=intrinsics,
                     regions=make_regions(raw, truth, ids > 0, specular), true_normals=normals,
                     true_boundaries=boundary.astype(np.float32),
                     info={"objects": len(objects), "specular_objects": len(specular_ids)})


# ---------------------------------------------------------------------------------------------
# ClearGrasp real frames


def cleargrasp_sources(root: str | Path, dataset: str = "cleargrasp", limit: int | None = None) -> list[FrameSource]:
    """The frames of a ClearGrasp real-data folder (every N with all of N-transparent-rgb-img.jpg,
    N-transparent-depth-img.exr, N-opaque-depth-img.exr and N-mask.png), in name order, plus its
    camera_intrinsics.yaml. Raises InputError when the folder, the intrinsics or every frame is
    missing, or a frame lacks one of its files."""
    root = Path(root)
    _check_folder(root, "a ClearGrasp folder (N-transparent-rgb-img.jpg, ..., camera_intrinsics.yaml)")
    yaml_path = root / "camera_intrinsics.yaml"
    if not yaml_path.is_file():
        raise InputError(f"{yaml_path}: file not found; a ClearGrasp folder needs its camera_intrinsics.yaml")
    names = sorted(m.group(1) for m in map(_CLEARGRASP_RE.match, (p.name for p in root.iterdir())) if m)
    if limit is not None:
        names = names[:limit]
    if not names:
        raise InputError(f"{root}: no ClearGrasp frames (N-transparent-rgb-img.jpg with its depth, truth and mask)")
    for name in names:
        missing = [f"{name}-{part}" for part in _CLEARGRASP_PARTS if not (root / f"{name}-{part}").is_file()]
        if missing:
            raise InputError(f"{root}: frame {name} lacks {', '.join(missing)}")
    return [FrameSource(dataset, n, lambda n=n: load_cleargrasp_frame(root, n, dataset)) for n in names]


def read_cleargrasp_depth(path: Path) -> np.ndarray:
    """A ClearGrasp depth EXR (metres in R, G and B, or one channel) as float32 (H, W) metres;
    NaN, inf and negative values (the opaque truth has NaN where the scan missed) become 0."""
    from specdepth.io import read_exr

    channels = read_exr(path)
    depth = next((channels[c] for c in ("R", "Z", "Y") if c in channels), None)
    if depth is None and len(channels) == 1:
        depth = next(iter(channels.values()))
    if depth is None or np.asarray(depth).ndim != 2:
        raise InputError(f"{path}: EXR channels {sorted(channels)}; expected ClearGrasp depth in R, G, B (metres)")
    depth = np.asarray(depth, dtype=np.float32)
    return np.where(np.isfinite(depth) & (depth > 0), depth, 0.0).astype(np.float32)


def load_cleargrasp_frame(root: str | Path, name: str, dataset: str = "cleargrasp") -> EvalFrame:
    """Read ClearGrasp frame ``name`` of ``root`` into an :class:`EvalFrame` at its stored size."""
    from specdepth.eval.sensor_stats import REL_JUMP, discontinuities
    from specdepth.nets.evaluate import read_cleargrasp_normals

    root = Path(root)
    path = {part: root / f"{name}-{part}" for part in _CLEARGRASP_PARTS}
    color = read_color(path["transparent-rgb-img.jpg"])
    shape = color.shape[:2]
    raw = read_cleargrasp_depth(path["transparent-depth-img.exr"])
    truth = read_cleargrasp_depth(path["opaque-depth-img.exr"])
    mask = _read_gray(path["mask.png"]) > 127
    for key in ("transparent-depth-img.exr", "opaque-depth-img.exr", "mask.png"):
        _same_size({"transparent-depth-img.exr": raw, "opaque-depth-img.exr": truth, "mask.png": mask}[key].shape,
                   shape, path[key], path["transparent-rgb-img.jpg"].name)
    intrinsics = load_intrinsics(root / "camera_intrinsics.yaml")
    if intrinsics.shape != shape:
        raise InputError(f"{root / 'camera_intrinsics.yaml'}: intrinsics are for {intrinsics.width}x{intrinsics.height} "
                         f"but frame {name} is {shape[1]}x{shape[0]}")
    normals_path = root / f"{name}-normals.exr"
    if normals_path.is_file():
        normals, _ = read_cleargrasp_normals(normals_path)
        _same_size(normals.shape, shape, normals_path, path["transparent-rgb-img.jpg"].name)
    else:
        normals = np.zeros(shape + (3,), dtype=np.float32)  # no normal rows: the oracle loses the normal term
    boundaries = discontinuities(truth, REL_JUMP, empty_is_edge=True).astype(np.float32)
    return EvalFrame(dataset=dataset, name=name, color=color, raw=raw, truth=truth, intrinsics=intrinsics,
                     regions=make_regions(raw, truth, mask, mask), true_normals=normals, true_boundaries=boundaries,
                     info={"true_normals": normals_path.is_file()})


# ---------------------------------------------------------------------------------------------
# Analytic scenes in the generator's layout (evaluation without Blender: tests, quick checks)


def write_analytic_sample(folder: str | Path, scene) -> Path:
    """Write a :class:`specdepth.synthetic.AnalyticScene` as a generator sample folder (the files
    of :data:`GENERATOR_FILES`), readable by :func:`load_generator_frame`. Its shiny objects get
    roughness 0.05 and metallic 0.9 (specular), the others roughness 0.8 and metallic 0."""
    from specdepth.io import atomic_write, write_boundaries_png, write_color, write_depth_exr, write_depth_png
    from specdepth.io import write_normals_exr
    from specdepth.jsonfile import write_json

    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    write_color(folder / "color.png", scene.color)
    write_depth_png(folder / "raw_depth.png", scene.raw_depth, 0.001)
    write_depth_exr(folder / "depth.exr", scene.depth)
    write_normals_exr(folder / "normals.exr", scene.normals)
    write_boundaries_png(folder / "boundary.png", scene.boundary.astype(np.float32))
    with atomic_write(folder / "mask.png") as tmp:
        if not cv2.imwrite(str(tmp), scene.object_mask.astype(np.uint8)):
            raise OSError(f"{folder / 'mask.png'}: could not write")
    write_json(folder / "camera.json", {"intrinsics": scene.intrinsics.to_dict()})
    objects = [{"pass_index": i + 1, "shape": o["kind"],
                "material": {"finish": "mirror" if o["shiny"] else "rough", "roughness": 0.05 if o["shiny"] else 0.8,
                             "metallic": 0.9 if o["shiny"] else 0.0}} for i, o in enumerate(scene.objects)]
    write_json(folder / "scene.json", {"source": "specdepth.synthetic.make_tabletop_scene", "seed": scene.seed,
                                       "objects": objects})
    return folder
