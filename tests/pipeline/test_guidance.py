"""The networks' stage: the scale policy and the maps it hands to the depth stages."""

from __future__ import annotations

import numpy as np
import pytest

from specdepth.camera import Intrinsics
from specdepth.errors import InputError
from specdepth.pipeline import GuidancePredictor, correct_frame
from specdepth.pipeline.guidance import MAX_UPSCALE, MIN_SIDE_PX, network_scale, training_focal_px
from specdepth.scene.presets import preset
from specdepth.scene.analytic import make_tabletop_scene

CARD = {"training": {"data": {"settings": {"camera": {"fx": 177.76683865055838}}}}}


def test_matched_scale_brings_the_focal_length_to_the_training_one():
    d435 = preset("d435_424x240")  # fx 307.5 px
    factor = network_scale(d435, CARD)
    assert factor * d435.fx == pytest.approx(177.7668, rel=1e-6)
    assert round(424 * factor) == 245 and round(240 * factor) == 139
    hd = preset("d435_1280x720")
    assert network_scale(hd, CARD) * hd.fx == pytest.approx(177.7668, rel=1e-6)


def test_matched_scale_is_clamped_and_other_policies():
    tiny = Intrinsics(64, 48, 500.0, 500.0, 31.5, 23.5)  # would shrink to 23x17
    assert network_scale(tiny, CARD) * 48 == pytest.approx(MIN_SIDE_PX)
    wide = Intrinsics(640, 480, 20.0, 20.0, 319.5, 239.5)  # would enlarge 8.9x
    assert network_scale(wide, CARD) == MAX_UPSCALE
    assert network_scale(tiny, CARD, "full") == 1.0 and network_scale(tiny, CARD, 0.5) == 0.5
    assert network_scale(tiny, {}, "matched") == 1.0 and training_focal_px({}) is None
    named = {"training": {"data": {"settings": {"camera": "d435_424x240"}}}}  # cards name the generator's preset
    assert training_focal_px(named) == pytest.approx(preset("d435_424x240").fx)
    assert network_scale(preset("d435_424x240"), named) == pytest.approx(1.0)
    assert training_focal_px({"training": {"data": {"settings": {"camera": "no_such_camera"}}}}) is None
    with pytest.raises(InputError, match="network scale"):
        network_scale(tiny, CARD, 9.0)


@pytest.fixture(scope="module")
def predictor():
    return GuidancePredictor()


def test_shipped_card_records_the_training_camera(predictor):
    # trained on crops of generated D435 424x240 frames: it runs on such frames as they are
    assert training_focal_px(predictor.predictor.card) == pytest.approx(preset("d435_424x240").fx, rel=1e-6)
    assert predictor.describe()["backend"] == "onnx"  # the shipped default needs no PyTorch


def test_maps_come_back_at_the_depth_size(predictor):
    scene = make_tabletop_scene(212, 120, 3)
    guidance = predictor.predict(scene.color, scene.intrinsics, scene.raw_depth)
    assert guidance.normals.shape == (120, 212, 3) and guidance.boundaries.shape == (120, 212)
    np.testing.assert_allclose(np.linalg.norm(guidance.normals, axis=2), 1.0, atol=1e-4)
    assert 0.0 <= guidance.boundaries.min() and guidance.boundaries.max() <= 1.0
    factor = network_scale(scene.intrinsics, predictor.predictor.card)
    assert guidance.network_size == (round(212 * factor), round(120 * factor))
    # Normals face the camera on most pixels (n . ray < 0): the frame convention survived the resizes.
    rays = scene.intrinsics.rays()
    assert np.mean((guidance.normals * rays).sum(axis=2) < 0) > 0.95


def test_predicted_normals_skip_step_b_unless_asked(predictor):
    from dataclasses import replace

    from specdepth.pipeline import CorrectionConfig

    scene = make_tabletop_scene(160, 96, 4)
    thesis_config = CorrectionConfig(removal="thesis")
    default = correct_frame(scene.color, scene.raw_depth, scene.intrinsics, thesis_config, predictor=predictor)
    assert default.cleanup.counts["normal_angle"] == 0 and not default.config.cleanup.remove_normal_disagreement
    assert set(default.timings) == {"networks", "wrong_depth_classifier", "removal", "optimisation", "total"}
    thesis = correct_frame(scene.color, scene.raw_depth, scene.intrinsics,
                           replace(thesis_config, normals_step_on_predicted=True), predictor=predictor)
    assert thesis.cleanup.counts["normal_angle"] > 0
    given = correct_frame(scene.color, scene.raw_depth, scene.intrinsics, thesis_config, normals=scene.normals,
                          boundaries=scene.boundary)  # given normals: step (b) as configured, no network
    assert given.networks is None and given.config.cleanup.remove_normal_disagreement


