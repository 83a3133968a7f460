"""ONNX export of trained weights, checked against PyTorch.

The graph takes ``color``: float32 (N, 3, H, W), normalised as the model card's ``input`` says
(RGB-D networks: ``rgbd`` (N, 5, H, W), the colour so, then raw depth and its validity), H and W
multiples of the card's stride (dynamic N, H, W), and returns the card's outputs in order, one
named output per head: ``normals`` (N, 3, H, W) unit vectors, ``boundary`` (N, 1, H, W)
probability, ``confidence`` (N, 1, H, W) κ, ``reliability``, ``transparent`` (N, 1, H, W)
probabilities (sigmoid applied). Exported with the TorchScript-based exporter (``dynamo=False``) at opset 18,
which matched eager PyTorch within 1.4e-4 here and runs faster under ONNX Runtime.
The card beside the .onnx gets ``"onnx": {"file", "sha256", "opset", "max_abs_diff_vs_torch"}``.
The material network's graph (:func:`export_material_onnx`) takes ``image`` (N, C, S, S).
"""

from __future__ import annotations

import warnings
from pathlib import Path

import numpy as np
import torch

from specdepth.errors import InputError
from specdepth.nets.card import card_path, sha256_file
from specdepth.nets.material import TASK as MATERIAL_TASK
from specdepth.nets.models import InferenceNet, load_weights

INPUT_NAME = "color"
RGBD_INPUT_NAME = "rgbd"
MATERIAL_INPUT_NAME = "image"
CHECK_SIZE = (96, 128)  # (H, W) of the random check input, times the stride multiple


def export_onnx(weights: str | Path, out: str | Path, opset: int = 18, check_tolerance: float = 1e-3) -> dict:
    """Write ``out`` (.onnx) from ``weights`` (.safetensors with its card) and the card beside it.

    The export is run once under ONNX Runtime on a random input and compared with PyTorch
    (float32); a difference above ``check_tolerance`` raises RuntimeError and writes nothing.

    Returns:
        the card's "onnx" entry.
    """
    from specdepth.io.atomic import atomic_write
    from specdepth.io.jsonfile import write_json

    out = Path(out)
    if out.suffix.lower() != ".onnx":
        raise InputError(f"{out}: the ONNX file name must end in .onnx")
    if not out.parent.is_dir():
        raise InputError(f"{out.parent}: folder not found for the ONNX file")
    model, card = load_weights(weights, "cpu")
    net = InferenceNet(model).eval()
    stride = model.stride
    h, w = (-(-CHECK_SIZE[0] // stride) * stride, -(-CHECK_SIZE[1] // stride) * stride)
    channels = int(getattr(model, "in_channels", 3))
    input_name = INPUT_NAME if channels == 3 else RGBD_INPUT_NAME
    x = torch.randn(1, channels, h, w, generator=torch.Generator().manual_seed(0))
    names = list(net.outputs)
    axes = {input_name: {0: "batch", 2: "height", 3: "width"}} | {n: {0: "batch", 2: "height", 3: "width"} for n in names}
    with atomic_write(out) as tmp, warnings.catch_warnings():
        warnings.simplefilter("ignore")
        torch.onnx.export(net, (x,), str(tmp), input_names=[input_name], output_names=names, dynamic_axes=axes,
                          opset_version=opset, dynamo=False, do_constant_folding=True)
        diff = _compare(net, tmp, x)
        if not diff <= check_tolerance:
            raise RuntimeError(f"ONNX export differs from PyTorch by {diff:.3g} (> {check_tolerance}); not written")
    entry = {"file": out.name, "sha256": sha256_file(out), "opset": opset, "max_abs_diff_vs_torch": diff,
             "input": {"name": input_name, "shape": f"(N, {channels}, H, W) float32, H and W multiples of the stride"},
             "outputs": names}
    new_card = dict(card) | {"onnx": entry}
    target = card_path(out)
    if target != card_path(weights):
        new_card["source"] = {"file": Path(weights).name, "sha256": card.get("sha256")}
    write_json(target, new_card)
    return entry


def _compare(net: torch.nn.Module, onnx_path: Path, x: torch.Tensor) -> float:
    import onnxruntime as ort

    net.eval()
    session = ort.InferenceSession(str(onnx_path), providers=["CPUExecutionProvider"])
    with torch.inference_mode():
        ref = [t.numpy() for t in net(x)]
    got = session.run(None, {session.get_inputs()[0].name: x.numpy()})
    return float(max(np.abs(a - b).max() for a, b in zip(ref, got)))


def export_material_onnx(weights: str | Path, out: str | Path, opset: int = 18, check_tolerance: float = 1e-4) -> dict:
    """Write ``out`` (.onnx: input ``image`` float32 (N, C, S, S) normalised as the card says, output
    ``material`` (N, O) in [0, 1]) from ``weights`` and the model card beside it, with an ``onnx``
    entry (file, sha256, opset, max_abs_diff_vs_torch). Checked under ONNX Runtime against PyTorch
    on a random input; RuntimeError (nothing written) above ``check_tolerance``."""
    import onnxruntime as ort

    from specdepth.io.atomic import atomic_write
    from specdepth.io.jsonfile import write_json

    out = Path(out)
    if out.suffix.lower() != ".onnx":
        raise InputError(f"{out}: the ONNX file name must end in .onnx")
    model, card = load_weights(weights)
    if card["model"].get("task") != MATERIAL_TASK:
        raise InputError(f"{weights}: not a material network")
    size = int(card["input"]["size"])
    x = torch.randn(2, model.in_channels, size, size, generator=torch.Generator().manual_seed(0))
    with atomic_write(out) as tmp, warnings.catch_warnings():
        warnings.simplefilter("ignore")
        torch.onnx.export(model, (x,), str(tmp), input_names=[MATERIAL_INPUT_NAME], output_names=["material"],
                          dynamic_axes={MATERIAL_INPUT_NAME: {0: "batch"}, "material": {0: "batch"}}, opset_version=opset,
                          dynamo=False, do_constant_folding=True)
        with torch.inference_mode():
            ref = model(x).numpy()
        got = ort.InferenceSession(str(tmp), providers=["CPUExecutionProvider"]).run(None, {MATERIAL_INPUT_NAME: x.numpy()})[0]
        diff = float(np.abs(ref - got).max())
        if not diff <= check_tolerance:
            raise RuntimeError(f"ONNX export differs from PyTorch by {diff:.3g} (> {check_tolerance}); not written")
    entry = {"file": out.name, "sha256": sha256_file(out), "opset": opset, "max_abs_diff_vs_torch": diff,
             "input": {"name": MATERIAL_INPUT_NAME, "shape": f"(N, {model.in_channels}, {size}, {size}) float32"},
             "outputs": ["material"]}
    new_card = dict(card) | {"onnx": entry}
    if card_path(out) != card_path(weights):
        new_card["source"] = {"file": Path(weights).name, "sha256": card.get("sha256")}
    write_json(card_path(out), new_card)
    return entry
