import pytest

from specdepth.errors import InputError
from specdepth.scene import PRESET_NAMES, custom, preset
from specdepth.scene.presets import fov_deg

# The FOVs documented in presets.py (horizontal, vertical), degrees.
DOCUMENTED = {
    "square256": (39.6, 39.6),
    "d435_424x240": (69.2, 42.6),
    "d435_848x480": (69.2, 42.6),
    "d435_1280x720": (69.2, 42.6),
}


@pytest.mark.parametrize("name", PRESET_NAMES)
def test_preset_fov_matches_the_documented_value(name):
    k = preset(name)
    h, v = fov_deg(k)
    assert h == pytest.approx(DOCUMENTED[name][0], abs=0.5)
    assert v == pytest.approx(DOCUMENTED[name][1], abs=0.5)
    assert (k.cx, k.cy) == ((k.width - 1) / 2, (k.height - 1) / 2)
    assert k.fx == k.fy


def test_d435_sizes_and_focal_length():
    assert preset("d435_848x480").fx == 615.0
    assert preset("d435_424x240").fx == pytest.approx(307.5)
    assert (preset("d435_1280x720").width, preset("d435_1280x720").height) == (1280, 720)
    assert preset("square256").fx == pytest.approx(256 * 50 / 36)


def test_custom_gives_the_requested_fov():
    k = custom(640, 480, 60.0)
    assert fov_deg(k)[0] == pytest.approx(60.0)
    with pytest.raises(InputError):
        custom(640, 480, 180.0)
    with pytest.raises(InputError):
        custom(0, 480, 60.0)


def test_unknown_preset_lists_the_valid_names():
    with pytest.raises(InputError) as err:
        preset("kinect")
    message = str(err.value)
    assert "kinect" in message and "\n" not in message
    assert all(name in message for name in PRESET_NAMES)
