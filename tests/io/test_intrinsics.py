import json

import pytest

from specdepth.camera import Intrinsics
from specdepth.errors import InputError
from specdepth.io.intrinsics import load_intrinsics


def test_reads_our_open3d_and_realsense_layouts(tmp_path):
    ours = {"width": 640, "height": 480, "fx": 600.0, "fy": 601.0, "cx": 320.5, "cy": 240.25}
    open3d = {"width": 640, "height": 480, "intrinsic_matrix": [600.0, 0, 0, 0, 601.0, 0, 320.5, 240.25, 1]}
    realsense = {"color_intrinsics": {"width": 640, "height": 480, "fx": 600.0, "fy": 601.0, "ppx": 320.5, "ppy": 240.25}}
    for i, layout in enumerate((ours, open3d, realsense)):
        path = tmp_path / f"k{i}.json"
        path.write_text(json.dumps(layout))
        assert load_intrinsics(path) == Intrinsics(640, 480, 600.0, 601.0, 320.5, 240.25)


@pytest.mark.parametrize("content", ["not json", json.dumps({"width": 640}), json.dumps([1, 2])])
def test_bad_intrinsics_name_the_file(tmp_path, content):
    path = tmp_path / "bad.json"
    path.write_text(content)
    with pytest.raises(InputError, match="bad.json"):
        load_intrinsics(path)


def test_missing_file_is_an_input_error(tmp_path):
    with pytest.raises(InputError, match="not found"):
        load_intrinsics(tmp_path / "nope.json")
