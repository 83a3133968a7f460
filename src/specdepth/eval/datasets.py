"""Evaluation frames: colour, raw depth, ground truth and the regions the metrics are taken over.

Two sources, one :class:`EvalFrame` each frame: a generator dataset (``specdepth generate ...
--sensor``: the sample parts of :data:`GENERATOR_PARTS`, :mod:`specdepth.scene.sample`), and
ClearGrasp's real D435 frames (:mod:`specdepth.io.cleargrasp`: raw depth, the truth of painted
copies of the glasses, their mask and normals). Regions (bool (H, W), always inside "pixels with
truth", truth > 0): ``all``, every pixel with truth; ``objects``, object pixels (material class
not background); ``diffuse``, ``specular``, ``transparent``, the object pixels of that material
class, the ground truth's one rule (:func:`specdepth.truth.material_class`, the sample part
"material_class"; ClearGrasp: every glass is transparent, so diffuse and specular are empty);
``holes``, pixels where the raw depth had no depth (raw = 0).

Ground-truth guidance for the oracle: the generator's normals and boundaries; for ClearGrasp its
``N-normals.exr`` and the discontinuities of the truth depth (:func:`specdepth.truth.discontinuities`,
as the generator's boundaries), since ClearGrasp ships no boundary maps.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from specdepth.camera import Intrinsics
from specdepth.io.intrinsics import load_intrinsics
from specdepth.io.intrinsics import intrinsics_from_dict
from specdepth.errors import InputError
from specdepth.io import cleargrasp
from specdepth.io.color import read_color
from specdepth import truth as _truth

REGIONS = ("all", "objects", "diffuse", "specular", "transparent", "holes")
#: The regions of one material class each, and the class (:mod:`specdepth.truth`).
CLASS_REGIONS = {"diffuse": _truth.DIFFUSE, "specular": _truth.SPECULAR, "transparent": _truth.TRANSPARENT}
#: The material-class rule the regions follow (:func:`specdepth.truth.material_class`), as the
#: evaluation records it (a cached result made under another rule is recomputed).
CLASS_RULE = {"specular_min_metallic": _truth.SPECULAR_MIN_METALLIC,
              "specular_max_roughness": _truth.SPECULAR_MAX_ROUGHNESS,
              "transparent_min_transmission": _truth.TRANSPARENT_MIN_TRANSMISSION}

#: The sample parts (:data:`specdepth.scene.sample.FILES`) a generator sample must have.
GENERATOR_PARTS = ("color", "raw_depth", "depth", "mask", "normals", "boundary", "camera", "scene")
#: ... and the ones evaluation reads besides, which read_sample derives when the file is missing
#: (material_class.png: from the mask and scene.json in samples made before it existed).
_DERIVED_PARTS = ("material_class",)
#: The files of a ClearGrasp frame evaluation needs (N-normals.exr is optional).
_CLEARGRASP_PARTS = (cleargrasp.COLOR, cleargrasp.RAW, cleargrasp.TRUTH, cleargrasp.MASK)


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


def make_regions(raw: np.ndarray, truth: np.ndarray, classes: np.ndarray) -> dict[str, np.ndarray]:
    """The evaluation regions (bool (H, W) each, :data:`REGIONS`) from raw and true depth
    (metres, 0 = none) and the material classes (uint8 (H, W), :mod:`specdepth.truth`)."""
    has_truth = truth > 0
    regions = {"all": has_truth, "objects": has_truth & (classes != _truth.BACKGROUND)}
    regions.update({name: has_truth & (classes == c) for name, c in CLASS_REGIONS.items()})
    regions["holes"] = has_truth & ~(raw > 0)
    return regions


def _same_size(shape: tuple[int, ...], reference: tuple[int, int], path: Path, reference_name: str) -> None:
    if tuple(shape[:2]) != tuple(reference):
        raise InputError(f"{path}: size {shape[1]}x{shape[0]} differs from {reference_name} "
                         f"({reference[1]}x{reference[0]}); the frame's files must be aligned and of one size")


# ---------------------------------------------------------------------------------------------
# Generator datasets


def generator_sources(root: str | Path, dataset: str | None = None, limit: int | None = None) -> list[FrameSource]:
    """The sample folders of a generator dataset with simulated raw depth, in index order
    (the first ``limit``). Raises InputError for a missing folder, no samples, or a sample that
    lacks one of the files of :data:`GENERATOR_PARTS`."""
    from specdepth.scene.dataset import sample_folders
    from specdepth.scene.sample import FILES, missing_files

    root = Path(root)
    folders = sample_folders(root, limit, made_by="specdepth generate --sensor")
    for folder in folders:
        missing = missing_files(folder, GENERATOR_PARTS)
        if missing:
            hint = " (simulate the sensor with specdepth sensor)" if FILES["raw_depth"] in missing else ""
            raise InputError(f"{folder}: missing {', '.join(missing)}; evaluation needs "
                             f"{', '.join(FILES[p] for p in GENERATOR_PARTS)}{hint}")
    dataset = dataset or root.name
    return [FrameSource(dataset, f.name, lambda f=f: load_generator_frame(f, dataset)) for f in folders]


def load_generator_frame(folder: str | Path, dataset: str = "") -> EvalFrame:
    """Read one generator sample folder into an :class:`EvalFrame`."""
    from specdepth.scene.sample import FILES, boundary_mask, read_sample

    folder = Path(folder)
    s = read_sample(folder, GENERATOR_PARTS + _DERIVED_PARTS)
    shape = s["color"].shape[:2]
    camera = s["camera"]
    intrinsics = intrinsics_from_dict(camera.get("intrinsics", camera) if isinstance(camera, dict) else camera,
                                      source=str(folder / FILES["camera"]))
    if intrinsics.shape != shape:
        raise InputError(f"{folder / FILES['camera']}: intrinsics are for {intrinsics.width}x{intrinsics.height} "
                         f"but {FILES['color']} is {shape[1]}x{shape[0]}")
    try:
        objects = s["scene"]["objects"]
        classes = [_truth.material_class(o["material"]) for o in objects]
    except (KeyError, TypeError, ValueError):
        raise InputError(f"{folder / FILES['scene']}: no objects with pass_index and material; "
                         "expected a scene.json written by specdepth generate") from None
    raw, truth = s["raw_depth"], s["depth"]
    info = {"objects": len(objects), **{f"{name}_objects": classes.count(c) for name, c in CLASS_REGIONS.items()}}
    return EvalFrame(dataset=dataset, name=folder.name, color=s["color"], raw=raw, truth=truth, intrinsics=intrinsics,
                     regions=make_regions(raw, truth, s["material_class"]), true_normals=s["normals"],
                     true_boundaries=boundary_mask(s["boundary"]).astype(np.float32), info=info)


# ---------------------------------------------------------------------------------------------
# ClearGrasp real frames


def cleargrasp_sources(root: str | Path, dataset: str = "cleargrasp", limit: int | None = None) -> list[FrameSource]:
    """The frames of a ClearGrasp real-data folder (every N with all of N-transparent-rgb-img.jpg,
    N-transparent-depth-img.exr, N-opaque-depth-img.exr and N-mask.png), in name order, plus its
    camera_intrinsics.yaml. Raises InputError when the folder, the intrinsics or every frame is
    missing, or a frame lacks one of its files."""
    root = Path(root)
    names = cleargrasp.frame_names(root, "a ClearGrasp folder (N-transparent-rgb-img.jpg, ..., camera_intrinsics.yaml)")
    yaml_path = root / cleargrasp.INTRINSICS_FILE
    if not yaml_path.is_file():
        raise InputError(f"{yaml_path}: file not found; a ClearGrasp folder needs its camera_intrinsics.yaml")
    if limit is not None:
        names = names[:limit]
    if not names:
        raise InputError(f"{root}: no ClearGrasp frames (N-transparent-rgb-img.jpg with its depth, truth and mask)")
    for name in names:
        missing = [p.name for p in (cleargrasp.frame_path(root, name, part) for part in _CLEARGRASP_PARTS)
                   if not p.is_file()]
        if missing:
            raise InputError(f"{root}: frame {name} lacks {', '.join(missing)}")
    return [FrameSource(dataset, n, lambda n=n: load_cleargrasp_frame(root, n, dataset)) for n in names]


def load_cleargrasp_frame(root: str | Path, name: str, dataset: str = "cleargrasp") -> EvalFrame:
    """Read ClearGrasp frame ``name`` of ``root`` into an :class:`EvalFrame` at its stored size."""
    from specdepth.truth import discontinuities

    root = Path(root)
    path = {part: cleargrasp.frame_path(root, name, part) for part in _CLEARGRASP_PARTS + (cleargrasp.NORMALS,)}
    color = read_color(path[cleargrasp.COLOR])
    shape = color.shape[:2]
    raw = cleargrasp.read_cleargrasp_depth(path[cleargrasp.RAW])
    truth = cleargrasp.read_cleargrasp_depth(path[cleargrasp.TRUTH])
    mask = cleargrasp.read_cleargrasp_mask(path[cleargrasp.MASK])
    for part, array in ((cleargrasp.RAW, raw), (cleargrasp.TRUTH, truth), (cleargrasp.MASK, mask)):
        _same_size(array.shape, shape, path[part], path[cleargrasp.COLOR].name)
    intrinsics = load_intrinsics(root / cleargrasp.INTRINSICS_FILE)
    if intrinsics.shape != shape:
        raise InputError(f"{root / cleargrasp.INTRINSICS_FILE}: intrinsics are for {intrinsics.width}x{intrinsics.height} "
                         f"but frame {name} is {shape[1]}x{shape[0]}")
    has_normals = path[cleargrasp.NORMALS].is_file()
    if has_normals:
        normals, _ = cleargrasp.read_cleargrasp_normals(path[cleargrasp.NORMALS])
        _same_size(normals.shape, shape, path[cleargrasp.NORMALS], path[cleargrasp.COLOR].name)
    else:
        normals = np.zeros(shape + (3,), dtype=np.float32)  # no normal rows: the oracle loses the normal term
    boundaries = discontinuities(truth, empty_is_edge=True).astype(np.float32)
    return EvalFrame(dataset=dataset, name=name, color=color, raw=raw, truth=truth, intrinsics=intrinsics,
                     regions=make_regions(raw, truth, np.where(mask, _truth.TRANSPARENT, _truth.BACKGROUND)),
                     true_normals=normals, true_boundaries=boundaries,
                     info={"true_normals": has_normals})


# ---------------------------------------------------------------------------------------------
# Analytic scenes in the generator's layout (evaluation without Blender: tests, quick checks)


def write_analytic_sample(folder: str | Path, scene) -> Path:
    """Write a :class:`specdepth.scene.analytic.AnalyticScene` as a generator sample folder (the parts
    of :data:`GENERATOR_PARTS` and material_class), readable by :func:`load_generator_frame`. Its
    objects keep the scene's materials (shiny: mirror metal or glossy paint, so the specular class;
    the others matte, diffuse)."""
    from specdepth.scene.sample import write_sample

    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    objects = [{"pass_index": i + 1, "shape": o["kind"], "material": dict(o["material"])}
               for i, o in enumerate(scene.objects)]
    mask = scene.object_mask.astype(np.uint8)
    write_sample(folder, {"color": scene.color, "raw_depth": scene.raw_depth, "depth": scene.depth,
                          "normals": scene.normals, "boundary": scene.boundary.astype(np.float32), "mask": mask,
                          "material_class": _truth.class_map(mask, {"objects": objects}),
                          "camera": {"intrinsics": scene.intrinsics.to_dict()},
                          "scene": {"source": "specdepth.scene.analytic.make_tabletop_scene", "seed": scene.seed,
                                    "objects": objects}})
    return folder
