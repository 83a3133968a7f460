"""The networks' stage: colour image (and, for RGB-D networks, the raw depth) -> surface normals,
boundary probability and the networks' extra maps, at the depth's size.

A network learns at one image scale: the training camera's focal length in pixels (the model
card's ``training.data.settings.camera``: intrinsics, or the generator's camera preset). The
shipped network learned on crops of D435 424×240 frames (fx 307.5 px), so a 424×240 frame runs
as it is; :func:`network_scale` resizes other images so that their focal length matches
("matched", the default) and the network sees objects at their familiar size. The maps are
resized back to the depth's size (normals renormalised) so every later stage works at the
depth's resolution.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from pathlib import Path

import cv2
import numpy as np

from specdepth.camera import Intrinsics
from specdepth.depth.wrong_depth import HEADS as WRONG_DEPTH_HEADS
from specdepth.depth.wrong_depth import pixel_features
from specdepth.errors import InputError
from specdepth.nets.card import WEIGHTS_DIR

#: The shipped joint network (normals, boundary, extra heads; ``specdepth/nets/weights/``): its ONNX graph,
#: run by ONNX Runtime (core install, no PyTorch; also much faster than PyTorch on a loaded
#: machine, docs/pipeline/notes.md). The .safetensors (same weights, float16) runs with
#: ``--weights``.
DEFAULT_WEIGHTS = WEIGHTS_DIR / "joint-unet-tu-tf_efficientnet_lite0.onnx"
#: Never shrink the network input below this many pixels on its short side (the U-Net's stride
#: is 32: fewer than ~64 pixels leave it almost no spatial context).
MIN_SIDE_PX = 96
#: Nor enlarge it more than this (an enlarged small image adds cost, not detail).
MAX_UPSCALE = 2.0


@dataclass
class Guidance:
    """normals: float32 (H, W, 3) unit, OpenCV camera frame, towards the camera; boundaries:
    float32 (H, W) probability (1 = boundary); both at the depth's size. ``network_size`` is the
    (width, height) the network ran at; ``seconds`` the wall time of resize + network + resize.
    ``extras``: the network's other heads at the depth's size, float32 (H, W) each —
    ``confidence`` (κ >= 0), ``reliability`` (probability that the raw depth is missing or
    wrong), ``transparent`` (probability) — for the heads the network has. With a wrong-depth
    classifier (:mod:`specdepth.nets.wrong_depth`) ``reliability`` is its refinement of the head
    (1 where there is no raw depth) and ``reliability_head`` the head's own map."""

    normals: np.ndarray
    boundaries: np.ndarray
    network_size: tuple[int, int]
    seconds: float
    extras: dict[str, np.ndarray] = field(default_factory=dict)
    wrong_depth_seconds: float = 0.0  # of ``seconds``: the wrong-depth classifier (features + perceptron)


def training_focal_px(card: dict) -> float | None:
    """The training camera's fx in pixels from a model card: its intrinsics, or the camera
    preset it names (``generate --camera``); None when the card has no (known) camera."""
    from specdepth.scene.presets import PRESET_NAMES, preset

    try:
        camera = card["training"]["data"]["settings"]["camera"]
        if isinstance(camera, str):
            return float(preset(camera).fx) if camera in PRESET_NAMES else None
        return float(camera["fx"])
    except (KeyError, TypeError, ValueError):
        return None


def network_scale(intrinsics: Intrinsics, card: dict, scale: str | float = "matched") -> float:
    """Factor by which the colour image is resized before the network.

    ``scale``: "matched" (the training focal length / the image's), "full" (1.0) or a number.
    A matched scale is clamped so the short side keeps at least MIN_SIDE_PX pixels and the
    image is enlarged at most MAX_UPSCALE times.
    """
    if scale == "full":
        return 1.0
    if scale != "matched":
        return check_scale(scale)
    train_fx = training_focal_px(card)
    if train_fx is None:
        return 1.0
    factor = train_fx / intrinsics.fx
    short_side = min(intrinsics.width, intrinsics.height)
    return float(min(max(factor, MIN_SIDE_PX / short_side), MAX_UPSCALE))


