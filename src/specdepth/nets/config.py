"""The training configuration: one typed dataclass, saved resolved as ``RUN_DIR/config.json``.

"Resolved" means that everything chosen at run time is written down too: the input
normalisation computed from the training set (``mean``/``std``), the number of samples found,
the versions. A run is reproduced from its config.json alone (``specdepth train --resume``
reads it back).
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from pathlib import Path

from specdepth.errors import InputError
from specdepth.nets import ARCHS, TASKS

#: How the best epoch is chosen: "loss" (validation loss, else training loss) or
#: "object_normal_mean" (validation normals' mean angle over object pixels; needs --val).
SELECTIONS = ("auto", "loss", "object_normal_mean")
IMAGENET_MEAN = (0.485, 0.456, 0.406)
IMAGENET_STD = (0.229, 0.224, 0.225)
NORMALIZATIONS = ("dataset", "imagenet")
CONFIG_FORMAT = "specdepth.nets.train-config/1"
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


class RunConfig:
    """What the training configurations (dataclasses with a ``format`` and a ``name`` field)
    share: the weights name, and the resolved config as strict JSON with its format checked."""

    #: What the messages call the config ("a specdepth <KIND> config").
    KIND = "training"

    @property
    def weights_name(self) -> str:
        return self.name or self.default_name()

    def default_name(self) -> str:
        raise NotImplementedError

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
    """Everything one training run depends on. Paths are stored as given (strings)."""

    task: str = "normals"
    data: str = ""
    output: str = ""
    val: str | None = None
    arch: str = "unet"
    encoder: str = "resnet18"
    pretrained: bool = False  # encoder from ImageNet weights (specdepth.nets.pretrained)
    init: dict | None = None  # {"file", "sha256"}: start from these weights (specdepth.nets.init_weights)
    joint_decoder: str = "shared"
    decoder_channels: list[int] | int | None = None  # None: smp's defaults
    resolution: tuple[int, int] = (256, 256)  # training (width, height), multiples of the stride
    epochs: int = 10
    batch: int = 8  # per process
    lr: float = 1e-4
    lr_factor: float = 0.1  # ReduceLROnPlateau
    lr_patience: int = 2  # epochs without improvement before the factor applies
    workers: int = 2
    seed: int = 0
    bf16: bool = False  # autocast to bfloat16 (CPU with AMX, or CUDA)
    channels_last: bool = False
    threads: int | None = None  # torch intra-op threads on CPU (None: torch's default)
    device: str = "auto"  # auto: cuda:<LOCAL_RANK> when available, else cpu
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
    mean: list[float] | None = None  # resolved: input normalisation actually used
    std: list[float] | None = None
    stats_images: int = 256  # training images (evenly spaced) for the dataset mean/std
    max_samples: int | None = None  # use only the first N training samples
    augment: Augment = field(default_factory=Augment)
    # Optional second stage (thesis III.3.1): more epochs on a second dataset at a lower lr.
    stage2_data: str | None = None
    stage2_epochs: int = 0
    stage2_lr: float = 1e-5
    name: str | None = None  # weights file name; default "<task>-<arch>-<encoder>"
    progress: bool = True
    # resolved at the start of the run
    train_samples: int | None = None
    val_samples: int | None = None
    stage2_samples: int | None = None
    versions: dict = field(default_factory=dict)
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
        if self.epochs < 0 or self.stage2_epochs < 0:
            problems.append("epochs must not be negative")
        if self.batch < 1:
            problems.append(f"batch must be >= 1, got {self.batch}")
        if self.arch == "deeplabv3" and self.batch < 2:
            problems.append("deeplabv3 needs --batch >= 2 in training (BatchNorm on its 1x1 pooled features)")
        if not self.lr > 0 or not self.stage2_lr > 0:
            problems.append("learning rates must be positive")
        if self.workers < 0:
            problems.append(f"workers must be >= 0, got {self.workers}")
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
        if self.max_samples is not None and self.max_samples < 1:
            problems.append(f"max samples must be >= 1, got {self.max_samples}")
        if self.pretrained and self.init:
            problems.append(INIT_AND_PRETRAINED)
        elif self.pretrained:
            from specdepth.nets.pretrained import require_pretrained

            try:
                require_pretrained(self.encoder)
            except InputError as err:
                problems.append(str(err))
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
