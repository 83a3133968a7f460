"""Rule 6b of the rule-level D435 model (specdepth.sensor.rules): transparent surfaces give the
depth of what lies behind them, depth on the glass (its rim, where it mirrors the projector), or nothing.
Hand-built samples: a fronto-parallel table at 0.5 m and a glass region in front of it."""

import dataclasses

import numpy as np
import pytest

from specdepth.scene import custom
from specdepth.truth import DIFFUSE, TRANSPARENT
from specdepth.sensor import D435Rig
from specdepth.sensor.rules import RulesParams, ior_table, simulate_rules, simulate_rules_layers

RIG = D435Rig()
K = custom(160, 120, 40.0)
TABLE_M, GLASS_M = 0.5, 0.4
ROWS, COLS = slice(30, 90), slice(50, 110)  # the glass: 60 x 60 pixels
#: A glass that is always seen through (never on the glass, whatever the gap up to 0.2 m).
SEE_THROUGH = RulesParams(on_glass_prob=0.0, on_glass_highlight_prob=0.0, on_glass_rim_prob=0.0, see_through_prob=1.0,
                          see_through_full_gap_m=0.2, see_through_zero_gap_m=0.3)


def _glass_sample(glass_m=GLASS_M, tilt_deg=30.0, classes=True, behind=True, ior=1.5, seed=3) -> dict:
    """A read_sample-like dict. The glass's normals turn about the vertical axis across it, from
    -tilt_deg to +tilt_deg (a cylinder's), so they face the projector only near the middle."""
    depth = np.full(K.shape, TABLE_M, np.float32)
    depth[ROWS, COLS] = glass_m
    normals = np.zeros(K.shape + (3,), np.float32)
    normals[..., 2] = -1.0
    a = np.radians(np.linspace(-tilt_deg, tilt_deg, COLS.stop - COLS.start))[None, :]
    normals[ROWS, COLS, 0] = np.sin(a)
    normals[ROWS, COLS, 2] = -np.cos(a)
    mask = np.zeros(K.shape, np.uint8)
    mask[ROWS, COLS] = 1
    material = {"finish": "transparent", "base_color": [0.95, 0.95, 0.95], "metallic": 0.0, "roughness": 0.05,
                "transmission": 1.0, "ior": ior, "texture": {"kind": "plain", "scale": 1.0, "params": {}}}
    sample = {
        "depth": depth, "normals": normals, "mask": mask, "color": np.full(K.shape + (3,), 110, np.uint8),
        "camera": {"intrinsics": K.to_dict()},
        "scene": {"seed": seed, "index": 0, "camera": {"preset": "custom", "intrinsics": K.to_dict()},
                  "objects": [{"pass_index": 1, "shape": "tumbler", "material": material}]},
    }
    if classes:
        sample["material_class"] = np.where(mask > 0, TRANSPARENT, 0).astype(np.uint8)
    if behind:
        sample["depth_behind"] = np.full(K.shape, TABLE_M, np.float32)
    return sample


def _inner(margin=6) -> np.ndarray:
    """bool (H, W): the glass away from its silhouette's hole band."""
    out = np.zeros(K.shape, bool)
    out[ROWS.start + margin:ROWS.stop - margin, COLS.start + margin:COLS.stop - margin] = True
    return out


def test_see_through_pixels_take_the_table_behind_the_glass():
    raw, layers = simulate_rules_layers(_glass_sample(), RIG, SEE_THROUGH)
    inner = _inner()
    assert layers["transparent"][inner].all()
    seen = layers["see_through"] & (raw > 0)
    assert seen[inner].mean() > 0.9
    # the table's depth, 0.1 m farther than the glass's own surface (the truth), give or take
    # the see-through noise (~8 mm RMS here, correlated over ~4 px)
    err = raw[seen] - GLASS_M
    assert err.min() > 0.05 and np.percentile(err, 1) > 0.07 and abs(np.median(raw[seen]) - TABLE_M) < 0.01


def test_see_through_fades_as_the_gap_behind_the_glass_grows():
    params = dataclasses.replace(SEE_THROUGH, see_through_full_gap_m=0.02, see_through_zero_gap_m=0.12)
    near = simulate_rules(_glass_sample(glass_m=0.49), RIG, params)  # 1 cm gap: full probability
    far = simulate_rules(_glass_sample(glass_m=0.35), RIG, params)  # 15 cm: none
    inner = _inner()
    assert (near[inner] > 0).mean() > 0.9
    assert (far[inner] > 0).mean() == 0.0


def test_glass_facing_the_projector_gives_its_own_depth():
    params = dataclasses.replace(SEE_THROUGH, on_glass_prob=1.0, see_through_prob=0.0)
    raw, layers = simulate_rules_layers(_glass_sample(tilt_deg=30.0), RIG, params)
    on = layers["on_glass"] & (raw > 0)
    assert on.sum() > 100
    assert np.median(np.abs(raw[on] - GLASS_M)) <= 0.003 and np.percentile(np.abs(raw[on] - GLASS_M), 99) < 0.008
    # only where the normal bisects the directions to the projector and the left imager: the
    # normal turns 1 deg a pixel, so a band of about +-(3 to 10) deg = 6 to 20 columns wide
    cols = np.flatnonzero(on.any(axis=0))
    assert 6 <= cols.size <= 20
    # the rest of the glass is neither: no depth
    assert (raw[layers["transparent_loss"]] == 0).all() and layers["transparent_loss"][_inner()].mean() > 0.6


