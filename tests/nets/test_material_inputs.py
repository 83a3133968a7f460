"""The network input crop (masked / masked + full), shared by training and inference."""

import numpy as np
import pytest

from specdepth.nets.material_inputs import crop_preview, crop_square, mask_box, prepare_input


def _scene(h=60, w=80):
    rng = np.random.default_rng(0)
    color = rng.integers(0, 256, (h, w, 3), dtype=np.uint8)
    mask = np.zeros((h, w), bool)
    mask[20:40, 50:70] = True
    return color, mask


@pytest.mark.parametrize("channels", [3, 6])
def test_channels_and_masking(channels):
    color, mask = _scene()
    x = prepare_input(color, mask, channels, size=32)
    assert x.shape == (32, 32, channels) and x.dtype == np.float32
    assert 0.0 <= x.min() and x.max() <= 1.0
    masked = x[..., :3]
    assert np.all(masked[0, 0] == 0) and masked[16, 16].any()  # corner outside the object, centre inside
    if channels == 6:
        assert x[..., 3:][0, 0].any()  # the full crop keeps the surroundings


def test_crop_is_centred_square_with_margin():
    _, mask = _scene()
    assert mask_box(mask) == (20, 50, 40, 70)
    top, left, side = crop_square(mask, margin=0.25)
    assert side == 30 and (top, left) == (15, 45)


def test_crop_past_the_border_is_padded():
    color = np.full((40, 40, 3), 100, np.uint8)
    mask = np.zeros((40, 40), bool)
    mask[:10, :10] = True  # object in the corner: the crop leaves the image
    x = prepare_input(color, mask, 6, size=16, margin=0.5)
    assert np.allclose(x[..., 3:], 100 / 255)  # border replicated, no black frame in the full crop
    assert crop_preview(color, mask, 16).shape == (16, 16, 3)


def test_augmentation_is_seeded():
    color, mask = _scene()
    a = prepare_input(color, mask, 6, 32, rng=np.random.default_rng((1, 2, 3)))
    b = prepare_input(color, mask, 6, 32, rng=np.random.default_rng((1, 2, 3)))
    c = prepare_input(color, mask, 6, 32, rng=np.random.default_rng((1, 2, 4)))
    assert np.array_equal(a, b) and not np.array_equal(a, c)


def test_bad_arguments():
    color, mask = _scene()
    with pytest.raises(ValueError, match="channels"):
        prepare_input(color, mask, 4)
    with pytest.raises(ValueError, match="mask is"):
        prepare_input(color, mask[:, :10])
    with pytest.raises(ValueError, match="empty"):
        prepare_input(color, np.zeros_like(mask))
