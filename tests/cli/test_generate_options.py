"""``specdepth generate`` options of the tabletop scenes reach the scene descriptions."""

from specdepth.cli.generate import settings_from_args
from specdepth.cli.main import build_parser
from specdepth.scene import sample_tabletop
from specdepth.truth import TRANSPARENT, material_class


def _settings(*extra):
    return settings_from_args(build_parser().parse_args(["generate", "-o", "out", "--count", "4", *extra]))


def test_the_colour_stream_is_on_unless_clean_color():
    assert _settings().color_stream is True
    assert sample_tabletop(1, 0, _settings())["render"]["color_stream"]["jpeg_probability"] == 0.5
    assert _settings("--clean-color").color_stream is False
    assert sample_tabletop(1, 0, _settings("--clean-color"))["render"]["color_stream"] is None


def test_transparent_fraction_reaches_the_objects():
    for fraction, expected in (("0", False), ("1", True)):
        objects = [o for i in range(10) for o in sample_tabletop(1, i, _settings("--transparent-fraction", fraction))["objects"]]
        assert all((material_class(o["material"]) == TRANSPARENT) is expected for o in objects)
