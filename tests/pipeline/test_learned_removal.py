"""The learned removal end to end on analytic frames (exact normals; the heads' maps made by
hand): a small object whose raw depth is right keeps it where the thesis's band removal erases
it, wrong depth with a high p(wrong) is replaced, and the heads it needs are checked."""

from __future__ import annotations

import cv2
import numpy as np
import pytest

from specdepth.pipeline import CorrectionConfig, correct_depth
from specdepth.scene.analytic import make_tabletop_scene


def heads(scene, p_wrong: np.ndarray) -> dict[str, np.ndarray]:
    shape = scene.raw_depth.shape
    return {"reliability": p_wrong.astype(np.float32), "transparent": np.zeros(shape, np.float32),
            "confidence": np.full(shape, 20.0, np.float32)}


def upsampled_band(boundary: np.ndarray, factor: int = 5) -> np.ndarray:
    """A boundary map as a network at 1/``factor`` of the resolution gives it: blurred into a
    band several pixels wide (what swallowed small objects in the thesis's removal)."""
    h, w = boundary.shape
    small = cv2.resize(boundary.astype(np.float32), (w // factor, h // factor), interpolation=cv2.INTER_AREA)
    return np.clip(cv2.resize(small * factor, (w, h), interpolation=cv2.INTER_LINEAR), 0, 1)


@pytest.fixture(scope="module")
def scene():
    return make_tabletop_scene(212, 120, 79)


def test_a_small_object_whose_raw_depth_is_right_keeps_it(scene):
    band = upsampled_band(scene.boundary)
    right = (scene.raw_depth > 0) & ~scene.wrong_mask
    sizes = {i: int((scene.object_mask == i).sum()) for i in np.unique(scene.object_mask) if i > 0}
    small = scene.object_mask == min(sizes, key=sizes.get)
    kept_raw = small & right
    assert kept_raw.sum() > 20
    p_wrong = np.where(scene.wrong_mask | ~(scene.raw_depth > 0), 0.95, 0.05)
    learned = correct_depth(scene.raw_depth, scene.normals, band, scene.intrinsics, CorrectionConfig(),
                            heads(scene, p_wrong))
    thesis = correct_depth(scene.raw_depth, scene.normals, band, scene.intrinsics,
                           CorrectionConfig(removal="thesis"))
    # the band removes most of the small object's right depth; the learned removal keeps all of it
    assert np.mean(thesis.cleaned[kept_raw] == 0) > 0.5
    assert not learned.confidences.dropped[kept_raw].any()
    assert np.abs(learned.completed[kept_raw] - scene.raw_depth[kept_raw]).max() < 0.005
    # and every right raw pixel of the frame stays within 5 mm of the camera's depth
    assert np.mean(np.abs(learned.completed[right] - scene.raw_depth[right]) <= 0.005) > 0.99


def test_depth_marked_wrong_is_replaced_and_the_rest_kept(scene):
    wrong = scene.wrong_mask & (scene.raw_depth > 0)
    assert wrong.sum() > 100  # the mirrored patch of a shiny box
    p_wrong = np.where(wrong, 0.99, 0.01)
    learned = correct_depth(scene.raw_depth, scene.normals, scene.boundary, scene.intrinsics, CorrectionConfig(),
                            heads(scene, p_wrong))
    none = correct_depth(scene.raw_depth, scene.normals, scene.boundary, scene.intrinsics,
                         CorrectionConfig(removal="none"))
    err = lambda d: float(np.sqrt(np.mean((d[wrong] - scene.depth[wrong]) ** 2)))  # noqa: E731
    assert err(learned.completed) < 0.2 * err(none.completed)
    assert learned.confidences.dropped[wrong].all()  # p = 0.99: a data weight below MIN_DATA_WEIGHT, so 0
    right = (scene.raw_depth > 0) & ~wrong
    assert np.mean(np.abs(learned.completed[right] - scene.raw_depth[right]) <= 0.005) > 0.99


def test_transparent_mask_drops_raw_depth_unless_trusted(scene):
    shape = scene.raw_depth.shape
    glass = scene.object_mask == 1
    extras = heads(scene, np.full(shape, 0.4, np.float32))
    extras["transparent"] = glass.astype(np.float32)
    result = correct_depth(scene.raw_depth, scene.normals, scene.boundary, scene.intrinsics, CorrectionConfig(),
                           extras)
    has = scene.raw_depth > 0
    assert result.confidences.dropped[glass & has].all() and not result.confidences.dropped[~glass & has].any()
    extras["reliability"] = np.full(shape, 0.05, np.float32)  # trusted: below transparent_trust
    trusted = correct_depth(scene.raw_depth, scene.normals, scene.boundary, scene.intrinsics, CorrectionConfig(),
                            extras)
    assert not trusted.confidences.dropped.any()


def test_missing_heads_name_themselves_and_the_alternative(scene):
    with pytest.raises(ValueError, match=r"confidence, reliability, transparent.*removal 'thesis'"):
        correct_depth(scene.raw_depth, scene.normals, scene.boundary, scene.intrinsics, CorrectionConfig(), {})
