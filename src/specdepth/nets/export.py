"""ONNX export of trained weights, checked against PyTorch: one exporter for every network.

Map networks (normals, boundaries, joint): the graph takes ``color``: float32 (N, 3, H, W),
normalised as the model card's ``input`` says (RGB-D networks: ``rgbd`` (N, 5, H, W), the colour
so, then raw depth and its validity), H and W multiples of the card's stride (dynamic N, H, W),
and returns the card's outputs in order, one named output per head: ``normals`` (N, 3, H, W)
unit vectors, ``boundary`` (N, 1, H, W) probability, ``confidence`` (N, 1, H, W) κ,
``reliability``, ``transparent`` (N, 1, H, W) probabilities (sigmoid applied). The material
network: ``image`` (N, C, S, S) -> ``material`` (N, O) in [0, 1] (dynamic N).

Exported with the TorchScript-based exporter (``dynamo=False``) at opset 18, which matched eager
PyTorch within 1.4e-4 here and runs faster under ONNX Runtime. ``half=True`` stores every float32
initializer (but scalars) as float16, each followed by a Cast back to float32: the graph computes
in float32 (ONNX Runtime's CPU provider has few float16 kernels; it folds the casts when the
session starts, so the speed is that of the float32 graph) and the file is half the size. Such
graphs are exported without constant folding, so their initializers are the weights as stored
(the .safetensors hold float16 already; BatchNorm is fused by ONNX Runtime at load, not into
rounded convolution weights), and are checked against PyTorch with the weights rounded to float16.

The card beside the .onnx gets ``"onnx": {"file", "sha256", "opset", "precision": "fp32" | "fp16",
"max_abs_diff_vs_torch", "input", "outputs"}``.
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
#: max |ONNX - PyTorch| allowed by the check: map networks (outputs unit vectors and
#: probabilities), the material network (values in [0, 1]).
TOLERANCE = {"maps": 1e-3, MATERIAL_TASK: 1e-4}
HALF_SUFFIX = "__fp16"


def export_onnx(weights: str | Path, out: str | Path, opset: int = 18, check_tolerance: float | None = None,
                half: bool = False) -> dict:
    """Write ``out`` (.onnx) from ``weights`` (.safetensors with its card, any task) and the card
    beside it.

    The export is run once under ONNX Runtime on a random input and compared with PyTorch
    (float32; with ``half``, the weights rounded to float16); a difference above
    ``check_tolerance`` (default :data:`TOLERANCE` of the task) raises RuntimeError and writes nothing.

    Args:
        half: store the weights as float16 (see the module docstring): half the file size.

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
    graph = _graph(model, card)
    if check_tolerance is None:
        check_tolerance = TOLERANCE[graph["kind"]]
    net, x = graph["net"], graph["x"]
    with atomic_write(out) as tmp, warnings.catch_warnings():
        warnings.simplefilter("ignore")
        torch.onnx.export(net, (x,), str(tmp), input_names=[graph["input"]], output_names=graph["outputs"],
                          dynamic_axes=graph["axes"], opset_version=opset, dynamo=False, do_constant_folding=not half)
        if half:
            store_half(tmp)
            _round_to_half(net)  # the reference: the weights as the graph holds them
        diff = _compare(net, tmp, x)
        if not diff <= check_tolerance:
            raise RuntimeError(f"ONNX export differs from PyTorch by {diff:.3g} (> {check_tolerance}); not written")
    entry = {"file": out.name, "sha256": sha256_file(out), "opset": opset, "precision": "fp16" if half else "fp32",
             "max_abs_diff_vs_torch": diff, "input": {"name": graph["input"], "shape": graph["shape"]},
             "outputs": graph["outputs"]}
    new_card = dict(card) | {"onnx": entry}
    target = card_path(out)
    if target != card_path(weights):
        new_card["source"] = {"file": Path(weights).name, "sha256": card.get("sha256")}
    write_json(target, new_card)
    return entry


