"""The networks of thesis III.3: one factory, :func:`build_model`.

An encoder of segmentation_models_pytorch (built with ``encoder_weights=None``: no download, the
weights come from our training) feeds a U-Net or DeepLabV3 decoder and one head per output:

- ``normals``: 3 channels, L2-normalised over the channel axis (in float32, also under bf16
  autocast): unit vectors in the OpenCV camera frame, as the training data stores them.
- ``boundary``: 1 channel of logits; apply a sigmoid for the probability (the inference
  wrappers of :mod:`specdepth.nets.predict` and :mod:`specdepth.nets.export` do).

``task="joint"`` shares one encoder between both heads (one forward pass); ``joint_decoder``
chooses one shared decoder with two heads (cheapest) or a decoder per head.
:class:`SpecNet.forward` returns ``{"normals": (B, 3, H, W), "boundary": (B, 1, H, W)}`` (the
task's keys only). Inputs must be (B, 3, H, W) with H and W multiples of :attr:`SpecNet.stride`
(32 for U-Net, 8 for DeepLabV3); :func:`specdepth.nets.padding.pad_to_multiple` pads.
"""

from __future__ import annotations

from collections.abc import Sequence

import torch
import torch.nn.functional as F
from torch import nn

from specdepth.nets import ARCHS, ENCODERS, JOINT_DECODERS, TASKS
OUTPUTS = {"normals": ("normals",), "boundaries": ("boundary",), "joint": ("normals", "boundary")}
CHANNELS = {"normals": 3, "boundary": 1}
DEFAULT_UNET_DECODER = (256, 128, 64, 32, 16)


def padded_size(height: int, width: int, stride: int) -> tuple[int, int]:
    """(H', W'): the smallest multiples of ``stride`` that are >= (height, width)."""
    return -(-height // stride) * stride, -(-width // stride) * stride


class SpecNet(nn.Module):
    """Encoder + decoder(s) + heads; see the module docstring. Build it with :func:`build_model`."""

    def __init__(self, task: str, arch: str, encoder: str, joint_decoder: str = "shared",
                 decoder_channels: Sequence[int] | int | None = None, in_channels: int = 3) -> None:
        super().__init__()
        import segmentation_models_pytorch as smp
        from segmentation_models_pytorch.base import SegmentationHead
        from segmentation_models_pytorch.base import initialization as init

        self.task, self.arch, self.encoder_name, self.joint_decoder = task, arch, encoder, joint_decoder
        self.outputs = OUTPUTS[task]
        routes = {name: ("shared" if task == "joint" and joint_decoder == "shared" else name) for name in self.outputs}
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
            out[name] = y
        return out


def build_model(task: str, arch: str = "unet", encoder: str = "resnet18", joint_decoder: str = "shared",
                decoder_channels: Sequence[int] | int | None = None, seed: int | None = None) -> SpecNet:
    """The network for ``task`` ("normals" | "boundaries" | "joint").

    Args:
        arch: "unet" (stride 32) or "deeplabv3" (output stride 8; needs batch >= 2 in training,
            its ASPP pooling runs BatchNorm on 1x1 maps).
        encoder: an smp encoder name, e.g. one of :data:`ENCODERS`. Weights are random
            (``encoder_weights=None``); load trained ones with :func:`specdepth.nets.card.load_weights`.
        joint_decoder: for "joint": "shared" (one decoder, two heads) or "separate".
        decoder_channels: U-Net: the five decoder widths (default (256, 128, 64, 32, 16));
            DeepLabV3: the ASPP width (default 256). Small values make tiny test models.
        seed: seed torch's generator before building, for reproducible initial weights.

    Raises:
        ValueError: an unknown task, arch, joint_decoder or encoder name.
    """
    import segmentation_models_pytorch as smp

    if task not in TASKS:
        raise ValueError(f"task must be one of {', '.join(TASKS)}, got {task!r}")
    if arch not in ARCHS:
        raise ValueError(f"arch must be one of {', '.join(ARCHS)}, got {arch!r}")
    if joint_decoder not in JOINT_DECODERS:
        raise ValueError(f"joint_decoder must be one of {', '.join(JOINT_DECODERS)}, got {joint_decoder!r}")
    if encoder not in smp.encoders.get_encoder_names() and not encoder.startswith("tu-"):
        raise ValueError(f"unknown encoder {encoder!r}; candidates: {', '.join(ENCODERS)} "
                         "(or any name in segmentation_models_pytorch.encoders.get_encoder_names(), or tu-<timm model>)")
    if seed is not None:
        torch.manual_seed(seed)
    return SpecNet(task, arch, encoder, joint_decoder, decoder_channels)


def model_spec(model: SpecNet) -> dict:
    """What :func:`build_model` needs to rebuild ``model`` (stored in checkpoints and model cards).
    Other networks (the material network, :mod:`specdepth.nets.material`) describe themselves
    with their own ``spec()``."""
    if not isinstance(model, SpecNet) and hasattr(model, "spec"):
        return model.spec()
    channels = model.decoder_channels
    return {"task": model.task, "arch": model.arch, "encoder": model.encoder_name, "joint_decoder": model.joint_decoder,
            "decoder_channels": list(channels) if isinstance(channels, tuple) else channels, "stride": model.stride,
            "outputs": list(model.outputs)}


def model_from_spec(spec: dict) -> SpecNet:
    """Inverse of :func:`model_spec` (random weights)."""
    if spec.get("task") == "material":
        from specdepth.nets.material import material_from_spec

        return material_from_spec(spec)
    channels = spec.get("decoder_channels")
    return build_model(spec["task"], spec["arch"], spec["encoder"], spec.get("joint_decoder", "shared"),
                       tuple(channels) if isinstance(channels, list) else channels)


class InferenceNet(nn.Module):
    """``model`` for inference and export: returns a tuple in the order of ``model.outputs``,
    normals (B, 3, H, W) unit and boundary probability (B, 1, H, W) = sigmoid(logits)."""

    def __init__(self, model: SpecNet) -> None:
        super().__init__()
        self.model = model
        self.outputs = model.outputs

    def forward(self, x: torch.Tensor) -> tuple[torch.Tensor, ...]:
        out = self.model(x)
        return tuple(torch.sigmoid(out[name].float()) if name == "boundary" else out[name] for name in self.outputs)
