"""Training and storage of the wrong-depth classifier (:mod:`specdepth.depth.wrong_depth`).

A sample is one raw-depth pixel of a generator scene: its features (the shipped network's maps
on the scene's colour and raw depth, and the raw depth's own cues) and whether the raw depth is
wrong (> :data:`specdepth.truth.WRONG_DEPTH_M` from the truth). Each scene gives
``pixels_per_scene`` pixels, half drawn from all its pixels with raw depth and half from its
objects' (the objects are where the camera fails). The perceptron is trained by binary
cross-entropy with Adam; the epoch kept is the one with the lowest validation loss. The weights
are an ONNX graph beside the network they were trained on (``<network>.wrong-depth.onnx``: the
features come from that network's heads), its card in the metadata. ``specdepth
train-classifier`` runs :func:`train`.
"""

from __future__ import annotations

import json
import math
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np

from specdepth.depth.wrong_depth import FEATURES, HEADS, pixel_features
from specdepth.errors import InputError
from specdepth.metrics.reliability import roc_auc
from specdepth.nets.card import WRONG_DEPTH_SUFFIX
from specdepth.nets.runs import seed_for
from specdepth.truth import WRONG_DEPTH_M


def model_path(network_weights: str | Path) -> Path:
    """Where the classifier trained on ``network_weights``' heads lives: beside it."""
    p = Path(network_weights)
    return p.with_name(p.name.split(".")[0] + WRONG_DEPTH_SUFFIX)


class WrongDepthClassifier:
    """The trained perceptron, run by ONNX Runtime (core install): p(raw depth wrong) per pixel.
    ``card``: how it was trained (the ONNX metadata "card")."""

    def __init__(self, path: str | Path, threads: int | None = None) -> None:
        import onnxruntime as ort

        self.path = Path(path)
        options = ort.SessionOptions()
        if threads:
            options.intra_op_num_threads = threads
        try:
            self.session = ort.InferenceSession(str(self.path), options, providers=["CPUExecutionProvider"])
        except Exception as err:  # ORT raises its own exception types for unreadable graphs
            raise InputError(f"{self.path}: not a wrong-depth classifier ({err}); retrain it "
                             "(specdepth train-classifier)") from None
        meta = self.session.get_modelmeta().custom_metadata_map
        self.card = json.loads(meta.get("card", "{}"))
        if self.card.get("features") != list(FEATURES):
            raise InputError(f"{self.path}: trained on the features {self.card.get('features')}, this version "
                             f"computes {list(FEATURES)}: retrain it (specdepth train-classifier)")

    def predict(self, features: np.ndarray, mask: np.ndarray | None = None) -> np.ndarray:
        """float32 (H, W) probability that the raw depth is wrong, from (F, H, W) features; only
        where ``mask`` (bool (H, W)) is True, 0 elsewhere."""
        _, h, w = features.shape
        mask = np.ones((h, w), bool) if mask is None else mask
        out = np.zeros((h, w), np.float32)
        if mask.any():
            x = np.ascontiguousarray(features[:, mask].T, dtype=np.float32)
            out[mask] = self.session.run(None, {"features": x})[0][:, 0]
        return out


def export_onnx(layers: list[tuple[np.ndarray, np.ndarray]], mean: np.ndarray, std: np.ndarray, card: dict,
                path: str | Path) -> None:
    """The perceptron as an ONNX graph (Gemm, Relu, ..., Sigmoid; the feature normalisation folded
    into the first layer), ``card`` in its metadata; written to a temporary name, then renamed."""
    import onnx
    from onnx import TensorProto, helper, numpy_helper

    from specdepth.io.atomic import atomic_write

    w0, b0 = layers[0]
    layers = [(w0 / std[None, :], b0 - (w0 / std[None, :]) @ mean)] + list(layers[1:])
    nodes, inits, x = [], [], "features"
    for i, (w, b) in enumerate(layers):
        inits += [numpy_helper.from_array(np.asarray(w, np.float32), f"w{i}"),
                  numpy_helper.from_array(np.asarray(b, np.float32), f"b{i}")]
        nodes.append(helper.make_node("Gemm", [x, f"w{i}", f"b{i}"], [f"z{i}"], transB=1))
        x = f"z{i}"
        if i < len(layers) - 1:
            nodes.append(helper.make_node("Relu", [x], [f"a{i}"]))
            x = f"a{i}"
    nodes.append(helper.make_node("Sigmoid", [x], ["p_wrong"]))
    graph = helper.make_graph(nodes, "wrong_depth", [helper.make_tensor_value_info("features", TensorProto.FLOAT,
                                                                                   ["pixels", len(FEATURES)])],
                              [helper.make_tensor_value_info("p_wrong", TensorProto.FLOAT, ["pixels", 1])], inits)
    model = helper.make_model(graph, opset_imports=[helper.make_opsetid("", 17)], producer_name="specdepth")
    model.ir_version = 8
    helper.set_model_props(model, {"card": json.dumps({**card, "features": list(FEATURES)})})
    onnx.checker.check_model(model)
    with atomic_write(Path(path)) as tmp:
        onnx.save(model, str(tmp))


