"""``specdepth show``: a contact sheet of a (here hand-written, Blender-free) dataset."""

from __future__ import annotations

import numpy as np
import pytest

from specdepth.cli.main import main
from specdepth.io import read_color, write_boundaries_png, write_color, write_depth_exr, write_normals_exr


def _fake_dataset(root, n=3, size=(24, 32)):
    rng = np.random.default_rng(0)
    h, w = size
    for i in range(n):
        d = root / f"{i:06d}"
        d.mkdir(parents=True)
        write_color(d / "color.png", rng.integers(0, 256, (h, w, 3), dtype=np.uint8))
        depth = rng.uniform(0.3, 1.0, (h, w)).astype(np.float32)
        depth[:3] = 0
        write_depth_exr(d / "depth.exr", depth)
        write_normals_exr(d / "normals.exr", np.tile(np.float32([0, 0, -1]), (h, w, 1)))
        write_color(d / "mask.png", (np.arange(w)[None, :] // 8 * np.ones((h, 1))).astype(np.uint8))
        write_boundaries_png(d / "boundary.png", (rng.random((h, w)) > 0.8).astype(np.float32))
        for name in ("camera.json", "scene.json"):  # a sample is complete or absent
            (d / name).write_text("{}\n")
    (root / ".000009.tmp-00ff00ff").mkdir()  # an unfinished render is not a sample
    return root


def test_sheet_rows_grow_with_n(tmp_path, capfd):
    ds = _fake_dataset(tmp_path / "ds")
    heights = []
    for n in (1, 3, 16):
        sheet = tmp_path / f"sheet{n}.png"
        assert main(["show", "--data", str(ds), "--count", str(n), "-o", str(sheet)]) == 0
        heights.append(read_color(sheet).shape[0])
        assert not [p for p in tmp_path.iterdir() if ".tmp-" in p.name]
    assert heights[0] < heights[1] == heights[2]  # 16 asked, 3 there
    assert heights[1] > 2.5 * heights[0] * 0.8
    assert "000000 .. 000002" in capfd.readouterr().err


@pytest.mark.parametrize("case", ["missing", "empty", "n0", "not_png"])
def test_bad_input_is_one_line_exit_2(tmp_path, capfd, case):
    ds = tmp_path / "ds"
    out = tmp_path / "sheet.png"
    args = ["show", "--data", str(ds), "-o", str(out)]
    if case == "empty":
        ds.mkdir()
    elif case in ("n0", "not_png"):
        _fake_dataset(ds, n=1)
        args = (args + ["--count", "0"]) if case == "n0" else ["show", "--data", str(ds), "-o", str(tmp_path / "sheet.jpg")]
    assert main(args) == 2
    lines = [line for line in capfd.readouterr().err.splitlines() if line.strip()]
    assert len(lines) == 1 and lines[0].startswith("specdepth: error: ")
    assert not out.exists()
