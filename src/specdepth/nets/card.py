"""The weights format: ``<name>.safetensors`` (+ optionally ``<name>.onnx``) and the model card
``<name>.json`` beside them (strict JSON). Shipped weights live in ``specdepth/nets/weights/``::

    {"format": "specdepth.nets.card/1", "name": "normals-unet-resnet18",
     "model": {"task", "arch", "encoder", "joint_decoder", "decoder_channels", "stride", "outputs",
               "heads": [extra heads], "in_channels": 3 | 5 (both absent: none, 3)},
     "input": {"color": "RGB uint8 / 255, then (x - mean) / std", "mean": [3], "std": [3],
               "normalization": "dataset" | "imagenet", "training_resolution": [W, H],
               "layout": "rgb" | "rgbd" (absent: rgb), "depth": "..." (rgbd)},
     "outputs": {"normals": "...", "boundary": "..."}, "settings": {the resolved TrainConfig},
     "training": {"data": {path, samples, generator_version, settings}, "val", "stage2", "epochs",
                  "epoch_selected", "seconds", "device"}, "metrics": {validation, selected epoch},
     "created": "<UTC time>", "versions": {"specdepth", "torch", "smp"}, "file": "<name>.safetensors",
     "init": {"file", "sha256"} (weights the run started from: train --init) | null,
     "dtype": "float16", "sha256": "<hex>", "onnx": {"file", "sha256", "opset", "precision": "fp32" | "fp16",
              "max_abs_diff_vs_torch", "input", "outputs"}}

Torch-free: :func:`specdepth.nets.models.save_weights` and ``load_weights`` write and read the
weights, refusing those whose SHA-256 differs from the card's (a file swapped or damaged).
"""

from __future__ import annotations

import hashlib
import time
from pathlib import Path

from specdepth.errors import InputError

CARD_FORMAT = "specdepth.nets.card/1"
WEIGHTS_DIR = Path(__file__).resolve().parent / "weights"
OUTPUT_DOCS = {
    "normals": "float32 (H, W, 3) unit vectors, OpenCV camera frame (x right, y down, z forward), towards the camera",
    "boundary": "float32 (H, W) probability of a depth boundary, 1 = boundary",
    "confidence": "float32 (H, W) kappa >= 0, the normal's angular concentration (Bae et al. 2021; larger = surer)",
    "reliability": "float32 (H, W) probability that the raw depth is missing or wrong (> 10 mm and > 2 %)",
    "transparent": "float32 (H, W) probability of a transparent object",
    # the material network (specdepth.nets.material): one value per image, in [0, 1]
    "metallic": "metallic in [0, 1]",
    "roughness": "roughness in [0, 1]",
    "r": "base colour red, linear RGB in [0, 1]",
    "g": "base colour green, linear RGB in [0, 1]",
    "b": "base colour blue, linear RGB in [0, 1]",
}


def card_layout(card: dict) -> str:
    """The input layout of the network of ``card``: "rgbd" (5 input channels: colour, raw depth,
    its validity) or "rgb" (3; also every card that records no layout, those of before)."""
    model = card.get("model") or {}
    layout = (card.get("input") or {}).get("layout")
    if layout is None:
        layout = "rgbd" if int(model.get("in_channels", 3)) == 5 else "rgb"
    return layout


def card_heads(card: dict) -> tuple[str, ...]:
    """The extra heads of the network of ``card`` (confidence, reliability, transparent); () for
    cards that record none."""
    return tuple((card.get("model") or {}).get("heads", ()))


def sha256_file(path: str | Path) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for block in iter(lambda: f.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


def card_path(weights: str | Path) -> Path:
    """``<name>.json`` beside ``<name>.safetensors`` / ``<name>.onnx``."""
    return Path(weights).with_suffix(".json")


def utc_now() -> str:
    return time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime())


def read_card(weights: str | Path) -> dict:
    """The model card beside ``weights``; InputError when it is missing or not a card."""
    from specdepth.io.jsonfile import read_json

    weights = Path(weights)
    if not weights.is_file():
        raise InputError(f"{weights}: {'not a file' if weights.exists() else 'file not found'}; pass a "
                         "<name>.safetensors or <name>.onnx weights file")
    path = card_path(weights)
    if not path.is_file():
        raise InputError(f"{weights}: no model card {path.name} beside it; weights are <name>.safetensors (or .onnx) "
                         "with <name>.json from specdepth train")
    card = read_json(path, "a specdepth model card")
    if not isinstance(card, dict) or card.get("format") != CARD_FORMAT or not isinstance(card.get("model"), dict):
        raise InputError(f"{path}: not a specdepth model card ({CARD_FORMAT})")
    return card


def write_card(weights: str | Path, card: dict) -> Path:
    """Write ``card`` as the model card beside ``weights`` (strict JSON, atomically); its path."""
    from specdepth.io.jsonfile import write_json

    path = card_path(weights)
    write_json(path, card)
    return path


def verify_hash(weights: str | Path, card: dict) -> str:
    """Check the SHA-256 of ``weights`` against the card entry for its kind (.safetensors: "sha256";
    .onnx: "onnx" -> "sha256"); return the digest. InputError on a mismatch."""
    weights = Path(weights)
    if weights.suffix.lower() == ".onnx":
        expected = (card.get("onnx") or {}).get("sha256")
        what = "onnx.sha256"
    else:
        expected = card.get("sha256")
        what = "sha256"
    if not expected:
        raise InputError(f"{card_path(weights)}: the model card records no {what} for {weights.name}; "
                         f"{'export it again with specdepth export-onnx' if what != 'sha256' else 'it is incomplete'}")
    actual = sha256_file(weights)
    if actual != expected:
        raise InputError(f"{weights}: SHA-256 {actual[:12]}... differs from {expected[:12]}... in its model card "
                         f"{card_path(weights).name}: the weights were changed or damaged; refusing to load them")
    return actual


#: The wrong-depth classifier trained on a network's heads lives beside it as <network>WRONG_DEPTH_SUFFIX
#: (:mod:`specdepth.nets.wrong_depth`); it has no card file (its card is in the ONNX metadata).
WRONG_DEPTH_SUFFIX = ".wrong-depth.onnx"


def shipped_weights() -> list[Path]:
    """The networks' .safetensors and .onnx files shipped in ``specdepth/nets/weights/`` (not the
    wrong-depth classifiers beside them: :func:`shipped_classifiers`)."""
    return sorted(p for p in WEIGHTS_DIR.glob("*") if p.suffix in (".safetensors", ".onnx")
                  and not p.name.endswith(WRONG_DEPTH_SUFFIX))


def shipped_classifiers() -> list[Path]:
    """The wrong-depth classifiers shipped in ``specdepth/nets/weights/``."""
    return sorted(WEIGHTS_DIR.glob("*" + WRONG_DEPTH_SUFFIX))