def check_scale(scale: str | float) -> str | float:
    """``scale`` itself when it is a valid network scale; InputError otherwise."""
    if scale in ("matched", "full"):
        return scale
    if not 0.05 <= float(scale) <= 4.0:
        raise InputError(f"network scale must be 'matched', 'full' or a factor in [0.05, 4], got {scale}")
    return float(scale)


def _resize(image: np.ndarray, size: tuple[int, int]) -> np.ndarray:
    """Area averaging when shrinking (no aliasing), bilinear when enlarging. size = (w, h)."""
    h, w = image.shape[:2]
    if (w, h) == size:
        return image
    shrinking = size[0] * size[1] < w * h
    return cv2.resize(image, size, interpolation=cv2.INTER_AREA if shrinking else cv2.INTER_LINEAR)


def check_card_heads(weights: str | Path | None, needed: tuple[str, ...], what: str) -> None:
    """InputError naming the heads of ``needed`` that the network ``weights`` (None = the shipped
    one) lacks, which ``what`` needs; from its model card alone, so cheap enough to run before
    any input is read or any network loaded."""
    if not needed:
        return
    from specdepth.nets.card import card_heads, read_card

    path = Path(weights) if weights is not None else DEFAULT_WEIGHTS
    missing = sorted(set(needed) - set(card_heads(read_card(path))))
    if missing:
        raise InputError(f"{path}: the network has no {', '.join(missing)} head(s), which {what} needs; "
                         "--removal thesis works without them")


