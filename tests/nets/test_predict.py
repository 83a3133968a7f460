import json
import shutil
from pathlib import Path

import numpy as np
import pytest

torch = pytest.importorskip("torch")
pytest.importorskip("onnxruntime")

from specdepth.errors import InputError  # noqa: E402
from specdepth.nets.card import sha256_file  # noqa: E402
from specdepth.nets.models import load_weights  # noqa: E402
from specdepth.nets.padding import pad_to_multiple, unpad  # noqa: E402
from specdepth.nets.predict import CombinedPredictor, load_predictor  # noqa: E402


@pytest.fixture(scope="module")
def weights(trained_run, tmp_path_factory) -> Path:
    """A copy of the trained run's weights (tests below tamper with copies of their own)."""
    src = Path(trained_run["weights"])
    dst = tmp_path_factory.mktemp("weights") / src.name
    shutil.copy(src, dst)
    shutil.copy(src.with_suffix(".json"), dst.with_suffix(".json"))
    return dst


@pytest.fixture(scope="module")
def onnx_weights(weights) -> Path:
    from specdepth.nets.export import export_onnx

    out = weights.with_suffix(".onnx")
    entry = export_onnx(weights, out)
    assert entry["max_abs_diff_vs_torch"] < 1e-3 and entry["sha256"] == sha256_file(out)
    return out


def _image(h, w, seed=0):
    return np.random.default_rng(seed).integers(0, 256, (h, w, 3), dtype=np.uint8)


def test_predict_any_size_is_pad_run_unpad(weights):
    predictor = load_predictor(weights)
    assert predictor.backend == "torch" and predictor.outputs == ("normals", "boundary")
    color = _image(37, 53)
    normals, boundary = predictor.predict(color)
    assert normals.shape == (37, 53, 3) and normals.dtype == np.float32
    assert boundary.shape == (37, 53) and boundary.dtype == np.float32
    assert np.allclose(np.linalg.norm(normals, axis=2), 1.0, atol=1e-5)
    assert 0.0 <= boundary.min() and boundary.max() <= 1.0
    # by hand: normalise, reflect-pad to 64x64, run, cut back
    model, card = load_weights(weights)
    x = (color / 255.0 - np.array(card["input"]["mean"])) / np.array(card["input"]["std"])
    padded, pads = pad_to_multiple(x.astype(np.float32), 32)
    assert padded.shape[:2] == (64, 64)
    with torch.no_grad():
        out = model(torch.from_numpy(padded.transpose(2, 0, 1).copy())[None])
    ref_n = unpad(out["normals"][0].numpy(), pads, channels_first=True).transpose(1, 2, 0)
    ref_b = unpad(torch.sigmoid(out["boundary"])[0, 0].numpy(), pads, channels_first=True)
    assert np.abs(normals - ref_n).max() < 1e-5 and np.abs(boundary - ref_b).max() < 1e-6
    with pytest.raises(ValueError, match="uint8"):
        predictor.predict(color.astype(np.float32))


def test_onnx_matches_pytorch(weights, onnx_weights):
    torch_p = load_predictor(weights)
    onnx_p = load_predictor(onnx_weights)
    assert onnx_p.backend == "onnx"
    for h, w in ((37, 53), (64, 96)):
        color = _image(h, w, seed=h)
        a, b = torch_p.predict(color), onnx_p.predict(color)
        assert np.abs(a.normals - b.normals).max() < 1e-3
        assert np.abs(a.boundary - b.boundary).max() < 1e-3
    card = json.loads(onnx_weights.with_suffix(".json").read_text())
    assert card["onnx"]["opset"] == 18 and card["onnx"]["file"] == onnx_weights.name


def test_bf16_predictor_is_close(weights):
    color = _image(64, 64)
    a = load_predictor(weights).predict(color)
    b = load_predictor(weights, bf16=True).predict(color)
    angle = np.degrees(np.arccos(np.clip(np.sum(a.normals * b.normals, axis=2), -1, 1)))
    assert np.median(angle) < 5.0 and np.abs(a.boundary - b.boundary).max() < 0.1


def test_tampered_or_wrong_weights_are_refused(weights, onnx_weights, tmp_path):
    bad = tmp_path / weights.name
    shutil.copy(weights, bad)
    shutil.copy(weights.with_suffix(".json"), bad.with_suffix(".json"))
    data = bytearray(bad.read_bytes())
    data[-1] ^= 0xFF
    bad.write_bytes(bytes(data))
    with pytest.raises(InputError, match="SHA-256 .* differs"):
        load_predictor(bad)
    bad_onnx = tmp_path / onnx_weights.name
    shutil.copy(onnx_weights, bad_onnx)
    bad_onnx.write_bytes(bad_onnx.read_bytes() + b"\0")
    with pytest.raises(InputError, match="SHA-256 .* differs"):
        load_predictor(bad_onnx)
    lonely = tmp_path / "lonely.safetensors"
    shutil.copy(weights, lonely)
    with pytest.raises(InputError, match="no model card lonely.json"):
        load_predictor(lonely)
    with pytest.raises(InputError, match="file not found"):
        load_predictor(tmp_path / "missing.safetensors")
    junk = tmp_path / "junk.safetensors"  # a card that checks out, for a file that is no safetensors
    junk.write_bytes(b"not weights")
    card = json.loads(weights.with_suffix(".json").read_text()) | {"sha256": sha256_file(junk)}
    junk.with_suffix(".json").write_text(json.dumps(card))
    with pytest.raises(InputError, match="not a readable safetensors file"):
        load_predictor(junk)


def test_combined_predictor(weights):
    p = load_predictor(weights)
    both = CombinedPredictor(p, None)
    n, b = both.predict(_image(32, 32))
    assert n.shape == (32, 32, 3) and b is None and both.outputs == ("normals",)
