"""Transparent objects in the sampler: their share, shapes, materials and refusals."""

import numpy as np
import pytest

from specdepth.errors import InputError
from specdepth.scene import SamplingSettings, catalog, sample_tabletop
from specdepth.scene.description import description_to_json, validate_description
from specdepth.truth import TRANSPARENT, material_class
from specdepth.scene.vessels import vessel_shells


def _objects(settings, n=80, seed=4):
    return [o for i in range(n) for o in sample_tabletop(seed, i, settings)["objects"]]


def test_the_share_of_transparent_objects_follows_the_setting():
    for fraction in (0.0, 1 / 3, 1.0):
        objects = _objects(SamplingSettings(camera="d435_424x240", transparent_fraction=fraction))
        share = np.mean([material_class(o["material"]) == TRANSPARENT for o in objects])
        assert abs(share - fraction) < 0.06, (fraction, share, len(objects))


def test_transparent_objects_are_glass_on_vessel_shapes_of_their_split():
    for split in ("train", "heldout"):
        settings = SamplingSettings(camera="d435_424x240", split=split, transparent_fraction=1.0)
        objects = _objects(settings, 40)
        assert {o["shape"] for o in objects} == set(catalog.shapes_in(split, vessels_only=True))
        for o in objects:
            m = o["material"]
            assert m["finish"] == "transparent" and m["metallic"] == 0.0
            assert 1.33 <= m["ior"] <= 1.6 and 0.0 <= m["roughness"] <= 0.1 and 0.9 <= m["transmission"] <= 1.0
            assert min(m["base_color"]) >= 0.65 and max(m["base_color"]) == pytest.approx(1.0, abs=0.35)  # faint tint
    train, held = (set(catalog.shapes_in(s, vessels_only=True)) for s in ("train", "heldout"))
    assert train and held and not train & held


def test_opaque_objects_may_take_vessel_shapes_too():
    objects = _objects(SamplingSettings(camera="d435_424x240", transparent_fraction=0.0))
    assert {o["shape"] for o in objects} & set(catalog.shapes_in("train", vessels_only=True))
    assert all(material_class(o["material"]) != TRANSPARENT for o in objects)


def test_descriptions_with_glass_are_valid_and_deterministic():
    settings = SamplingSettings(camera="d435_424x240", transparent_fraction=0.5)
    first = [description_to_json(sample_tabletop(9, i, settings)) for i in range(5)]
    assert description_to_json(sample_tabletop(9, 3, settings)) == first[3]
    d = sample_tabletop(9, 0, settings)
    d["objects"][0]["material"] |= {"finish": "transparent", "ior": 0.5, "transmission": 1.0}
    with pytest.raises(ValueError, match=r"objects\[0\].material.ior"):
        validate_description(d)


@pytest.mark.parametrize("fraction", [-0.1, 1.5, float("nan")])
def test_a_fraction_outside_0_1_is_refused(fraction):
    with pytest.raises(InputError, match="transparent_fraction"):
        SamplingSettings(transparent_fraction=fraction)


def test_a_split_without_vessels_is_refused_when_glass_is_asked_for(monkeypatch):
    heldout = catalog.shapes_in("heldout")
    monkeypatch.setattr(catalog, "shapes_in", lambda split, vessels_only=False:
                        () if vessels_only else heldout)
    with pytest.raises(InputError, match="no vessel"):
        SamplingSettings(split="heldout", transparent_fraction=0.3)
    SamplingSettings(split="heldout", transparent_fraction=0.0)  # opaque scenes still draw


@pytest.mark.parametrize("shape", [s for s in catalog.SHAPES if catalog.SHAPES[s].vessel and s != "glass_box"])
def test_vessel_profiles_are_hollow_with_walls_of_the_asked_thickness(shape):
    kind = catalog.SHAPES[shape]
    for lid in ("open", "closed"):
        params = {k: (v.lo + v.hi) / 2 if isinstance(v, catalog.Float) else lid for k, v in kind.params.items()}
        shells = vessel_shells(shape, kind.base_dims, params)
        points = np.array([p for shell in shells for p in shell])
        assert points[:, 0].min() == 0.0 and points[:, 0].max() == pytest.approx(kind.base_dims[0] / 2, rel=1e-6)
        assert points[:, 1].min() == 0.0 and points[:, 1].max() == pytest.approx(kind.base_dims[2], rel=1e-6)
        for shell in shells:  # each shell starts and ends on the axis: a closed surface when revolved
            assert shell[0][0] == 0.0 and shell[-1][0] == 0.0
        # the rim: the outer wall's top point and the inner wall's, one wall apart
        wall = params["wall_ratio"] * kind.base_dims[0]
        outer = shells[0]
        top = max(range(len(outer)), key=lambda i: (outer[i][1], outer[i][0]))
        if len(shells) == 1:
            assert outer[top][0] - outer[top + 1][0] == pytest.approx(wall, rel=1e-6)
        else:
            assert outer[-1][1] - shells[1][0][1] == pytest.approx(wall, rel=1e-6)  # a lid as thick as the wall


@pytest.mark.parametrize("shape", [s for s in catalog.SHAPES if catalog.SHAPES[s].vessel and s != "glass_box"])
def test_vessel_walls_never_cross(shape):
    """Over random parameters, the inner wall stays at least half a wall inside the outer one
    (a crossing renders as black, self-intersecting glass)."""
    kind = catalog.SHAPES[shape]
    rng = np.random.default_rng(1)
    for _ in range(100):
        params = {k: rng.uniform(v.lo, v.hi) if isinstance(v, catalog.Float) else v.options[rng.integers(2)]
                  for k, v in kind.params.items()}
        shells = vessel_shells(shape, kind.base_dims, params)
        first = shells[0]
        top = max(range(len(first)), key=lambda i: (first[i][1], first[i][0]))
        outer = first[1:top + 1][3 if shape == "wine_glass" else 0:]  # the wine glass's bowl, above its stem
        inner = first[top + 1:] if len(shells) == 1 else shells[1]
        z_out, r_out = np.array(outer).T[1], np.array(outer).T[0]
        wall = params["wall_ratio"] * kind.base_dims[0]
        for r, z in inner:
            if r > 0 and z >= z_out.min():
                assert r <= np.interp(z, z_out, r_out) - 0.5 * wall, (params, r, z)
