"""``specdepth generate`` options for the thesis's second material experiment: --no-metallic and
--point-light-probability reach the sampling settings (and so every scene description)."""

import pytest

from specdepth.cli.generate import settings_from_args
from specdepth.cli.main import build_parser, main
from specdepth.scene.sampling import sample_material_scene


def _settings(*extra):
    args = build_parser().parse_args(["generate", "-o", "out", "--mode", "material", "--count", "4", *extra])
    return settings_from_args(args)


def test_defaults_keep_metallic_and_half_the_point_lights():
    s = _settings()
    assert s.material_metallic is True and s.point_light_probability == 0.5


def test_second_experiment_settings_reach_the_scenes():
    s = _settings("--no-metallic", "--point-light-probability", "1")
    assert s.material_metallic is False and s.point_light_probability == 1.0
    scenes = [sample_material_scene(3, i, s) for i in range(6)]
    assert all(d["objects"][0]["material"]["metallic"] == 0.0 for d in scenes)
    assert all(len(d["lights"]) == 1 and d["lights"][0]["type"] == "point" for d in scenes)
    none = [sample_material_scene(3, i, _settings("--point-light-probability", "0")) for i in range(6)]
    assert all(not d["lights"] for d in none)
    assert any(d["objects"][0]["material"]["metallic"] > 0 for d in none)


@pytest.mark.parametrize("p", ["-0.1", "1.5"])
def test_bad_probability_is_one_line_exit_2(p, tmp_path, capsys):
    rc = main(["generate", "-o", str(tmp_path / "d"), "--mode", "material", "--count", "1", "--point-light-probability", p])
    err = capsys.readouterr().err.strip().splitlines()
    assert rc == 2 and len(err) == 1 and "point-light-probability" in err[0]
    assert not (tmp_path / "d").exists()


def test_material_options_refused_in_depth_mode(tmp_path, capsys):
    rc = main(["generate", "-o", str(tmp_path / "d"), "--count", "1", "--no-metallic"])
    err = capsys.readouterr().err.strip().splitlines()
    assert rc == 2 and len(err) == 1 and "--mode material" in err[0]
