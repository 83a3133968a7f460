"""ONNX export of trained weights, checked against PyTorch: one exporter for every task (the
graph's names and check input come from the task, :meth:`specdepth.nets.task.Task.onnx_graph`).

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
from specdepth.nets.card import card_path, sha256_file, write_card
from specdepth.nets.models import load_weights
from specdepth.nets.tasks import get_task

HALF_SUFFIX = "__fp16"


def export_onnx(weights: str | Path, out: str | Path, opset: int = 18, check_tolerance: float | None = None,
                half: bool = False) -> dict:
    """Write ``out`` (.onnx) from ``weights`` (.safetensors with its card, any task) and the card
    beside it.

    The export is run once under ONNX Runtime on a random input and compared with PyTorch
    (float32; with ``half``, the weights rounded to float16); a difference above
    ``check_tolerance`` (default: the task's, 1e-3 for the map networks, 1e-4 for material) raises RuntimeError and writes nothing.

    Args:
        half: store the weights as float16 (see the module docstring): half the file size.

    Returns:
        the card's "onnx" entry.
    """
    from specdepth.io.atomic import atomic_write

    out = Path(out)
    if out.suffix.lower() != ".onnx":
        raise InputError(f"{out}: the ONNX file name must end in .onnx")
    if not out.parent.is_dir():
        raise InputError(f"{out.parent}: folder not found for the ONNX file")
    model, card = load_weights(weights, "cpu")
    graph = _graph(model, card)
    if check_tolerance is None:
        check_tolerance = graph["tolerance"]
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
    if card_path(out) != card_path(weights):
        new_card["source"] = {"file": Path(weights).name, "sha256": card.get("sha256")}
    write_card(out, new_card)
    return entry


def _graph(model: torch.nn.Module, card: dict) -> dict:
    """What the export of ``model`` needs, from its task (:meth:`specdepth.nets.task.Task.onnx_graph`)."""
    return get_task(card["model"]["task"]).onnx_graph(model, card)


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
