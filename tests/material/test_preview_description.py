"""The preview's scene description, for every shape of the catalogue (no render)."""

import pytest

from specdepth.material.preview import preview_description
from specdepth.scene import catalog
from specdepth.scene.description import validate_description


@pytest.mark.parametrize("shape", list(catalog.SHAPES))
def test_every_shape_gives_a_valid_preview_scene(shape):
    material = {"base_color": [0.8, 0.2, 0.1], "metallic": 0.0, "roughness": 0.4}
    d = preview_description(material, shape)
    validate_description(d)
    assert [o["shape"] for o in d["objects"]][-1] == shape
    assert set(d["objects"][-1]["shape_params"]) == set(catalog.SHAPES[shape].params)