def test_the_rim_of_the_glass_gives_its_own_depth():
    # at 0.4 m one pixel of this camera is 1.8 mm: a 3.6 mm decay length is 2 pixels
    params = dataclasses.replace(SEE_THROUGH, on_glass_rim_prob=1.0, on_glass_rim_m=0.4 / K.fx * 2.0,
                                 see_through_prob=0.0)
    raw, layers = simulate_rules_layers(_glass_sample(), RIG, params)
    on = layers["on_glass"]
    assert np.median(np.abs(raw[on & (raw > 0)] - GLASS_M)) <= 0.003
    # exp(-d / 2 px): ~0.6 at 1 px from the outline, ~0.02 at 8 px, ~0 at 16 px
    ring = _inner(0) & ~_inner(2)
    assert 0.4 < on[ring].mean() < 0.95
    assert on[_inner(6) & ~_inner(10)].mean() < 0.1 and not on[_inner(16)].any()


def test_refraction_shifts_the_point_seen_through_into_the_glass():
    # the table behind has a step at column 100, where the glass's normal is turned ~28 deg
    # (n_x 0.47): columns 50-99 see 0.5 m behind them, columns 100-109 0.6 m
    sample = _glass_sample(tilt_deg=40.0)
    sample["depth_behind"][:, 100:] = 0.6
    # shift = 20 · (1 - 1/1.5) · n_x = 3.3 px at column 101, 3.9 px at 106
    params = dataclasses.replace(SEE_THROUGH, refraction_shift_px=20.0, see_through_noise_gain=0.0)
    row = simulate_rules(sample, RIG, params)[60]
    # the shift is against the normal (into the glass): columns just right of the step see 0.5 m
    assert abs(row[101] - 0.5) < 0.02 and abs(row[102] - 0.5) < 0.02 and abs(row[106] - 0.6) < 0.02
    # no refraction at ior 1
    row1 = simulate_rules(dict(sample, scene=_with_ior(sample["scene"], 1.0)), RIG, params)[60]
    assert abs(row1[101] - 0.6) < 0.02 and abs(row1[102] - 0.6) < 0.02


def _with_ior(scene: dict, ior: float) -> dict:
    obj = dict(scene["objects"][0], material=dict(scene["objects"][0]["material"], ior=ior))
    return dict(scene, objects=[obj])


def test_ior_table_defaults_where_a_material_has_none():
    scene = {"objects": [{"pass_index": 2, "material": {"ior": 1.33}}, {"pass_index": 3, "material": {}}]}
    table = ior_table(scene, 1.5)
    assert table.shape == (256,) and table[2] == pytest.approx(1.33) and table[3] == 1.5 and table[0] == 1.5


@pytest.mark.parametrize("classes", ["absent", "diffuse"])
def test_an_opaque_scene_gives_the_same_bytes_with_or_without_classes(classes):
    base = _glass_sample(classes=False, behind=False)
    other = _glass_sample(classes=False, behind=classes == "diffuse")
    if classes == "diffuse":
        other["material_class"] = np.full(K.shape, DIFFUSE, np.uint8)
        other["depth_behind"] = other["depth"].copy()
    raw_a, layers_a = simulate_rules_layers(base, RIG)
    raw_b, layers_b = simulate_rules_layers(other, RIG)
    assert raw_a.tobytes() == raw_b.tobytes()
    assert (raw_a > 0).mean() > 0.7  # the model did run (the left band is ~28 px wide)
    assert not layers_b["transparent"].any() and not layers_b["see_through"].any()


def test_same_seed_same_bytes_and_another_seed_other_regions():
    a = simulate_rules(_glass_sample(glass_m=0.44), RIG)
    b = simulate_rules(_glass_sample(glass_m=0.44), RIG)
    c = simulate_rules(_glass_sample(glass_m=0.44, seed=4), RIG)
    assert a.tobytes() == b.tobytes()
    inner = _inner()
    assert ((a > 0) != (c > 0))[inner].mean() > 0.05


def test_default_glass_sees_through_short_gaps_and_not_long_ones():
    # the fitted defaults: a 6 cm gap behind the glass is seen through almost everywhere, a
    # 20 cm one never; what depth remains there is the glass's own, along its rim
    inner = _inner()
    raw = simulate_rules(_glass_sample(glass_m=0.44), RIG)
    valid = raw[inner] > 0
    assert valid.mean() > 0.8
    assert (raw[inner][valid] > 0.44 + 0.01).mean() > 0.9
    raw, layers = simulate_rules_layers(_glass_sample(glass_m=0.3), RIG)
    valid = raw[inner] > 0
    assert valid.mean() < 0.35 and not layers["see_through"].any()
    assert (np.abs(raw[inner][valid] - 0.3) <= 0.01).mean() > 0.9


def test_bad_transparent_parameters_are_refused():
    with pytest.raises(ValueError, match="see_through_full_gap_m"):
        RulesParams(see_through_full_gap_m=0.2, see_through_zero_gap_m=0.1)
    with pytest.raises(ValueError, match="on_glass"):
        RulesParams(on_glass_full_deg=20.0, on_glass_zero_deg=10.0)
    with pytest.raises(ValueError, match="see_through_prob"):
        RulesParams(see_through_prob=1.5)
