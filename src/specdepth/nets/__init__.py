"""specdepth.nets: the normal and boundary networks (thesis III.3) — models, losses, datasets,
training, inference and ONNX export.

The only sub-package that imports ``torch`` (extra ``[train]``), and only where it must:
:mod:`~specdepth.nets.predict` with the ONNX Runtime backend, :mod:`~specdepth.nets.padding`,
:mod:`~specdepth.nets.card`, :mod:`~specdepth.nets.samples`, :mod:`~specdepth.nets.config` and
:mod:`~specdepth.nets.evaluate` run without it, so the core install runs (and scores) shipped
``.onnx`` networks.

Modules, one job each:

- ``models``: :func:`build_model` — U-Net or DeepLabV3 (segmentation_models_pytorch) with a
  normal head (3 channels, L2-normalised), a boundary head (1 channel, logits) or both on one
  encoder.
- ``losses``: 1 - cos (or the angle) for normals; BCE with 10x weight on boundary pixels.
- ``samples``: sample folders of ``specdepth generate`` as numpy arrays, crop/resize;
  ``data``: the torch Dataset over them, with augmentation.
- ``train``: the training loop (:class:`~specdepth.nets.config.TrainConfig`, :func:`train`),
  checkpoints in ``checkpoint``, torchrun/DDP set-up in ``distributed``.
- ``predict``: :func:`load_predictor` (PyTorch or ONNX Runtime), ``export``: :func:`export_onnx`.
- ``card``: the weights format — ``<name>.safetensors`` + ``<name>.json`` model card with the
  file's SHA-256; shipped weights live in ``specdepth/nets/weights/``.
- ``evaluate``: metrics of a predictor over a dataset (and ClearGrasp's real frames).
- ``cpu``: whether the CPU runs bfloat16 natively (``--bf16`` is slower where it is emulated).
- ``material``: the material regression network (thesis IV.3: timm encoder, sigmoid head, 3 or
  6 input channels, 5 or 4 outputs), its loss, dataset and :class:`MaterialPredictor`;
  ``material_train``: its training loop and evaluation (same checkpoints, cards and logs).

Tensors are (B, C, H, W); images in numpy are (H, W, C) as everywhere in specdepth. Normals are
the project's convention (OpenCV camera frame, towards the camera); boundary probability 1 =
boundary.
"""

from __future__ import annotations

TASKS = ("normals", "boundaries", "joint")
ARCHS = ("unet", "deeplabv3")
# The encoders of the thesis (resnet101, inceptionv4, vgg16) and the fast candidates, as smp
# names them. Any other smp encoder name works too (smp.encoders.get_encoder_names()).
ENCODERS = ("resnet18", "resnet34", "resnet101", "mobilenet_v2", "efficientnet-b0", "vgg16", "inceptionv4")
JOINT_DECODERS = ("shared", "separate")

_LAZY = {
    "build_model": "specdepth.nets.models",
    "load_predictor": "specdepth.nets.predict",
    "export_onnx": "specdepth.nets.export",
    "TrainConfig": "specdepth.nets.config",
    "train": "specdepth.nets.train",
}


def __getattr__(name: str):
    if name in _LAZY:
        import importlib

        return getattr(importlib.import_module(_LAZY[name]), name)
    raise AttributeError(f"module 'specdepth.nets' has no attribute {name!r}")


def require_torch(what: str = "this") -> None:
    """Raise InputError naming the extra when torch / segmentation_models_pytorch are missing."""
    import importlib.util

    from specdepth.errors import InputError

    def absent(name: str) -> bool:
        try:
            return importlib.util.find_spec(name) is None
        except (ImportError, ValueError):
            return True

    missing = [m for m in ("torch", "segmentation_models_pytorch") if absent(m)]
    if missing:
        raise InputError(f"{what} needs PyTorch and segmentation-models-pytorch ({', '.join(missing)} not installed); "
                         "install the extra: pip install 'specdepth[train]'")
