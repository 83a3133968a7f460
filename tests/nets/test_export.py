"""ONNX export in float32 and float16 (``half``): half the file, the same outputs within a measured
bound, both loaded by ONNX Runtime; for a map network and the material network."""

import json

import numpy as np
import pytest

torch = pytest.importorskip("torch")
ort = pytest.importorskip("onnxruntime")
pytest.importorskip("onnx")

from .conftest import TINY_DECODER, TINY_ENCODER  # noqa: E402

# max |ONNX fp16 - PyTorch with the float32 weights| measured on these random networks: 0.0148
# (joint: a random network's normals are short before they are normalised, so rounding turns
# them more than a trained one's) and 2.3e-5 (material); the bounds leave 3-10x. Trained weights
# are stored float16 already: their fp16 graph matches PyTorch as the fp32 one does (3.6e-6 for
# the shipped joint network).
FP32_BOUND = {"joint": 0.05, "material": 2e-4}


def _tiny(task: str, folder):
    """A randomly initialised network saved as float32 .safetensors with a minimal card."""
    from specdepth.nets.models import save_weights

    if task == "material":
        from specdepth.nets.material import build_material_model

        model = build_material_model("resnet10t", 6, 5, seed=0)
        card = {"input": {"size": 64, "mean": [0.0] * 6, "std": [1.0] * 6}}
    else:
        from specdepth.nets.models import build_model

        model = build_model(task, encoder=TINY_ENCODER, decoder_channels=TINY_DECODER, seed=0)
        card = {"input": {"mean": [0.0] * 3, "std": [1.0] * 3}}
    path = folder / f"{task}.safetensors"
    save_weights(model, path, card, half=False)
    return model.eval(), path


@pytest.mark.parametrize("task", ["joint", "material"])
def test_fp16_export_is_half_the_size_and_close(task, tmp_path, one_torch_thread):
    from specdepth.nets.export import _graph, export_onnx
    from specdepth.nets.models import load_weights

    model, weights = _tiny(task, tmp_path)
    entries = {}
    for half in (False, True):
        out = tmp_path / f"{task}-{'fp16' if half else 'fp32'}.onnx"
        entries[half] = export_onnx(weights, out, half=half)
        card = json.loads(out.with_suffix(".json").read_text())
        assert card["onnx"]["precision"] == ("fp16" if half else "fp32") and card["onnx"]["file"] == out.name
        assert entries[half]["max_abs_diff_vs_torch"] < 1e-3  # vs PyTorch with the weights as the graph holds them
    fp32, fp16 = tmp_path / f"{task}-fp32.onnx", tmp_path / f"{task}-fp16.onnx"
    assert fp16.stat().st_size / fp32.stat().st_size < 0.6
    # against the float32 weights: within the measured bound
    ref_model, card = load_weights(weights)
    graph = _graph(ref_model, card)
    x = graph["x"]
    with torch.inference_mode():
        ref = graph["net"](x)
    ref = [t.numpy() for t in (ref if isinstance(ref, tuple) else (ref,))]
    for path, bound in ((fp32, 1e-4 if task == "material" else 1e-3), (fp16, FP32_BOUND[task])):
        session = ort.InferenceSession(str(path), providers=["CPUExecutionProvider"])
        got = session.run(None, {session.get_inputs()[0].name: x.numpy()})
        diff = max(float(np.abs(a - b).max()) for a, b in zip(ref, got))
        assert diff < bound, (path.name, diff)


def test_fp16_graph_holds_half_initializers_and_casts(tmp_path, one_torch_thread):
    import onnx
    from onnx import TensorProto

    from specdepth.nets.export import export_onnx

    _, weights = _tiny("joint", tmp_path)
    out = tmp_path / "j.onnx"
    export_onnx(weights, out, half=True)
    graph = onnx.load(str(out)).graph
    big = [i for i in graph.initializer if np.prod(i.dims) > 1]
    assert big and all(i.data_type == TensorProto.FLOAT16 for i in big if i.data_type != TensorProto.INT64)
    casts = {n.output[0] for n in graph.node if n.op_type == "Cast"}
    assert {i.name.removesuffix("__fp16") for i in big if i.data_type == TensorProto.FLOAT16} <= casts


def test_export_onnx_command_fp16(tmp_path, one_torch_thread):
    from specdepth.cli.main import main

    _, weights = _tiny("joint", tmp_path)
    out = tmp_path / "cli.onnx"
    assert main(["export-onnx", "--weights", str(weights), "--fp16", "-o", str(out)]) == 0
    assert json.loads(out.with_suffix(".json").read_text())["onnx"]["precision"] == "fp16"
