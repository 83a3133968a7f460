"""The weights format: ``<name>.safetensors`` (+ optionally ``<name>.onnx``) and the model card
``<name>.json`` beside them. Shipped weights live in ``specdepth/nets/weights/``.

The card (strict JSON, ``"format": "specdepth.nets.card/1"``)::

    {"name": "normals-unet-resnet18",
     "model": {"task", "arch", "encoder", "joint_decoder", "decoder_channels", "stride", "outputs"},
     "input": {"color": "RGB uint8 / 255, then (x - mean) / std", "mean": [3], "std": [3],
               "normalization": "dataset" | "imagenet", "training_resolution": [W, H]},
     "outputs": {"normals": "...", "boundary": "..."},
     "training": {"data": {path, samples, generator_version, settings}, "val": {...},
                  "stage2": {...} | null, "epochs", "epoch_selected", "seconds", "device"},
     "settings": {the resolved TrainConfig},
     "metrics": {validation metrics of the selected epoch},
     "created": "2025-01-01T12:00:00Z", "versions": {"specdepth", "torch", "smp"},
     "file": "normals-unet-resnet18.safetensors", "dtype": "float16", "sha256": "<hex>",
     "onnx": {"file", "sha256", "opset", "max_abs_diff_vs_torch"}}   # after export_onnx

The loader refuses weights whose SHA-256 differs from the card's (a file swapped or damaged).
Only :func:`save_weights` and :func:`load_weights` import torch.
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
    # the material network (specdepth.nets.material): one value per image, in [0, 1]
    "metallic": "metallic in [0, 1]",
    "roughness": "roughness in [0, 1]",
    "r": "base colour red, linear RGB in [0, 1]",
    "g": "base colour green, linear RGB in [0, 1]",
    "b": "base colour blue, linear RGB in [0, 1]",
}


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
    from specdepth.jsonfile import read_json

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


def save_weights(model, path: str | Path, card: dict, half: bool = True) -> dict:
    """Write ``model``'s state as ``path`` (.safetensors; floating tensors as float16 when ``half``)
    and the card beside it with file, dtype and SHA-256 filled in. Returns the card written."""
    import torch
    from safetensors.torch import save_file

    from specdepth.io.atomic import atomic_write
    from specdepth.jsonfile import write_json
    from specdepth.nets.models import model_spec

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
    write_json(card_path(path), card)
    return card


def load_weights(weights: str | Path, device: str = "cpu"):
    """(model in eval mode, float32, on ``device``; card) from a .safetensors file whose card
    and SHA-256 check out. InputError for a missing card, a hash mismatch, or a file that does
    not fit the network its card describes."""
    from safetensors import SafetensorError
    from safetensors.torch import load_file

    from specdepth.nets.models import model_from_spec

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


def shipped_weights() -> list[Path]:
    """The .safetensors and .onnx files shipped in ``specdepth/nets/weights/``."""
    return sorted(p for p in WEIGHTS_DIR.glob("*") if p.suffix in (".safetensors", ".onnx"))
