"""network_examples_figure: the sheet of example predictions and the angle errors it reports."""

from __future__ import annotations

import numpy as np
import pytest

from specdepth.io import read_color
from specdepth.viz.network_examples import ExampleRow, network_examples_figure

H, W = 32, 48


def _row(name: str, tilt_deg: float) -> ExampleRow:
    truth = np.zeros((H, W, 3), np.float32)
    truth[..., 2] = -1.0  # facing the camera
    t = np.radians(tilt_deg)
    pred = np.zeros_like(truth)
    pred[..., 0], pred[..., 2] = np.sin(t), -np.cos(t)
    boundary = np.zeros((H, W), bool)
    boundary[:, W // 2] = True
    color = np.random.default_rng(0).integers(0, 256, (H, W, 3), dtype=np.uint8)
    return ExampleRow(name, color, truth, pred, boundary, boundary.astype(np.float32) * 0.8)


def test_sheet_reports_each_rows_mean_angle(tmp_path):
    path = tmp_path / "sheet.png"
    means = network_examples_figure(path, [_row("a", 10.0), _row("b", 30.0)], title="two rows")
    assert means == pytest.approx([10.0, 30.0], abs=1e-3)
    image = read_color(path)
    assert image.shape[1] > image.shape[0] and image.std() > 10


def test_rows_without_truth_draw_and_give_nan(tmp_path):
    row = _row("c", 5.0)
    row.true_normals = None
    row.true_boundary = None
    (mean,) = network_examples_figure(tmp_path / "sheet.png", [row])
    assert np.isnan(mean) and (tmp_path / "sheet.png").is_file()
    with pytest.raises(ValueError):
        network_examples_figure(tmp_path / "empty.png", [])
