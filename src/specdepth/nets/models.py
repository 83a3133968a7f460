"""The networks of thesis III.3: one factory, :func:`build_model`; :func:`save_weights` and
:func:`load_weights` write and read them (format: :mod:`specdepth.nets.card`). An encoder of
segmentation_models_pytorch (``encoder_weights=None``: no download, the weights come from our
training) feeds a U-Net or DeepLabV3 decoder and one head per output:

- ``normals``: 3 channels, L2-normalised over the channels in float32 (also under bf16): unit
  vectors in the OpenCV camera frame, as the training data stores them;
- ``boundary``: 1 channel of logits (the inference wrappers of :mod:`~specdepth.nets.predict`
  and :mod:`~specdepth.nets.export` apply the sigmoid); optional extra ``heads`` (:data:`HEADS`):
  ``confidence`` (κ = elu + 1 + 0.01 > 0, the normals' angular concentration, Bae et al. 2021),
  ``reliability`` and ``transparent`` (logits of P(raw depth missing or wrong), P(transparent)).

``task="joint"`` shares one encoder between both heads; ``joint_decoder`` chooses one shared
decoder (cheapest) or a decoder per head. :class:`SpecNet.forward` maps (B, 3, H, W), H and W
(B, 5, H, W) for ``in_channels=5``
(RGB-D), multiples of :attr:`SpecNet.stride` (32 for U-Net, 8 for DeepLabV3; :func:`pad_to_multiple
<specdepth.nets.padding.pad_to_multiple>` pads), to ``{"normals": (B, 3, H, W), "boundary": ...}``.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import torch
import torch.nn.functional as F
from torch import nn

from specdepth.errors import InputError
from specdepth.nets import ARCHS, ENCODERS, JOINT_DECODERS, TASKS
from specdepth.nets.card import (CARD_FORMAT, OUTPUT_DOCS, card_path, read_card, sha256_file, utc_now, verify_hash,
                                 write_card)

OUTPUTS = {"normals": ("normals",), "boundaries": ("boundary",), "joint": ("normals", "boundary")}
#: The optional extra heads, after the task's outputs (1 channel each).
HEADS = ("confidence", "reliability", "transparent")
CHANNELS = {"normals": 3, "boundary": 1, "confidence": 1, "reliability": 1, "transparent": 1}
#: Heads whose raw output is logits (inference applies the sigmoid).
LOGIT_OUTPUTS = ("boundary", "reliability", "transparent")
#: The smallest κ of the confidence head (as Bae et al.): κ = elu(x) + 1 + KAPPA_MIN.
KAPPA_MIN = 0.01
DEFAULT_UNET_DECODER = (256, 128, 64, 32, 16)


def padded_size(height: int, width: int, stride: int) -> tuple[int, int]:
    """(H', W'): the smallest multiples of ``stride`` that are >= (height, width)."""
    return -(-height // stride) * stride, -(-width // stride) * stride


class SpecNet(nn.Module):
    """Encoder + decoder(s) + heads; see the module docstring. Build it with :func:`build_model`."""

    def __init__(self, task: str, arch: str, encoder: str, joint_decoder: str = "shared",
                 decoder_channels: Sequence[int] | int | None = None, in_channels: int = 3,
                 heads: Sequence[str] = ()) -> None:
        super().__init__()
        import segmentation_models_pytorch as smp
        from segmentation_models_pytorch.base import SegmentationHead
        from segmentation_models_pytorch.base import initialization as init

        self.task, self.arch, self.encoder_name, self.joint_decoder = task, arch, encoder, joint_decoder
        self.heads_extra = tuple(heads)
        self.in_channels = int(in_channels)
        self.outputs = OUTPUTS[task] + self.heads_extra
        routes = {name: ("shared" if task == "joint" and joint_decoder == "shared" else name) for name in OUTPUTS[task]}
        for name in self.heads_extra:  # extra heads share a decoder: the normals' (confidence) or the first one
            routes[name] = routes["normals"] if name == "confidence" else routes[OUTPUTS[task][0]]
        kwargs: dict = {"encoder_name": encoder, "encoder_weights": None, "in_channels": in_channels, "classes": 1}
        if arch == "unet":
            channels = tuple(decoder_channels) if decoder_channels is not None else DEFAULT_UNET_DECODER
            kwargs["decoder_channels"] = channels
            head_in, kernel, upsampling = channels[-1], 3, 1
            self.stride = 32
        else:
            channels = int(decoder_channels) if decoder_channels is not None else 256
            kwargs["decoder_channels"] = channels
            head_in, kernel, upsampling = channels, 1, 8
            self.stride = 8
        self.decoder_channels = channels
        base = smp.create_model(arch, **kwargs)
        self.encoder = base.encoder
        self.decoders = nn.ModuleDict()
        for route in dict.fromkeys(routes.values()):
            if not self.decoders:
                self.decoders[route] = base.decoder
            else:  # another decoder of the same shape, freshly initialised
                other = smp.create_model(arch, **kwargs)
                self.decoders[route] = other.decoder
        self.routes = routes
        self.heads = nn.ModuleDict()
        for name in self.outputs:
            head = SegmentationHead(head_in, CHANNELS[name], kernel_size=kernel, upsampling=upsampling)
            init.initialize_head(head)
            self.heads[name] = head

    def check_input(self, x: torch.Tensor) -> None:
        """Raise ValueError unless x is (B, in_channels, H, W) with H, W multiples of the stride."""
        if x.ndim != 4:
            raise ValueError(f"input must be (B, C, H, W), got shape {tuple(x.shape)}")
        if int(x.shape[1]) != self.in_channels:
            raise ValueError(f"input has {int(x.shape[1])} channels; this network takes {self.in_channels} "
                             f"({'RGB' if self.in_channels == 3 else 'RGB, raw depth, depth validity'})")
        h, w = int(x.shape[-2]), int(x.shape[-1])
        if h % self.stride or w % self.stride:
            ph, pw = padded_size(h, w, self.stride)
            raise ValueError(f"input is {w}x{h} (W x H); this {self.arch}-{self.encoder_name} network needs height and "
                             f"width that are multiples of {self.stride}: pad to {pw}x{ph} "
                             "(specdepth.nets.padding.pad_to_multiple does, with reflection)")

    def forward(self, x: torch.Tensor) -> dict[str, torch.Tensor]:
        if not (torch.jit.is_tracing() or torch.jit.is_scripting() or torch.compiler.is_compiling()):
            self.check_input(x)
        features = self.encoder(x)
        decoded = {route: decoder(features) for route, decoder in self.decoders.items()}
        out = {}
        for name in self.outputs:
            y = self.heads[name](decoded[self.routes[name]])
            if name == "normals":
                y = F.normalize(y.float(), dim=1, eps=1e-6)
            elif name == "confidence":
                y = F.elu(y.float()) + (1.0 + KAPPA_MIN)
            out[name] = y
        return out


def is_known_encoder(name: str) -> bool:
    """Whether smp can build the encoder ``name`` (one of its names, or ``tu-<timm model>``)."""
    import segmentation_models_pytorch as smp

    return name in smp.encoders.get_encoder_names() or name.startswith("tu-")


def build_model(task: str, arch: str = "unet", encoder: str = "resnet18", joint_decoder: str = "shared",
                decoder_channels: Sequence[int] | int | None = None, seed: int | None = None,
                pretrained: bool = False, heads: Sequence[str] = (), in_channels: int = 3) -> SpecNet:
    """The network for ``task`` ("normals" | "boundaries" | "joint").

    Args:
        arch: "unet" (stride 32) or "deeplabv3" (output stride 8; needs batch >= 2 in training,
            its ASPP pooling runs BatchNorm on 1x1 maps).
        encoder: an smp encoder name, e.g. one of :data:`ENCODERS`. Weights are random
            (``encoder_weights=None``) unless ``pretrained``; load trained ones with :func:`load_weights`.
        joint_decoder: for "joint": "shared" (one decoder, two heads) or "separate".
        decoder_channels: U-Net: the five decoder widths (default (256, 128, 64, 32, 16));
            DeepLabV3: the ASPP width (default 256). Small values make tiny test models.
        seed: seed torch's generator before building, for reproducible initial weights.
        pretrained: start the encoder from ImageNet weights (:mod:`specdepth.nets.pretrained`:
            the ``timm-``/``tu-tf_efficientnet_lite0..2`` encoders, wheels in the ``[train]`` extra).
        heads: extra heads, a subset of :data:`HEADS` ("confidence" needs a normal head).
        in_channels: 3 (RGB) or 5 (RGB-D: RGB, raw depth, its validity; see
            :data:`specdepth.nets.samples.INPUT_CHANNELS`).

    Raises:
        ValueError: an unknown task, arch, joint_decoder, encoder name or head, or bad in_channels.
        InputError: ``pretrained`` for an encoder without ImageNet weights installed.
    """
    if task not in TASKS:
        raise ValueError(f"task must be one of {', '.join(TASKS)}, got {task!r}")
    if arch not in ARCHS:
        raise ValueError(f"arch must be one of {', '.join(ARCHS)}, got {arch!r}")
    if joint_decoder not in JOINT_DECODERS:
        raise ValueError(f"joint_decoder must be one of {', '.join(JOINT_DECODERS)}, got {joint_decoder!r}")
    if not is_known_encoder(encoder):
        raise ValueError(f"unknown encoder {encoder!r}; candidates: {', '.join(ENCODERS)} "
                         "(or any name in segmentation_models_pytorch.encoders.get_encoder_names(), or tu-<timm model>)")
    heads = check_heads(task, heads)
    if in_channels not in (3, 5):
        raise ValueError(f"in_channels must be 3 (RGB) or 5 (RGB-D), got {in_channels}")
    if seed is not None:
        torch.manual_seed(seed)
    if pretrained:
        from specdepth.nets.pretrained import load_imagenet_weights, require_pretrained

        require_pretrained(encoder)
    model = SpecNet(task, arch, encoder, joint_decoder, decoder_channels, in_channels, heads)
    if pretrained:
        load_imagenet_weights(model.encoder, encoder)
    return model


def check_heads(task: str, heads: Sequence[str]) -> tuple[str, ...]:
    """``heads`` as a tuple in :data:`HEADS` order; ValueError for an unknown head or a confidence
    head without normals."""
    heads = tuple(dict.fromkeys(heads))
    unknown = [h for h in heads if h not in HEADS]
    if unknown:
        raise ValueError(f"unknown heads {unknown}; choose from {', '.join(HEADS)}")
    if "confidence" in heads and "normals" not in OUTPUTS.get(task, ()):
        raise ValueError(f"the confidence head belongs to the normals; task {task!r} has none (use normals or joint)")
    return tuple(h for h in HEADS if h in heads)


def model_spec(model: SpecNet) -> dict:
    """What :func:`build_model` needs to rebuild ``model`` (stored in checkpoints and model cards).
    Other networks (the material network, :mod:`specdepth.nets.material`) describe themselves
    with their own ``spec()``."""
    if not isinstance(model, SpecNet) and hasattr(model, "spec"):
        return model.spec()
    channels = model.decoder_channels
    spec = {"task": model.task, "arch": model.arch, "encoder": model.encoder_name, "joint_decoder": model.joint_decoder,
            "decoder_channels": list(channels) if isinstance(channels, tuple) else channels, "stride": model.stride,
            "outputs": list(model.outputs)}
    if model.heads_extra or model.in_channels != 3:  # absent: RGB, no extra heads (cards of before)
        spec |= {"heads": list(model.heads_extra), "in_channels": model.in_channels}
    return spec


def model_from_spec(spec: dict) -> SpecNet:
    """Inverse of :func:`model_spec` (random weights)."""
    if spec.get("task") == "material":
        from specdepth.nets.material import material_from_spec

        return material_from_spec(spec)
    channels = spec.get("decoder_channels")
    return build_model(spec["task"], spec["arch"], spec["encoder"], spec.get("joint_decoder", "shared"),
                       tuple(channels) if isinstance(channels, list) else channels,
                       heads=tuple(spec.get("heads", ())), in_channels=int(spec.get("in_channels", 3)))


class InferenceNet(nn.Module):
    """``model`` for inference and export: returns a tuple in the order of ``model.outputs``,
    normals (B, 3, H, W) unit, confidence κ (B, 1, H, W) as is, and the probabilities
    (sigmoid of the logits) of boundary, reliability (raw depth missing or wrong) and transparent."""

    def __init__(self, model: SpecNet) -> None:
        super().__init__()
        self.model = model
        self.outputs = model.outputs

    def forward(self, x: torch.Tensor) -> tuple[torch.Tensor, ...]:
        out = self.model(x)
        return tuple(torch.sigmoid(out[name].float()) if name in LOGIT_OUTPUTS else out[name] for name in self.outputs)


# ------------------------------------------------------------------ weights files (nets.card)


def save_weights(model, path: str | Path, card: dict, half: bool = True) -> dict:
    """Write ``model``'s state as ``path`` (.safetensors; floating tensors as float16 when ``half``)
    and the card beside it with file, dtype and SHA-256 filled in. Returns the card written."""
    from safetensors.torch import save_file

    from specdepth.io.atomic import atomic_write

    path = Path(path)
    if path.suffix != ".safetensors":
        raise ValueError(f"weights path must end in .safetensors, got {path}")
    state = {}
    for key, value in model.state_dict().items():
        value = value.detach().to("cpu")
        if half and value.is_floating_point():
            value = value.to(torch.float16)
        state[key] = value.contiguous()
    with atomic_write(path) as tmp:
        save_file(state, str(tmp), metadata={"format": CARD_FORMAT, "name": path.stem})
    card = dict(card)
    card.update({"format": CARD_FORMAT, "name": path.stem, "model": model_spec(model), "file": path.name,
                 "dtype": "float16" if half else "float32", "sha256": sha256_file(path)})
    card.setdefault("created", utc_now())
    card.setdefault("outputs", {name: OUTPUT_DOCS[name] for name in model.outputs})
    card.pop("onnx", None)  # a new weights file invalidates an earlier export
    write_card(path, card)
    return card


def load_weights(weights: str | Path, device: str = "cpu"):
    """(model in eval mode, float32, on ``device``; card) from a .safetensors file whose card
    and SHA-256 check out. InputError for a missing card, a hash mismatch, or a file that does
    not fit the network its card describes."""
    from safetensors import SafetensorError
    from safetensors.torch import load_file


    weights = Path(weights)
    card = read_card(weights)
    if weights.suffix.lower() != ".safetensors":
        raise InputError(f"{weights}: PyTorch weights are .safetensors files (use the ONNX Runtime backend for .onnx)")
    verify_hash(weights, card)
    try:
        state = load_file(str(weights))
    except (SafetensorError, OSError, ValueError) as err:
        raise InputError(f"{weights}: not a readable safetensors file ({err})") from None
    try:
        model = model_from_spec(card["model"])
    except (KeyError, ValueError, TypeError) as err:
        raise InputError(f"{card_path(weights)}: the model card's network cannot be built ({err})") from None
    own = model.state_dict()
    missing = sorted(set(own) - set(state))
    extra = sorted(set(state) - set(own))
    shapes = [k for k in own if k in state and tuple(own[k].shape) != tuple(state[k].shape)]
    if missing or extra or shapes:
        detail = "; ".join(p for p in (f"missing {missing[:3]}" if missing else "", f"unexpected {extra[:3]}" if extra else "",
                                       f"shape differs for {shapes[:3]}" if shapes else "") if p)
        raise InputError(f"{weights}: does not fit the {card['model'].get('arch')}-{card['model'].get('encoder')} "
                         f"network of its model card ({detail})")
    model.load_state_dict({k: v.to(own[k].dtype) for k, v in state.items()}, strict=True)
    return model.to(device).eval(), card