def export_material_onnx(weights: str | Path, out: str | Path, opset: int = 18, check_tolerance: float | None = None,
                         half: bool = False) -> dict:
    """:func:`export_onnx` for a material network (InputError for any other)."""
    from specdepth.nets.card import read_card

    if read_card(weights)["model"].get("task") != MATERIAL_TASK:
        raise InputError(f"{weights}: not a material network")
    return export_onnx(weights, out, opset, check_tolerance, half)


def _graph(model: torch.nn.Module, card: dict) -> dict:
    """What the export of ``model`` needs: the module to trace, the check input ``x``, input and
    output names, dynamic axes, the input's shape in words and the tolerance ``kind``."""
    if card["model"].get("task") == MATERIAL_TASK:
        size = int(card["input"]["size"])
        x = torch.randn(2, model.in_channels, size, size, generator=torch.Generator().manual_seed(0))
        return {"kind": MATERIAL_TASK, "net": model.eval(), "x": x, "input": MATERIAL_INPUT_NAME, "outputs": ["material"],
                "axes": {MATERIAL_INPUT_NAME: {0: "batch"}, "material": {0: "batch"}},
                "shape": f"(N, {model.in_channels}, {size}, {size}) float32"}
    stride = model.stride
    h, w = (-(-CHECK_SIZE[0] // stride) * stride, -(-CHECK_SIZE[1] // stride) * stride)
    channels = int(getattr(model, "in_channels", 3))
    name = INPUT_NAME if channels == 3 else RGBD_INPUT_NAME
    net = InferenceNet(model).eval()
    names = list(net.outputs)
    spatial = {0: "batch", 2: "height", 3: "width"}
    return {"kind": "maps", "net": net, "x": torch.randn(1, channels, h, w, generator=torch.Generator().manual_seed(0)),
            "input": name, "outputs": names, "axes": {n: spatial for n in [name, *names]},
            "shape": f"(N, {channels}, H, W) float32, H and W multiples of the stride"}


def store_half(path: str | Path) -> int:
    """Rewrite the ONNX file ``path`` with its float32 initializers (those of more than one
    value: scalars such as an eps save nothing and may not survive float16) stored as float16,
    each followed by a Cast to float32 under its old name. Returns how many were converted."""
    import onnx
    from onnx import TensorProto, helper, numpy_helper

    model = onnx.load(str(path))
    graph = model.graph
    inputs = {i.name for i in graph.input}
    casts = []
    for init in graph.initializer:
        if init.data_type != TensorProto.FLOAT or init.name in inputs:
            continue
        value = numpy_helper.to_array(init)
        small = value.astype(np.float16)
        if value.size < 2 or not np.isfinite(small).all():
            continue
        name = init.name
        init.CopyFrom(numpy_helper.from_array(small, name + HALF_SUFFIX))
        casts.append(helper.make_node("Cast", [name + HALF_SUFFIX], [name], name=name + "_cast", to=TensorProto.FLOAT))
    nodes = list(graph.node)
    del graph.node[:]
    graph.node.extend(casts + nodes)  # the casts first: the graph stays topologically sorted
    onnx.checker.check_model(model)
    onnx.save(model, str(path))
    return len(casts)


def _round_to_half(net: torch.nn.Module) -> None:
    """Round ``net``'s floating parameters and buffers to float16 values, in place (kept float32)."""
    with torch.no_grad():
        for tensor in list(net.parameters()) + list(net.buffers()):
            if tensor.is_floating_point():
                tensor.copy_(tensor.to(torch.float16).to(tensor.dtype))


def _compare(net: torch.nn.Module, onnx_path: Path, x: torch.Tensor) -> float:
    """max |PyTorch - ONNX Runtime| over every output of ``net`` for the input ``x``."""
    import onnxruntime as ort

    net.eval()
    session = ort.InferenceSession(str(onnx_path), providers=["CPUExecutionProvider"])
    with torch.inference_mode():
        ref = net(x)
    ref = [t.numpy() for t in (ref if isinstance(ref, tuple) else (ref,))]
    got = session.run(None, {session.get_inputs()[0].name: x.numpy()})
    return float(max(np.abs(a - b).max() for a, b in zip(ref, got)))
