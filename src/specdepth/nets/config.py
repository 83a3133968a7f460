"""The training configurations: typed dataclasses, one base (:class:`RunConfig`) and one per
network family (:class:`TrainConfig`: normals, boundaries, joint; :class:`MaterialTrainConfig`),
saved resolved as ``RUN_DIR/config.json``.

"Resolved" means that everything chosen at run time is written down too: the input
normalisation computed from the training set (``mean``/``std``), the number of samples found,
the versions. A run is reproduced from its config.json alone (``specdepth train --resume``
reads it back).
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from pathlib import Path
from typing import ClassVar

from specdepth.errors import InputError
from specdepth.nets import ARCHS, TASKS

#: How the best epoch is chosen: "loss" (validation loss, else training loss) or
#: "object_normal_mean" (validation normals' mean angle over object pixels; needs --val).
SELECTIONS = ("auto", "loss", "object_normal_mean")
IMAGENET_MEAN = (0.485, 0.456, 0.406)
IMAGENET_STD = (0.229, 0.224, 0.225)
NORMALIZATIONS = ("dataset", "imagenet")
CONFIG_FORMAT = "specdepth.nets.train-config/1"
MATERIAL_CONFIG_FORMAT = "specdepth.nets.material-config/1"
# The material network's input (specdepth.nets.material_inputs; here so that --help reads them
# without numpy): channels (3 masked, 6 masked + full), the crop side in pixels, the crop margin.
MATERIAL_INPUTS = (3, 6)
#: timm encoders of the material network whose training step was measured (docs/nets/notes.md).
MATERIAL_ENCODERS = ("resnet18", "resnet10t", "mobilenetv3_large_100", "efficientnet_b0", "inception_v4")
DEFAULT_MATERIAL_ENCODER = "resnet18"
DEFAULT_SIZE = 128
DEFAULT_MARGIN = 0.15
INIT_AND_PRETRAINED = ("--init and --pretrained: give one (--init starts from the weights of an earlier network, "
                       "--pretrained the encoder from ImageNet's)")


@dataclass
class Augment:
    """Training augmentation (thesis III.3): Gaussian blur for every task, colour jitter
    (brightness, contrast, saturation, hue, as torchvision's ColorJitter factors) for boundaries.
    ``hflip`` mirrors image and maps (negating the normals' x), exact for a centred principal
    point. All drawn from numpy.random.default_rng((seed, epoch, sample index))."""

    blur_p: float = 0.5
    blur_sigma: tuple[float, float] = (0.1, 2.0)  # pixels at the training resolution
    jitter: bool | None = None  # None: on for boundaries and joint, off for normals (thesis)
    brightness: float = 0.2
    contrast: float = 0.2
    saturation: float = 0.2
    hue: float = 0.05  # fraction of the hue circle
    hflip: bool = True
    random_crop: bool = True  # crop position random (else centred) when the aspect ratio differs


@dataclass
class RunConfig:
    """What every training configuration shares (a dataclass per task family: :class:`TrainConfig`,
    :class:`MaterialTrainConfig`): the run folder and data, the schedule, the weights name, and the
    resolved config as strict JSON with its format checked. Paths are stored as given (strings)."""

    #: What the messages call the config ("a specdepth <KIND> config").
    KIND: ClassVar[str] = "training"
    #: Options that may differ when a run is resumed; everything else comes from RUN_DIR/config.json.
    RESUMABLE: ClassVar[tuple[str, ...]] = ("epochs", "workers", "progress", "threads", "device")

    data: str = ""
    output: str = ""
    val: str | None = None
    encoder: str = "resnet18"
    pretrained: bool = False  # encoder from ImageNet weights (specdepth.nets.pretrained)
    init: dict | None = None  # {"file", "sha256"}: start from these weights (specdepth.nets.init_weights)
    epochs: int = 10
    batch: int = 8  # per process
    lr: float = 1e-4
    lr_factor: float = 0.1  # ReduceLROnPlateau
    lr_patience: int = 2  # epochs without improvement before the factor applies
    workers: int = 2  # data-loading processes
    seed: int = 0
    bf16: bool = False  # autocast to bfloat16 (CPU with AMX, or CUDA)
    threads: int | None = None  # torch intra-op threads on CPU (None: torch's default)
    device: str = "auto"  # auto: cuda:<LOCAL_RANK> when available, else cpu
    max_samples: int | None = None  # use only the first N training samples
    name: str | None = None  # weights file name; default: default_name()
    progress: bool = True
    # resolved at the start of the run
    mean: list[float] | None = None  # input normalisation actually used
    std: list[float] | None = None
    train_samples: int | None = None
    val_samples: int | None = None
    versions: dict = field(default_factory=dict)
    format: str = ""

    @property
    def total_epochs(self) -> int:
        return self.epochs

    @property
    def weights_name(self) -> str:
        return self.name or self.default_name()

    def default_name(self) -> str:
        raise NotImplementedError

    def common_problems(self, min_batch: int = 1, min_samples: int = 1) -> list[str]:
        """What is wrong with the options every run has (``min_batch``, ``min_samples``: the
        smallest batch and --count this kind of network trains with)."""
        problems = []
        if self.epochs < 0:
            problems.append("epochs must not be negative")
        if self.batch < min_batch:
            problems.append(f"batch must be >= {min_batch}{' (BatchNorm)' if min_batch > 1 else ''}, got {self.batch}")
        if not self.lr > 0:
            problems.append("the learning rate must be positive")
        if self.workers < 0:
            problems.append(f"workers must be >= 0, got {self.workers}")
        if self.max_samples is not None and self.max_samples < min_samples:
            problems.append(f"max samples must be >= {min_samples}, got {self.max_samples}")
        if self.pretrained and self.init:
            problems.append(INIT_AND_PRETRAINED)
        elif self.pretrained:
            from specdepth.nets.pretrained import require_pretrained

            try:
                require_pretrained(self.encoder)
            except InputError as err:
                problems.append(str(err))
        return problems

    def to_dict(self) -> dict:
        return dataclasses.asdict(self)

    @classmethod
    def checked_fields(cls, data: dict, source: str) -> dict:
        """A copy of ``data``; InputError naming ``source`` unless it is a config of this class."""
        fields = {f.name: f for f in dataclasses.fields(cls)}
        if not isinstance(data, dict) or data.get("format") != fields["format"].default:
            raise InputError(f"{source}: not a specdepth {cls.KIND} config ({fields['format'].default})")
        unknown = sorted(set(data) - set(fields))
        if unknown:
            raise InputError(f"{source}: unknown config keys {unknown}")
        return dict(data)

    @classmethod
    def from_dict(cls, data: dict, source: str = "config"):
        return cls(**cls.checked_fields(data, source))

    def save(self, path: str | Path) -> None:
        from specdepth.io.jsonfile import write_json

        write_json(path, self.to_dict())

    @classmethod
    def load(cls, path: str | Path):
        from specdepth.io.jsonfile import read_json

        return cls.from_dict(read_json(path, f"a specdepth {cls.KIND} config.json"), str(path))


@dataclass
class TrainConfig(RunConfig):
    """Everything one training run of a map network (normals, boundaries, joint) depends on."""

    RESUMABLE: ClassVar[tuple[str, ...]] = ("epochs", "stage2_epochs", "workers", "progress", "threads", "device")

    task: str = "normals"
    arch: str = "unet"
    joint_decoder: str = "shared"
    decoder_channels: list[int] | int | None = None  # None: smp's defaults
    resolution: tuple[int, int] = (256, 256)  # training (width, height), multiples of the stride
    channels_last: bool = False
    normal_loss: str = "cosine"  # cosine | angle | aleatoric (needs the confidence head)
    boundary_weight: float = 10.0
    boundary_loss_weight: float = 1.0  # joint: loss = normal + this x boundary
    heads: list[str] = field(default_factory=list)  # extra heads: confidence, reliability, transparent
    input_layout: str = "rgb"  # rgb (3 channels) | rgbd (+ raw depth / DEPTH_SCALE_M and its validity)
    object_share: float = 0.0  # share of the normal loss on object pixels (0: plain mean over pixels)
    object_crop_p: float = 0.0  # probability of a crop around an object per training item
    object_crop_scale: tuple[float, float] = (1.5, 3.0)  # that crop: the object's box times a factor in this range
    reliability_loss_weight: float = 1.0
    transparent_loss_weight: float = 1.0
    # best epoch by: auto (resolved at the start: object_normal_mean when object_share > 0 and
    # --val is given, else loss), loss, object_normal_mean
    select: str = "auto"
    normalization: str = "dataset"
    stats_images: int = 256  # training images (evenly spaced) for the dataset mean/std
    augment: Augment = field(default_factory=Augment)
    # Optional second stage (thesis III.3.1): more epochs on a second dataset at a lower lr.
    stage2_data: str | None = None
    stage2_epochs: int = 0
    stage2_lr: float = 1e-5
    stage2_samples: int | None = None  # resolved
    format: str = CONFIG_FORMAT

    @property
    def total_epochs(self) -> int:
        return self.epochs + (self.stage2_epochs if self.stage2_data else 0)

    def labels(self) -> tuple[str, ...]:
        """The Dataset labels (:data:`specdepth.nets.samples.LABELS`) this run's losses need."""
        wanted = (("object",) if self.object_share > 0 and self.task != "boundaries" else ()) + tuple(
            h for h in ("reliability", "transparent") if h in (self.heads or []))
        return wanted

    def selection(self) -> str:
        """The resolved :attr:`select`: "loss" or "object_normal_mean"."""
        if self.select != "auto":
            return self.select
        return "object_normal_mean" if self.object_share > 0 and self.val and self.task != "boundaries" else "loss"

    def jitter_on(self) -> bool:
        return self.augment.jitter if self.augment.jitter is not None else self.task != "normals"

    def check(self) -> None:
        """Raise InputError for values no run can use (paths are checked when opened)."""
        problems = []
        if self.task not in TASKS:
            problems.append(f"task must be one of {', '.join(TASKS)}, got {self.task!r}")
        if self.arch not in ARCHS:
            problems.append(f"arch must be one of {', '.join(ARCHS)}, got {self.arch!r}")
        if self.normalization not in NORMALIZATIONS:
            problems.append(f"normalization must be one of {', '.join(NORMALIZATIONS)}, got {self.normalization!r}")
        stride = 32 if self.arch == "unet" else 8
        w, h = self.resolution
        if w <= 0 or h <= 0 or w % stride or h % stride:
            problems.append(f"resolution {w}x{h}: width and height must be positive multiples of {stride} for {self.arch}")
        if self.stage2_epochs < 0:
            problems.append("epochs must not be negative")
        if self.arch == "deeplabv3" and self.batch < 2:
            problems.append("deeplabv3 needs --batch >= 2 in training (BatchNorm on its 1x1 pooled features)")
        if not self.stage2_lr > 0:
            problems.append("the second stage's learning rate must be positive")
        from specdepth.nets.samples import INPUTS

        heads = list(self.heads or [])
        unknown = [h for h in heads if h not in ("confidence", "reliability", "transparent")]
        if unknown:
            problems.append(f"unknown heads {unknown}; choose from confidence, reliability, transparent")
        if "confidence" in heads and self.task == "boundaries":
            problems.append("the confidence head belongs to the normals: train normals or joint for it")
        if self.normal_loss not in ("cosine", "angle", "aleatoric"):
            problems.append(f"normal loss must be cosine, angle or aleatoric, got {self.normal_loss!r}")
        elif (self.normal_loss == "aleatoric") != ("confidence" in heads) and self.task != "boundaries":
            problems.append("--normal-loss aleatoric and the confidence head go together: give both "
                            "(--heads confidence --normal-loss aleatoric) or neither")
        if self.input_layout not in INPUTS:
            problems.append(f"input layout must be one of {', '.join(INPUTS)}, got {self.input_layout!r}")
        if not 0.0 <= self.object_share <= 1.0:
            problems.append(f"object share must be in [0, 1], got {self.object_share}")
        if not 0.0 <= self.object_crop_p <= 1.0:
            problems.append(f"object crop probability must be in [0, 1], got {self.object_crop_p}")
        lo, hi = self.object_crop_scale
        if not 0 < lo <= hi:
            problems.append(f"object crop scale must be (low, high) with 0 < low <= high, got {self.object_crop_scale}")
        if self.select not in SELECTIONS:
            problems.append(f"select must be one of {', '.join(SELECTIONS)}, got {self.select!r}")
        elif self.select == "object_normal_mean" and (self.task == "boundaries" or not self.val):
            problems.append("selecting the epoch by the object normals needs a normal head and --val DIR")
        problems += self.common_problems()
        if problems:
            raise InputError("; ".join(problems))

    def default_name(self) -> str:
        return f"{self.task}-{self.arch}-{self.encoder}"

    def to_dict(self) -> dict:
        d = dataclasses.asdict(self)
        d["resolution"] = list(self.resolution)
        d["object_crop_scale"] = list(self.object_crop_scale)
        d["augment"]["blur_sigma"] = list(self.augment.blur_sigma)
        return d

    @classmethod
    def from_dict(cls, data: dict, source: str = "config") -> TrainConfig:
        data = cls.checked_fields(data, source)
        aug = dict(data.pop("augment", {}) or {})
        if "blur_sigma" in aug:
            aug["blur_sigma"] = tuple(aug["blur_sigma"])
        cfg = cls(**data, augment=Augment(**aug))
        cfg.resolution = tuple(cfg.resolution)
        cfg.object_crop_scale = tuple(cfg.object_crop_scale)
        return cfg


@dataclass
class MaterialTrainConfig(RunConfig):
    """Everything a material training run depends on (thesis IV.3; :mod:`specdepth.nets.material`)."""

    KIND: ClassVar[str] = "material training"
    task: ClassVar[str] = "material"

    encoder: str = DEFAULT_MATERIAL_ENCODER  # a timm model name
    inputs: int = 6  # 3: masked image; 6: masked + full crop
    outputs: int = 5  # 5: metallic, roughness, R, G, B; 4: roughness, R, G, B
    size: int = DEFAULT_SIZE  # square input side, pixels
    margin: float = DEFAULT_MARGIN
    epochs: int = 20
    lr: float = 1e-3
    lr_patience: int = 3  # epochs without improvement before the factor applies (docs/nets/notes.md)
    workers: int = 0  # the samples are held in memory
    augment: bool = True  # crop jitter and mirroring (never colour jitter: the colour is a target)
    format: str = MATERIAL_CONFIG_FORMAT

    @property
    def channels_last(self) -> bool:
        return self.bf16

    def check(self) -> None:
        problems = []
        if self.inputs not in MATERIAL_INPUTS:
            problems.append(f"--inputs must be 3 or 6, got {self.inputs}")
        if self.outputs not in (4, 5):
            problems.append(f"--outputs must be 5 (metallic, roughness, R, G, B) or 4 (roughness, R, G, B), got {self.outputs}")
        if self.size < 32 or self.size % 32:
            problems.append(f"input size must be a multiple of 32 (>= 32), got {self.size}")
        if not 0 <= self.margin <= 2:
            problems.append(f"margin must be in [0, 2], got {self.margin}")
        import timm

        if self.encoder not in timm.list_models():
            problems.append(f"unknown timm encoder {self.encoder!r}; e.g. {', '.join(MATERIAL_ENCODERS)}")
        problems += self.common_problems(min_batch=2, min_samples=2)
        if problems:
            raise InputError("; ".join(problems))

    def default_name(self) -> str:
        return f"material-{self.encoder}-{self.inputs}ch-{self.outputs}out"
