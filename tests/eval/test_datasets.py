"""Evaluation frames from generator datasets and ClearGrasp folders, their regions and bad input."""

from __future__ import annotations

from pathlib import Path

import json

import cv2
import numpy as np
import pytest

from specdepth.errors import InputError
from specdepth.eval.datasets import REGIONS, cleargrasp_sources, generator_sources, write_analytic_sample
from specdepth.io import write_color, write_exr
from specdepth.scene.analytic import make_tabletop_scene

REAL_CLEARGRASP = Path(__file__).resolve().parents[3] / "shared" / "realdata" / "cleargrasp_d435"


@pytest.fixture(scope="module")
def scene():
    return make_tabletop_scene(160, 96, seed=1)


@pytest.fixture(scope="module")
def mixed():
    """Seed 3: two shiny objects (a mirror box, a glossy sphere: specular) and a matte one (diffuse)."""
    scene = make_tabletop_scene(160, 96, seed=3)
    assert [o["shiny"] for o in scene.objects] == [True, True, False]
    return scene


def test_generator_frame_regions(tmp_path, mixed):
    write_analytic_sample(tmp_path / "000000", mixed)
    (source,) = generator_sources(tmp_path)
    frame = source.load()
    assert (source.dataset, source.name) == (tmp_path.name, "000000")
    assert tuple(frame.regions) == REGIONS
    np.testing.assert_array_equal(frame.raw, mixed.raw_depth)  # millimetre PNG round trip is exact
    np.testing.assert_array_equal(frame.truth, mixed.depth)
    np.testing.assert_array_equal(frame.regions["all"], mixed.depth > 0)
    np.testing.assert_array_equal(frame.regions["objects"], mixed.object_mask > 0)
    np.testing.assert_array_equal(frame.regions["specular"], mixed.specular_mask)
    np.testing.assert_array_equal(frame.regions["diffuse"], (mixed.object_mask > 0) & ~mixed.specular_mask)
    assert not frame.regions["transparent"].any()
    np.testing.assert_array_equal(frame.regions["holes"], mixed.hole_mask)
    assert frame.regions["specular"].sum() == 506 and frame.regions["diffuse"].sum() == 831 - 506
    assert frame.info == {"objects": 3, "diffuse_objects": 1, "specular_objects": 2, "transparent_objects": 0}
    np.testing.assert_array_equal(frame.true_boundaries > 0.5, mixed.boundary > 0.5)
    assert frame.intrinsics == mixed.intrinsics


def test_old_sample_derives_the_classes_with_the_truth_rule(tmp_path, mixed):
    """A sample made before material_class.png existed still loads: its classes come from the mask
    and scene.json by specdepth.truth.material_class (here the matte object made glass)."""
    folder = write_analytic_sample(tmp_path / "000000", mixed)
    (folder / "material_class.png").unlink()
    scene = json.loads((folder / "scene.json").read_text())
    scene["objects"][2]["material"]["transmission"] = 1.0
    (folder / "scene.json").write_text(json.dumps(scene))
    frame = generator_sources(tmp_path)[0].load()
    matte = (mixed.object_mask == 3) & (mixed.depth > 0)
    np.testing.assert_array_equal(frame.regions["transparent"], matte)
    np.testing.assert_array_equal(frame.regions["specular"], mixed.specular_mask)
    assert not frame.regions["diffuse"].any()
    assert frame.info["transparent_objects"] == 1 and frame.info["diffuse_objects"] == 0


def test_generator_bad_input(tmp_path, scene):
    with pytest.raises(InputError, match="folder not found"):
        generator_sources(tmp_path / "nope")
    with pytest.raises(InputError, match="no sample folders"):
        generator_sources(tmp_path)
    write_analytic_sample(tmp_path / "000000", scene)
    (tmp_path / "000000" / "raw_depth.png").unlink()
    with pytest.raises(InputError, match="raw_depth.png.*specdepth sensor"):
        generator_sources(tmp_path)


def test_generator_limit(tmp_path, scene):
    for i in range(3):
        write_analytic_sample(tmp_path / f"{i:06d}", scene)
    assert [s.name for s in generator_sources(tmp_path, limit=2)] == ["000000", "000001"]


def write_cleargrasp(root: Path, scene, name: str = "000000007") -> None:
    """A ClearGrasp-layout frame made from an analytic scene (EXR depth in three equal channels)."""
    root.mkdir(parents=True, exist_ok=True)
    write_color(root / f"{name}-transparent-rgb-img.jpg", scene.color)
    for part, depth in (("transparent", scene.raw_depth), ("opaque", scene.depth)):
        write_exr(root / f"{name}-{part}-depth-img.exr", {c: depth.astype(np.float32) for c in "RGB"})
    cv2.imwrite(str(root / f"{name}-mask.png"), np.where(scene.object_mask > 0, 255, 0).astype(np.uint8))
    k = scene.intrinsics
    (root / "camera_intrinsics.yaml").write_text(f"xres: {k.width}\nyres: {k.height}\nfx: {k.fx}\nfy: {k.fy}\n"
                                                 f"cx: {k.cx}\ncy: {k.cy}\n")


def test_cleargrasp_frame(tmp_path, scene):
    write_cleargrasp(tmp_path, scene)
    (source,) = cleargrasp_sources(tmp_path)
    frame = source.load()
    assert frame.name == "000000007"
    np.testing.assert_allclose(frame.raw, scene.raw_depth)
    np.testing.assert_array_equal(frame.regions["objects"], scene.object_mask > 0)
    np.testing.assert_array_equal(frame.regions["transparent"], frame.regions["objects"])  # every glass
    assert not frame.regions["diffuse"].any() and not frame.regions["specular"].any()
    np.testing.assert_array_equal(frame.regions["holes"], scene.hole_mask)
    # no normals file: zero normals (no normal term); boundaries from the truth's discontinuities
    assert not frame.true_normals.any() and frame.info["true_normals"] is False
    assert frame.true_boundaries[scene.boundary > 0.5].mean() > 0.9


def test_cleargrasp_bad_input(tmp_path, scene):
    with pytest.raises(InputError, match="folder not found"):
        cleargrasp_sources(tmp_path / "nope")
    tmp_path.joinpath("x.txt").write_text("")
    with pytest.raises(InputError, match="camera_intrinsics.yaml"):
        cleargrasp_sources(tmp_path)
    write_cleargrasp(tmp_path, scene)
    (tmp_path / "000000007-opaque-depth-img.exr").unlink()
    with pytest.raises(InputError, match="000000007 lacks 000000007-opaque-depth-img.exr"):
        cleargrasp_sources(tmp_path)


@pytest.mark.skipif(not REAL_CLEARGRASP.is_dir(), reason="../shared/realdata/cleargrasp_d435 is not here")
def test_real_cleargrasp_frame():
    frame = cleargrasp_sources(REAL_CLEARGRASP, limit=1)[0].load()
    assert frame.raw.shape == (720, 1280) and frame.intrinsics.fx == 921
    objects = frame.regions["objects"]
    assert 0.005 < objects.mean() < 0.5
    # README: the raw depth is only partly valid inside the glasses, and often wrong there
    assert 0.1 < (frame.raw[objects] > 0).mean() < 0.9
    assert (np.linalg.norm(frame.true_normals[objects], axis=1) > 0.5).mean() > 0.9
