"""Which raw depth is wrong: a small per-pixel classifier on the networks' maps and the raw depth.

The reliability head alone sees colour only; whether a raw depth is wrong also shows in the depth
itself: its normals disagree with the predicted ones (the thesis's step (b) cue), it stands out
from its neighbours, it borders holes (the D435 fails in patches), it sits on a highlight. A
small perceptron weighs these cues per pixel (:mod:`specdepth.nets.wrong_depth`: trained on the
generator's scenes, run by ONNX Runtime); this module computes its input.

Features (:data:`FEATURES`, one (H, W) plane each, at the depth's size; windows scale with the
focal length so that they cover the same angle as at the training camera's): the reliability
head's logit, the transparent probability, the boundary probability, log(1 + κ), cos of the
angle between the raw depth's normals and the predicted ones (0 where the raw depth has none) and
whether it has them, the relative deviation of the raw depth from its local and its coarse
median, the distance to the nearest hole (log pixels), the hole fraction around the pixel, the
colour's brightness, saturation, local maximum brightness and gradient, the raw depth (m) and
its relative gradient, the predicted normal's z component; then box means of some of them over
windows of 5-81 px (:data:`CONTEXT_FEATURES`).
"""

from __future__ import annotations

import cv2
import numpy as np

from specdepth.camera import Intrinsics
from specdepth.depth.complete import approximate_nearest_warm_start
from specdepth.geometry.normals import normals_from_depth

#: Each pixel's own cues, then the same cues averaged over windows around it (wrong depth comes
#: in patches: its context says as much as the pixel). Window sizes in pixels at REFERENCE_FX_PX.
PIXEL_FEATURES = ("reliability_logit", "transparent", "boundary", "log_kappa", "normal_agreement", "has_raw_normal",
                  "median_deviation", "log_hole_distance", "hole_fraction", "brightness", "saturation",
                  "local_max_brightness", "raw_depth", "normal_z", "coarse_median_deviation", "log_depth_gradient",
                  "color_gradient")
CONTEXT_FEATURES = (("reliability_logit", 15), ("reliability_logit", 41), ("reliability_logit", 81),
                    ("transparent", 15), ("transparent", 41), ("hole_fraction", 31), ("has_raw", 61),
                    ("normal_agreement", 9), ("normal_agreement", 25), ("coarse_median_deviation", 15),
                    ("log_depth_gradient", 9), ("color_gradient", 5))
FEATURES = PIXEL_FEATURES + tuple(f"{name}_mean{size}" for name, size in CONTEXT_FEATURES)
#: The heads the features read.
HEADS = ("reliability", "transparent", "confidence")
#: The focal length (px) the windows are sized for: the D435 at 424x240, the networks' training camera.
REFERENCE_FX_PX = 307.5
_MEDIAN_PX, _HOLE_WINDOW_PX, _HIGHLIGHT_PX = 5, 9, 5


def _odd(size: float) -> int:
    n = max(3, int(round(size)))
    return n if n % 2 else n + 1


def pixel_features(raw: np.ndarray, color: np.ndarray, normals: np.ndarray, boundaries: np.ndarray,
                   extras: dict[str, np.ndarray], intrinsics: Intrinsics) -> np.ndarray:
    """The classifier's input: float32 (len(FEATURES), H, W).

    raw: (H, W) metres, 0 = none; color: uint8 (H, W, 3) RGB; normals: predicted (H, W, 3);
    boundaries: (H, W) probability; extras: the heads of :data:`HEADS` at the depth's size.
    """
    missing = [h for h in HEADS if h not in extras]
    if missing:
        raise ValueError(f"the wrong-depth classifier needs the network heads {', '.join(missing)}")
    scale = intrinsics.fx / REFERENCE_FX_PX
    raw = np.where(np.isfinite(raw) & (raw > 0), raw, 0.0).astype(np.float32)
    has = raw > 0
    eps = 1e-4
    r = np.clip(extras["reliability"], eps, 1 - eps)
    raw_normals, has_normal = normals_from_depth(raw, intrinsics)
    agreement = np.where(has_normal, np.einsum("hwc,hwc->hw", raw_normals, normals), 0.0)
    # local medians of the valid depth: holes as 0 would drag them down, so they take the nearest
    # depth first (OpenCV's median takes 5 px at most on float images: the coarse one runs at 1/4)
    filled = (approximate_nearest_warm_start(raw) if has.any() else raw).astype(np.float32)
    h, w = raw.shape
    median = cv2.medianBlur(filled, _MEDIAN_PX)
    small = cv2.resize(filled, (max(1, w // 4), max(1, h // 4)), interpolation=cv2.INTER_NEAREST)
    coarse = cv2.resize(cv2.medianBlur(small, _MEDIAN_PX), (w, h), interpolation=cv2.INTER_LINEAR)

    def deviation(reference: np.ndarray) -> np.ndarray:
        return np.where(has, np.clip((raw - reference) / np.maximum(raw, 1e-3), -0.2, 0.2), 0.0) * 10

    distance = cv2.distanceTransform(has.astype(np.uint8), cv2.DIST_L2, 3) / scale
    window = _odd(_HOLE_WINDOW_PX * scale)
    hole_fraction = cv2.blur((~has).astype(np.float32), (window, window))
    hsv = cv2.cvtColor(np.ascontiguousarray(color), cv2.COLOR_RGB2HSV).astype(np.float32) / 255.0
    disc = cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (_odd(_HIGHLIGHT_PX * scale),) * 2)
    gx, gy = cv2.Sobel(filled, cv2.CV_32F, 1, 0), cv2.Sobel(filled, cv2.CV_32F, 0, 1)
    depth_gradient = np.log1p(np.sqrt(gx * gx + gy * gy) / np.maximum(filled, 1e-3) * 100 * scale)
    gray = cv2.cvtColor(np.ascontiguousarray(color), cv2.COLOR_RGB2GRAY).astype(np.float32) / 255.0
    color_gradient = np.sqrt(cv2.Sobel(gray, cv2.CV_32F, 1, 0) ** 2 + cv2.Sobel(gray, cv2.CV_32F, 0, 1) ** 2) * scale
    planes = {"reliability_logit": np.log(r / (1 - r)), "transparent": extras["transparent"], "boundary": boundaries,
              "log_kappa": np.log1p(np.maximum(extras["confidence"], 0)), "normal_agreement": agreement,
              "has_raw_normal": has_normal, "median_deviation": deviation(median),
              "log_hole_distance": np.log1p(distance), "hole_fraction": hole_fraction, "brightness": hsv[..., 2],
              "saturation": hsv[..., 1], "local_max_brightness": cv2.dilate(hsv[..., 2], disc), "raw_depth": raw,
              "normal_z": normals[..., 2], "coarse_median_deviation": deviation(coarse),
              "log_depth_gradient": depth_gradient, "color_gradient": color_gradient, "has_raw": has}
    planes = {k: np.asarray(v, dtype=np.float32) for k, v in planes.items()}
    out = [planes[name] for name in PIXEL_FEATURES]
    for name, size in CONTEXT_FEATURES:
        k = _odd(size * scale)
        out.append(cv2.blur(planes[name], (k, k)))
    return np.stack(out)
