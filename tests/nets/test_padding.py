import numpy as np
import pytest

from specdepth.nets.padding import pad_amounts, pad_to_multiple, unpad


@pytest.mark.parametrize("h,w", [(37, 53), (1, 5), (64, 64), (240, 424), (33, 31)])
def test_pad_then_unpad_is_identity(h, w):
    image = np.random.default_rng(0).random((h, w, 3)).astype(np.float32)
    padded, pads = pad_to_multiple(image, 32)
    assert padded.shape[0] % 32 == 0 and padded.shape[1] % 32 == 0
    assert padded.shape[0] - h < 32 and padded.shape[1] - w < 32
    assert np.array_equal(unpad(padded, pads), image)
    chw = np.ascontiguousarray(padded.transpose(2, 0, 1))[None]
    assert np.array_equal(unpad(chw, pads, channels_first=True)[0].transpose(1, 2, 0), image)


def test_reflection_and_split():
    assert pad_amounts(37, 53, 32) == (13, 14, 5, 6)
    image = np.arange(5 * 6, dtype=np.float32).reshape(5, 6)
    padded, (top, bottom, left, right) = pad_to_multiple(image, 4)
    assert (top, bottom, left, right) == (1, 2, 1, 1)
    assert padded[0, 1] == image[1, 0]  # reflected without repeating the border row/column
    assert padded[top, 0] == image[0, 1]
    assert padded[-1, left] == image[-3, 0]
    same, pads = pad_to_multiple(np.zeros((64, 32)), 32)
    assert pads == (0, 0, 0, 0) and same.shape == (64, 32)
    with pytest.raises(ValueError, match="empty"):
        pad_amounts(0, 5, 32)
