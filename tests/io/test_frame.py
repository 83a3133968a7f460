import numpy as np
import pytest

from specdepth.camera import Intrinsics
from specdepth.io import RGBDFrame

K = Intrinsics(4, 3, 5.0, 5.0, 1.5, 1.0)


def test_frame_checks_types_and_shapes():
    frame = RGBDFrame(np.zeros((3, 4, 3), np.uint8), np.zeros((3, 4), np.float32), K, 0.001, 0, 0.0)
    assert frame.depth.shape == frame.intrinsics.shape
    # colour keeps its own resolution when depth is not aligned to it
    RGBDFrame(np.zeros((6, 8, 3), np.uint8), np.zeros((3, 4), np.float32), K, 0.001, 1, 33.3)
    with pytest.raises(ValueError):
        RGBDFrame(np.zeros((3, 4, 3), np.uint8), np.zeros((3, 4), np.float64), K, 0.001, 0, 0.0)
    with pytest.raises(ValueError):
        RGBDFrame(np.zeros((3, 4), np.uint8), np.zeros((3, 4), np.float32), K, 0.001, 0, 0.0)
    with pytest.raises(ValueError):
        RGBDFrame(np.zeros((3, 4, 3), np.uint8), np.zeros((4, 4), np.float32), K, 0.001, 0, 0.0)
