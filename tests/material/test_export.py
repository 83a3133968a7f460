"""material.json, glTF and .mtl writers."""

import json

import pytest

from specdepth.material.export import gltf_material, material_record, mtl_text, srgb_hex, write_outputs
from specdepth.metrics.material import material_metrics, truth_vector


def test_record_and_hex():
    rec = material_record({"roughness": 0.3, "r": 1.0, "g": 0.0, "b": 0.0}, "m")
    assert rec["base_color"]["srgb_hex"] == "#ff0000" and rec["metallic"] == 0.0
    assert rec["metallic_estimated"] is False and rec["model"] == "m"
    assert srgb_hex([0.0, 0.0, 0.0]) == "#000000" and srgb_hex([0.2159, 0.2159, 0.2159]) == "#808080"
    assert material_record({"metallic": 0.7, "roughness": 0.3, "r": 0.1, "g": 0.2, "b": 0.3}, "m")["metallic_estimated"]


def test_files(tmp_path):
    rec = material_record({"metallic": 0.9, "roughness": 0.25, "r": 0.5, "g": 0.4, "b": 0.1}, "net")
    paths = write_outputs(tmp_path, rec)
    assert [p.name for p in paths] == ["material.json", "material.gltf", "material.mtl"]
    gltf = json.loads((tmp_path / "material.gltf").read_text())
    pbr = gltf["materials"][0]["pbrMetallicRoughness"]
    assert gltf["asset"]["version"] == "2.0"
    assert pbr == {"baseColorFactor": [0.5, 0.4, 0.1, 1.0], "metallicFactor": 0.9, "roughnessFactor": 0.25}
    mtl = (tmp_path / "material.mtl").read_text()
    assert "newmtl estimated_material" in mtl and "Pr 0.250000" in mtl and "Pm 0.900000" in mtl
    assert json.loads((tmp_path / "material.json").read_text())["roughness"] == 0.25
    assert gltf_material(rec, "x")["materials"][0]["name"] == "x" and "Kd" in mtl_text(rec)


def test_metrics():
    truth = truth_vector({"base_color": [0.1, 0.2, 0.3], "metallic": 0.0, "roughness": 0.5}, ("roughness", "r", "g", "b"))
    assert truth.tolist() == pytest.approx([0.5, 0.1, 0.2, 0.3])
    m = material_metrics([[0.5, 0.1, 0.2, 0.3], [0.7, 0.1, 0.2, 0.3]], [truth, truth], ("roughness", "r", "g", "b"))
    assert m["samples"] == 2 and m["mse"] == pytest.approx(0.04 / 8) and m["mae"]["roughness"] == pytest.approx(0.1)
    with pytest.raises(ValueError):
        material_metrics([[0.1]], [[0.1, 0.2]], ("r",))