class GuidancePredictor:
    """A loaded network plus the scale policy; :meth:`predict` gives :class:`Guidance`.

    ``weights`` defaults to the shipped joint network (DEFAULT_WEIGHTS); the backend follows the
    file (``.onnx``: ONNX Runtime, core install; ``.safetensors``: PyTorch, with bf16 autocast
    unless ``bf16=False``).
    """

    def __init__(self, weights: str | Path | None = None, scale: str | float = "matched",
                 threads: int | None = None, bf16: bool = True, wrong_depth: str | Path | None = "auto") -> None:
        from specdepth.nets.predict import load_predictor
        from specdepth.nets.wrong_depth import WrongDepthClassifier, model_path

        self.weights = Path(weights) if weights is not None else DEFAULT_WEIGHTS
        self.predictor = load_predictor(self.weights, bf16=bf16, threads=threads)
        if wrong_depth == "auto":  # the classifier trained on this network's heads, when there is one
            wrong_depth = model_path(self.weights) if model_path(self.weights).is_file() else None
        self.wrong_depth = None if wrong_depth is None else WrongDepthClassifier(wrong_depth, threads)
        missing = {"normals", "boundary"} - set(self.predictor.outputs)
        if missing:
            raise InputError(f"{self.weights}: the network has no {' or '.join(sorted(missing))} output; "
                             "the pipeline needs a joint normals + boundary network (or give the maps as files)")
        self.scale = check_scale(scale)

    @property
    def name(self) -> str:
        return self.predictor.card.get("name", self.weights.stem)

    @property
    def boundary_threshold(self) -> float | None:
        """The removal's boundary threshold chosen for this network on validation scenes (model
        card ``pipeline.boundary_threshold``); None: Otsu's threshold of each map."""
        value = (self.predictor.card.get("pipeline") or {}).get("boundary_threshold")
        return None if value is None else float(value)

    @property
    def needs_depth(self) -> bool:
        """True for RGB-D networks (model card input layout "rgbd"): :meth:`predict` needs the raw depth."""
        return self.predictor.layout == "rgbd"

    def predict(self, color: np.ndarray, intrinsics: Intrinsics, raw_depth: np.ndarray | None = None,
                refine_reliability: bool = True) -> Guidance:
        """color: uint8 (H, W, 3) RGB aligned with the depth; intrinsics: of that (H, W);
        raw_depth: float32 (H, W) metres, 0 = none (needed by RGB-D networks and by the wrong-depth
        classifier). ``refine_reliability``: run the classifier (when there is one and a raw depth)."""
        start = time.perf_counter()
        h, w = color.shape[:2]
        factor = network_scale(intrinsics, self.predictor.card, self.scale)
        size = (max(1, round(w * factor)), max(1, round(h * factor)))
        depth_in = None
        if self.needs_depth:
            if raw_depth is None:
                raise InputError(f"{self.weights}: an RGB-D network needs the raw depth beside the colour")
            # nearest neighbour: averaging would invent depths between a surface and a hole
            depth_in = cv2.resize(np.asarray(raw_depth, dtype=np.float32), size, interpolation=cv2.INTER_NEAREST)
        out = self.predictor.predict_all(np.ascontiguousarray(_resize(color, size)), depth_in)
        normals = _resize(out.pop("normals"), (w, h))
        normals = normals / np.maximum(np.linalg.norm(normals, axis=2, keepdims=True), 1e-12)
        boundaries = np.clip(_resize(out.pop("boundary"), (w, h)), 0.0, 1.0)
        extras = {name: _resize(value, (w, h)).astype(np.float32) for name, value in out.items()}
        classifier_start = time.perf_counter()
        if (refine_reliability and self.wrong_depth is not None and raw_depth is not None
                and set(WRONG_DEPTH_HEADS) <= set(extras)):
            extras["reliability_head"] = extras["reliability"]
            extras["reliability"] = self._wrong_depth(raw_depth, color, normals, boundaries, extras, intrinsics, size)
        end = time.perf_counter()
        return Guidance(normals=normals.astype(np.float32), boundaries=boundaries.astype(np.float32),
                        network_size=size, seconds=end - start, extras=extras,
                        wrong_depth_seconds=end - classifier_start)

    def _wrong_depth(self, raw, color, normals, boundaries, extras, intrinsics, size) -> np.ndarray:
        """The classifier's p(raw depth wrong), 1 where there is no raw depth: float32 (H, W).

        It runs at the network's size ``size`` (w, h) when that is smaller (the scale it was
        trained at; a 1280x720 frame costs a ninth), and its map is resized back bilinearly."""
        raw = np.asarray(raw, dtype=np.float32)
        h, w = raw.shape
        has = np.isfinite(raw) & (raw > 0)
        if size[0] * size[1] < w * h:
            small_raw = cv2.resize(raw, size, interpolation=cv2.INTER_NEAREST)
            small_n = _resize(normals, size)
            small_n /= np.maximum(np.linalg.norm(small_n, axis=2, keepdims=True), 1e-12)
            maps = {k: _resize(v, size) for k, v in extras.items()}
            features = pixel_features(small_raw, _resize(color, size), small_n, _resize(boundaries, size), maps,
                                      intrinsics.scaled(*size))
            # every pixel (holes too): a map of 0 in the holes would bleed "right" into their borders
            p = cv2.resize(self.wrong_depth.predict(features), (w, h), interpolation=cv2.INTER_LINEAR)
        else:
            p = self.wrong_depth.predict(pixel_features(raw, color, normals, boundaries, extras, intrinsics), has)
        return np.where(has, np.clip(p, 0.0, 1.0), 1.0).astype(np.float32)

    def describe(self) -> dict:
        """What the report records about the networks."""
        return {"weights": str(self.weights), "name": self.name, "backend": self.predictor.backend,
                "sha256": self.predictor.card.get("sha256"), "scale": self.scale, "input_layout": self.predictor.layout,
                "boundary_threshold": self.boundary_threshold,
                "wrong_depth_classifier": None if self.wrong_depth is None else str(self.wrong_depth.path),
                "training_fx_px": training_focal_px(self.predictor.card)}