@dataclass
class WrongDepthTrainConfig:
    data: str
    val: str
    output: str
    network: str
    pixels_per_scene: int = 6000
    hidden: int = 32
    epochs: int = 12
    batch: int = 4096
    lr: float = 3e-3
    seed: int = 0
    threads: int | None = None


def scene_samples(folder: Path, predictor, pixels: int, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
    """(features float32 (N, F), wrong bool (N,)) of one generator sample folder."""
    from specdepth.io.intrinsics import intrinsics_from_dict
    from specdepth.scene.sample import read_sample

    s = read_sample(folder, ("color", "raw_depth", "depth", "mask", "camera"))
    camera = s["camera"]
    intrinsics = intrinsics_from_dict(camera.get("intrinsics", camera), source=str(folder))
    raw, truth = s["raw_depth"], s["depth"]
    out = predictor.predict_all(s["color"], raw)
    normals, boundaries = out.pop("normals"), out.pop("boundary")
    features = pixel_features(raw, s["color"], normals, boundaries, out, intrinsics).reshape(len(FEATURES), -1)
    valid = ((raw > 0) & (truth > 0)).ravel()
    objects = valid & (s["mask"] > 0).ravel()
    chosen = []
    for pool in (np.flatnonzero(valid), np.flatnonzero(objects)):
        if pool.size:
            chosen.append(rng.choice(pool, min(pixels // 2, pool.size), replace=False))
    take = np.concatenate(chosen) if chosen else np.zeros(0, np.int64)
    wrong = (np.abs(raw - truth) > WRONG_DEPTH_M).ravel()
    return features[:, take].T.copy(), wrong[take]


def dataset_samples(root: str | Path, predictor, pixels: int, seed: int, progress=None) -> tuple[np.ndarray, np.ndarray]:
    from specdepth.scene.dataset import sample_folders

    folders = sample_folders(Path(root), None, made_by="specdepth generate --sensor")
    xs, ys = [], []
    for i, folder in enumerate(folders):
        x, y = scene_samples(folder, predictor, pixels, np.random.default_rng(seed_for(seed, i)))
        xs.append(x), ys.append(y)
        if progress:
            progress()
    return np.concatenate(xs), np.concatenate(ys)


def train(config: WrongDepthTrainConfig, progress=None) -> dict:
    """Build the samples, train, keep the best validation epoch, save; returns the card."""
    import torch

    from specdepth.nets.predict import load_predictor

    predictor = load_predictor(Path(config.network), threads=config.threads)
    missing = sorted(set(HEADS) - set(predictor.outputs))
    if missing:
        raise InputError(f"{config.network}: the network has no {', '.join(missing)} head(s): the classifier reads them")
    x_train, y_train = dataset_samples(config.data, predictor, config.pixels_per_scene, config.seed, progress)
    x_val, y_val = dataset_samples(config.val, predictor, config.pixels_per_scene, config.seed + 1, progress)
    mean, std = x_train.mean(0), x_train.std(0) + 1e-6
    torch.manual_seed(seed_for(config.seed, 0))
    h = config.hidden
    net = torch.nn.Sequential(torch.nn.Linear(len(FEATURES), h), torch.nn.ReLU(), torch.nn.Linear(h, h),
                              torch.nn.ReLU(), torch.nn.Linear(h, 1))
    opt = torch.optim.Adam(net.parameters(), config.lr)
    loss_fn = torch.nn.BCEWithLogitsLoss()
    xt = torch.tensor((x_train - mean) / std, dtype=torch.float32)
    yt = torch.tensor(y_train, dtype=torch.float32)
    xv = torch.tensor((x_val - mean) / std, dtype=torch.float32)
    yv = torch.tensor(y_val, dtype=torch.float32)
    generator = torch.Generator().manual_seed(seed_for(config.seed, 1))
    best, history = (math.inf, None, -1), []
    for epoch in range(config.epochs):
        net.train()
        for idx in torch.randperm(len(xt), generator=generator).split(config.batch):
            opt.zero_grad()
            loss_fn(net(xt[idx])[:, 0], yt[idx]).backward()
            opt.step()
        net.eval()
        with torch.no_grad():
            val_loss = float(loss_fn(net(xv)[:, 0], yv))
        history.append(round(val_loss, 5))
        if val_loss < best[0]:
            best = (val_loss, [(m.weight.detach().numpy().copy(), m.bias.detach().numpy().copy())
                               for m in net if isinstance(m, torch.nn.Linear)], epoch)
    card = {"network": Path(config.network).name, "training": asdict(config), "val_bce": history,
            "epoch": best[2] + 1, "train_pixels": int(len(y_train)), "train_wrong_fraction": float(y_train.mean()),
            "val_pixels": int(len(y_val)), "val_wrong_fraction": float(y_val.mean())}
    layers = [(torch.tensor(w), torch.tensor(b)) for w, b in best[1]]
    with torch.no_grad():
        z = xv
        for i, (w, b) in enumerate(layers):
            z = z @ w.T + b
            z = torch.relu(z) if i < len(layers) - 1 else z
    card["val_auc"] = roc_auc(z[:, 0].numpy(), y_val)
    card["val_auc_reliability_head"] = roc_auc(x_val[:, FEATURES.index("reliability_logit")], y_val)
    export_onnx(best[1], mean.astype(np.float64), std.astype(np.float64), card, config.output)
    return card
