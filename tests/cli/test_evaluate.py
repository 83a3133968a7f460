"""``specdepth evaluate`` end to end with the shipped networks on one small analytic frame, its
resume, and bad input: exit code 2, one line on stderr, nothing written."""

from __future__ import annotations

import json

import pytest

from specdepth.cli.main import main
from specdepth.eval.datasets import write_analytic_sample
from specdepth.eval.runner import METHOD_KEYS
from specdepth.pipeline import DEFAULT_WEIGHTS
from specdepth.scene.analytic import make_tabletop_scene

WIDTH, HEIGHT, SEED = 212, 120, 79  # every object keeps some depth through the oracle's removal


@pytest.fixture(scope="module")
def dataset(tmp_path_factory):
    root = tmp_path_factory.mktemp("data") / "tiny"
    write_analytic_sample(root / "000000", make_tabletop_scene(WIDTH, HEIGHT, SEED))
    return root


def one_error_line(capfd) -> str:
    err = capfd.readouterr().err.strip().splitlines()
    assert len(err) == 1, err
    assert err[0].startswith("specdepth: error: ")
    return err[0]


def test_evaluate_runs_and_resumes(tmp_path, dataset, capfd):
    out = tmp_path / "report"
    assert main(["evaluate", "--data", str(dataset), "-o", str(out), "--figures", "1"]) == 0
    metrics = json.loads((out / "metrics.json").read_text())
    ds = metrics["datasets"]["tiny"]
    assert ds["frames"] == 1 and set(ds["metrics"]) == set(METHOD_KEYS)
    assert metrics["settings"]["guidance"]["name"] == DEFAULT_WEIGHTS.stem
    scene = make_tabletop_scene(WIDTH, HEIGHT, SEED)
    has_truth = scene.depth > 0
    assert ds["metrics"]["raw"]["all"]["coverage"] == pytest.approx((scene.raw_depth[has_truth] > 0).mean(), abs=1e-5)
    for key in METHOD_KEYS:
        rmse = ds["metrics"][key]["all"]["rmse"]
        assert rmse is not None and 0 < rmse < 0.5, (key, rmse)
    # the oracle has the true guidance: it beats Telea on the objects whatever the networks do
    assert ds["metrics"]["oracle"]["objects"]["rmse"] < ds["metrics"]["telea"]["objects"]["rmse"]
    assert ds["timings"]["networks"] > 0
    assert "specdepth evaluate --data" in (out / "report.md").read_text()
    assert sorted(p.name for p in (out / "figures").iterdir()) == ["tiny-000000-comparison.png",
                                                                   "tiny-000000-errors.png"]
    capfd.readouterr()
    cache = out / "frames" / "tiny" / "000000.json"
    stamp = cache.stat().st_mtime_ns
    assert main(["evaluate", "--data", str(dataset), "-o", str(out), "--figures", "1"]) == 0
    assert cache.stat().st_mtime_ns == stamp  # read, not recomputed
    assert json.loads((out / "metrics.json").read_text())["datasets"] == metrics["datasets"]


@pytest.mark.parametrize("argv, message", [
    (["evaluate"], "nothing to evaluate"),
    (["evaluate", "--data", "{missing}"], "folder not found"),
    (["evaluate", "--data", "{data}", "--count", "0"], "--count must be at least 1"),
    (["evaluate", "--real", "transcg", "{data}"], "unknown kind"),
    (["evaluate", "--real", "cleargrasp", "{data}"], "camera_intrinsics.yaml"),
    (["evaluate", "--data", "{data}", "--weights", "{missing}"], "missing"),
    (["evaluate", "--data", "{data}", "--boundary-threshold", "2"], "boundary_threshold"),
])
def test_bad_input(tmp_path, dataset, capfd, argv, message):
    out = tmp_path / "report"
    argv = [a.format(missing=tmp_path / "nope", data=dataset) for a in argv] + ["-o", str(out)]
    assert main(argv) == 2
    assert message in one_error_line(capfd)
    assert not out.exists()


def test_output_is_a_file(tmp_path, dataset, capfd):
    out = tmp_path / "report"
    out.write_text("")
    assert main(["evaluate", "--data", str(dataset), "-o", str(out)]) == 2
    assert "is a file" in one_error_line(capfd)


def test_sample_without_raw_depth(tmp_path, capfd):
    root = tmp_path / "data"
    write_analytic_sample(root / "000000", make_tabletop_scene(64, 48, 1))
    (root / "000000" / "raw_depth.png").unlink()
    assert main(["evaluate", "--data", str(root), "-o", str(tmp_path / "r")]) == 2
    assert "raw_depth.png" in one_error_line(capfd)
    assert not (tmp_path / "r").exists()
