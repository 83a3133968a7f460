"""comparison_figure: one PNG, written atomically, panels on one colour scale."""

from __future__ import annotations

import matplotlib.figure
import numpy as np
import pytest

from specdepth.io import read_color
from specdepth.viz import comparison_figure, depth_range

H, W = 24, 40


@pytest.fixture
def panels():
    rng = np.random.default_rng(1)
    raw = rng.uniform(0.5, 1.0, (H, W)).astype(np.float32)
    raw[:5, :8] = 0.0
    completed = np.where(raw > 0, raw, 0.75).astype(np.float32)
    return [("raw", raw), ("completed", completed)]


@pytest.fixture
def color():
    return np.random.default_rng(2).integers(0, 256, (H, W, 3), dtype=np.uint8)


def test_writes_a_png_and_returns_the_shared_range(tmp_path, color, panels):
    path = tmp_path / "figure.png"
    near, far = comparison_figure(path, color, panels)
    assert (near, far) == depth_range(*(d for _, d in panels))
    assert [p.name for p in tmp_path.iterdir()] == ["figure.png"]  # no temporary file left
    image = read_color(path)
    assert image.shape[1] > 2 * image.shape[0]  # three panels side by side
    assert image.std() > 10


def test_given_range_is_used_and_returned(tmp_path, panels):
    assert comparison_figure(tmp_path / "f.png", None, panels, title="t", near_far=(0.2, 3.0)) == (0.2, 3.0)
    assert (tmp_path / "f.png").is_file()


def test_more_panels_make_a_wider_figure(tmp_path, color, panels):
    comparison_figure(tmp_path / "two.png", None, panels[:1])
    comparison_figure(tmp_path / "four.png", color, panels + [("truth", panels[1][1])])
    two, four = read_color(tmp_path / "two.png"), read_color(tmp_path / "four.png")
    assert two.shape[0] == four.shape[0] and four.shape[1] > 3 * two.shape[1]


def test_failed_save_leaves_nothing_behind(tmp_path, panels, monkeypatch):
    (tmp_path / "figure.png").write_bytes(b"old figure")

    def broken_savefig(self, fname, **kwargs):
        with open(fname, "wb") as f:
            f.write(b"half a PNG")
        raise OSError("disk full")

    monkeypatch.setattr(matplotlib.figure.Figure, "savefig", broken_savefig)
    with pytest.raises(OSError, match="disk full"):
        comparison_figure(tmp_path / "figure.png", None, panels)
    assert [p.name for p in tmp_path.iterdir()] == ["figure.png"]
    assert (tmp_path / "figure.png").read_bytes() == b"old figure"
