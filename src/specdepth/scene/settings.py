"""SamplingSettings: what a dataset's scenes are drawn from (saved inside every description)."""

from __future__ import annotations

from dataclasses import asdict, dataclass

from specdepth.camera import Intrinsics
from specdepth.errors import InputError
from specdepth.scene import catalog, presets


#: Levels of the D435 simulation a dataset can carry (None: ground truth only).
SENSOR_LEVELS = (None, "rules", "stereo")
#: Lighting of material-mode scenes (SamplingSettings.material_environment).
MATERIAL_ENVIRONMENTS = ("studio", "legacy")


@dataclass(frozen=True)
class SamplingSettings:
    """Ranges are (low, high); distances and sizes in metres, angles in degrees.

    ``camera`` is a preset name (:mod:`specdepth.scene.presets`) or an Intrinsics (recorded as
    preset ``"custom"``). ``texture_files`` / ``hdri_files`` are already-scanned file paths
    (:func:`specdepth.scene.assets.scan_asset_folder`): when ``texture_files`` is given, image
    textures come from it instead of scikit-image's images; ``hdri_files`` adds the ``hdri``
    environment, chosen with probability ``hdri_probability``.
    """

    split: str = "train"
    camera: str | Intrinsics = "square256"
    min_objects: int = 1
    max_objects: int = 6
    object_size_m: tuple[float, float] = (0.04, 0.15)  # largest bounding-box extent
    object_distance_m: tuple[float, float] = (0.2, 1.0)  # camera to every whole object
    camera_elevation_deg: tuple[float, float] = (20.0, 75.0)  # above the table plane
    drop_gap_m: tuple[float, float] = (0.01, 0.12)  # table to the object's bounding sphere
    table_size_m: tuple[float, float] = (1.5, 4.0)
    texture_files: tuple[str, ...] = ()
    hdri_files: tuple[str, ...] = ()
    hdri_probability: float = 0.75
    material_metallic: bool = True  # False: the thesis's second material experiment (metallic 0)
    point_light_probability: float = 0.5  # material mode: a point light near the camera
    #: material mode's lighting: "studio" (softboxes, strips, windows: sampling's photo studio,
    #: in place of the sky / studio / emitters; hdri_files are still drawn) or "legacy"
    #: (generator version 5's draw)
    material_environment: str = "studio"
    #: tabletop mode: each object is transparent (glass, clear plastic; a vessel shape) with
    #: this probability, so it is the expected share of transparent objects
    transparent_fraction: float = 1.0 / 3.0
    #: tabletop mode: color.png is what a D435's colour stream would give (noise, blur and
    #: sharpening, exposure and white-balance error, YUYV, sometimes JPEG;
    #: :mod:`specdepth.sensor.color_stream`); False keeps the clean render
    color_stream: bool = True
    render_samples: int = 16
    denoise: bool = True
    settle_frames: int = 150  # enough for the drops to come to rest (docs/scene/notes.md)
    #: simulated D435 raw depth beside the truth (tabletop mode): None, "rules" or "stereo"
    #: (:mod:`specdepth.sensor`); ``keep_ir`` keeps the stereo level's IR pair.
    sensor: str | None = None
    keep_ir: bool = False

    def __post_init__(self) -> None:
        if self.split not in catalog.SPLITS:
            raise InputError(f"split must be one of {', '.join(catalog.SPLITS)}, got {self.split!r}")
        if not isinstance(self.camera, Intrinsics):
            presets.preset(self.camera)  # raises InputError listing the names
        if not 1 <= self.min_objects <= self.max_objects <= 20:
            raise InputError(f"need 1 <= min_objects <= max_objects <= 20, got {self.min_objects}..{self.max_objects}")
        for name in ("object_size_m", "object_distance_m", "camera_elevation_deg", "drop_gap_m", "table_size_m"):
            lo, hi = getattr(self, name)
            if not 0 <= lo <= hi:
                raise InputError(f"{name} must be a range 0 <= low <= high, got ({lo}, {hi})")
        lo, hi = self.object_distance_m
        if hi - lo < 2 * self.object_size_m[1] + 0.1:
            raise InputError(
                f"object_distance_m {self.object_distance_m} is too narrow for objects up to {self.object_size_m[1]} m"
            )
        if self.camera_elevation_deg[1] > 85:
            raise InputError("camera_elevation_deg must stay <= 85 (the up vector is world z)")
        if self.material_environment not in MATERIAL_ENVIRONMENTS:
            raise InputError(f"material_environment must be one of {', '.join(MATERIAL_ENVIRONMENTS)}, "
                             f"got {self.material_environment!r}")
        for name in ("hdri_probability", "point_light_probability", "transparent_fraction"):
            if not 0 <= getattr(self, name) <= 1:
                raise InputError(f"{name} must be in [0, 1], got {getattr(self, name)}")
        if self.transparent_fraction > 0 and not catalog.shapes_in(self.split, vessels_only=True):
            raise InputError(f"transparent_fraction is {self.transparent_fraction} but the {self.split!r} shapes have "
                             "no vessel for a transparent object; use transparent_fraction 0 or another split")
        if self.sensor not in SENSOR_LEVELS:
            raise InputError(f"sensor must be one of {', '.join(map(str, SENSOR_LEVELS))}, got {self.sensor!r}")
        if self.keep_ir and self.sensor != "stereo":
            raise InputError("keep_ir needs sensor 'stereo' (only the stereo level renders IR images)")
        if self.render_samples < 1 or self.settle_frames < 1:
            raise InputError("render_samples and settle_frames must be >= 1")
        # Tuples, so that settings hash and compare by value.
        object.__setattr__(self, "texture_files", tuple(self.texture_files))
        object.__setattr__(self, "hdri_files", tuple(self.hdri_files))

    def intrinsics(self) -> Intrinsics:
        return self.camera if isinstance(self.camera, Intrinsics) else presets.preset(self.camera)

    def preset_name(self) -> str:
        return "custom" if isinstance(self.camera, Intrinsics) else self.camera

    def to_dict(self) -> dict:
        """JSON-ready copy (tuples become lists, an Intrinsics camera its dict)."""
        out = asdict(self)
        if isinstance(self.camera, Intrinsics):
            out["camera"] = self.camera.to_dict()
        return {k: list(v) if isinstance(v, tuple) else v for k, v in out.items()}