def test_the_learned_removal_is_the_default_and_reads_the_heads(predictor):
    """The default weights every raw pixel by the networks' confidences: no pixel is removed
    outright unless its data weight is 0, the report says what ran; without a predictor the
    learned removal has nothing to read its confidences from."""
    scene = make_tabletop_scene(160, 96, 4)
    result = correct_frame(scene.color, scene.raw_depth, scene.intrinsics, predictor=predictor)
    assert result.config.removal == "learned" and result.cleanup is None
    c = result.confidences
    assert c.data.shape == scene.raw_depth.shape and 0.0 <= c.data.min() and c.data.max() <= 1.0
    assert np.array_equal(result.cleaned > 0, (scene.raw_depth > 0) & ~c.dropped)
    report = result.report()
    assert report["removal"]["kind"] == "learned" and report["removal"]["pixels_dropped"] == int(c.dropped.sum())
    assert report["config"]["removal"] == "learned" and report["networks"]["name"]
    assert set(report) == {"config", "networks", "removal", "solver", "timings"}
    with pytest.raises(ValueError, match="needs a predictor"):
        correct_frame(scene.color, scene.raw_depth, scene.intrinsics, normals=scene.normals, boundaries=scene.boundary)


def test_a_removal_that_leaves_nothing_completes_the_raw_depth():
    """Boundaries everywhere would remove every pixel: the raw depth is completed as it is
    (never a completion from nothing), and the result says so."""
    from specdepth.depth.cleanup import CleanupConfig
    from specdepth.pipeline import CorrectionConfig, correct_depth

    scene = make_tabletop_scene(96, 64, 5)
    everywhere = np.ones(scene.depth.shape, np.float32)
    config = CorrectionConfig(removal="thesis", cleanup=CleanupConfig(boundary_threshold=0.5))
    result = correct_depth(scene.raw_depth, scene.normals, everywhere, scene.intrinsics, config)
    assert result.cleanup.counts["boundary"] == np.count_nonzero(scene.raw_depth > 0)
    assert result.removal_skipped and np.array_equal(result.cleaned, scene.raw_depth.astype(np.float32))
    valid = scene.raw_depth > 0
    np.testing.assert_allclose(result.completed[valid], scene.raw_depth[valid], atol=0.02)
    with pytest.raises(ValueError, match="no valid pixel"):
        correct_depth(np.zeros_like(scene.raw_depth), scene.normals, everywhere, scene.intrinsics, config)


def test_the_network_s_own_boundary_threshold_is_the_default(predictor):
    """The shipped card records the removal threshold chosen on validation scenes; a frame
    corrected with the network's boundaries uses it, and a configured threshold wins."""
    from specdepth.depth.cleanup import CleanupConfig
    from specdepth.pipeline import CorrectionConfig

    threshold = predictor.boundary_threshold
    assert threshold is not None and 0.0 < threshold < 1.0
    scene = make_tabletop_scene(160, 96, 4)
    thesis = CorrectionConfig(removal="thesis")
    result = correct_frame(scene.color, scene.raw_depth, scene.intrinsics, thesis, predictor=predictor)
    assert result.cleanup.boundary_threshold == threshold == result.config.cleanup.boundary_threshold
    mine = CorrectionConfig(removal="thesis", cleanup=CleanupConfig(boundary_threshold=0.25))
    assert correct_frame(scene.color, scene.raw_depth, scene.intrinsics, mine, predictor=predictor).cleanup.boundary_threshold == 0.25
    given = correct_frame(scene.color, scene.raw_depth, scene.intrinsics, thesis, normals=scene.normals,
                          boundaries=scene.boundary)
    assert given.config.cleanup.boundary_threshold is None  # no network: Otsu's, as configured
