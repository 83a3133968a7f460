import json

import numpy as np
import pytest

from specdepth.camera import Intrinsics, load_intrinsics
from specdepth.errors import InputError


def test_reads_our_open3d_and_realsense_layouts(tmp_path):
    ours = {"width": 640, "height": 480, "fx": 600.0, "fy": 601.0, "cx": 320.5, "cy": 240.25}
    open3d = {"width": 640, "height": 480, "intrinsic_matrix": [600.0, 0, 0, 0, 601.0, 0, 320.5, 240.25, 1]}
    realsense = {"color_intrinsics": {"width": 640, "height": 480, "fx": 600.0, "fy": 601.0, "ppx": 320.5, "ppy": 240.25}}
    for i, layout in enumerate((ours, open3d, realsense)):
        path = tmp_path / f"k{i}.json"
        path.write_text(json.dumps(layout))
        assert load_intrinsics(path) == Intrinsics(640, 480, 600.0, 601.0, 320.5, 240.25)


def test_scaling_keeps_pixel_centres_consistent():
    k = Intrinsics(1280, 720, 921.0, 921.0, 642.0, 359.0)
    half = k.scaled(640, 360)
    assert half.fx == pytest.approx(460.5)
    # the image centre (edge-to-edge) stays the image centre
    assert (k.cx + 0.5) / k.width == pytest.approx((half.cx + 0.5) / half.width)
    back = half.scaled(1280, 720)
    assert back.cx == pytest.approx(k.cx) and back.cy == pytest.approx(k.cy)


def test_rays_backproject_the_principal_point_to_the_optical_axis():
    k = Intrinsics(5, 3, 10.0, 10.0, 2.0, 1.0)
    rays = k.rays()
    assert rays.shape == (3, 5, 3)
    np.testing.assert_allclose(rays[1, 2], [0.0, 0.0, 1.0])
    np.testing.assert_allclose(rays[0, 4], [0.2, -0.1, 1.0])


@pytest.mark.parametrize("content", ["not json", json.dumps({"width": 640}), json.dumps([1, 2])])
def test_bad_intrinsics_name_the_file(tmp_path, content):
    path = tmp_path / "bad.json"
    path.write_text(content)
    with pytest.raises(InputError, match="bad.json"):
        load_intrinsics(path)


def test_missing_file_is_an_input_error(tmp_path):
    with pytest.raises(InputError, match="not found"):
        load_intrinsics(tmp_path / "nope.json")
