"""The dataset folder (Blender-free): dataset.json, refusals, missing indices, temporaries, lock."""

from __future__ import annotations

import json

import pytest

from specdepth.errors import InputError
from specdepth.scene import SamplingSettings, custom
from specdepth.scene.dataset import (DATASET_FILE, dataset_settings, missing_indices, open_dataset, present_indices,
                                     stale_temporaries)
from specdepth.scene.sampling import GENERATOR_VERSION

SETTINGS = dataset_settings("depth", 3, SamplingSettings(camera=custom(32, 24, 40.0), render_samples=2))


def test_create_writes_manifest_and_counts(tmp_path):
    out = tmp_path / "ds"
    with open_dataset(out, SETTINGS, count=4) as ds:
        assert ds.missing() == [0, 1, 2, 3]
        (out / "000002").mkdir()
        ds.write_manifest()
    meta = json.loads((out / DATASET_FILE).read_text())
    assert meta["generator_version"] == GENERATOR_VERSION and meta["format"] == "specdepth.dataset/1"
    assert (meta["count"], meta["complete"], meta["mixed"]) == (4, 1, False)
    assert meta["settings"]["resolution"] == [32, 24] and meta["settings"]["seed"] == 3
    assert missing_indices(out, 4) == [0, 1, 3] and present_indices(out) == [2]
    # a larger count extends the dataset; a smaller one keeps the larger
    with open_dataset(out, SETTINGS, count=6) as ds:
        assert ds.count == 6 and ds.missing() == [0, 1, 3, 4, 5]
    with open_dataset(out, SETTINGS, count=2) as ds:
        assert ds.count == 6


def test_mismatch_names_the_keys_and_force_marks_mixed(tmp_path):
    out = tmp_path / "ds"
    open_dataset(out, SETTINGS, count=2).close()
    before = (out / DATASET_FILE).read_bytes()
    other = SETTINGS | {"seed": 4, "render_samples": 8}
    with pytest.raises(InputError) as err:
        open_dataset(out, other, count=2)
    msg = str(err.value)
    assert "\n" not in msg and "render_samples 2 there vs 8 now" in msg and "seed 3 there vs 4 now" in msg
    assert (out / DATASET_FILE).read_bytes() == before
    with open_dataset(out, other, force=True, count=2):
        pass
    meta = json.loads((out / DATASET_FILE).read_text())
    assert meta["mixed"] is True and meta["settings"]["seed"] == 4


def test_other_generator_version_refused(tmp_path):
    out = tmp_path / "ds"
    open_dataset(out, SETTINGS, count=2).close()
    meta = json.loads((out / DATASET_FILE).read_text()) | {"generator_version": "specdepth.scene.sampling/0"}
    (out / DATASET_FILE).write_text(json.dumps(meta))
    with pytest.raises(InputError, match="made by generator 'specdepth.scene.sampling/0'"):
        open_dataset(out, SETTINGS, count=2)


@pytest.mark.parametrize("count", [0, -1, 10**6 + 1])
def test_bad_count(tmp_path, count):
    with pytest.raises(InputError, match="--count"):
        open_dataset(tmp_path / "ds", SETTINGS, count=count)
    assert not (tmp_path / "ds").exists()


def test_file_broken_json_and_foreign_folder_refused(tmp_path):
    f = tmp_path / "file"
    f.write_text("x")
    with pytest.raises(InputError, match="is a file"):
        open_dataset(f, SETTINGS, count=1)
    broken = tmp_path / "broken"
    broken.mkdir()
    (broken / DATASET_FILE).write_text("{nope")
    with pytest.raises(InputError, match="not readable"):
        open_dataset(broken, SETTINGS, count=1)
    foreign = tmp_path / "foreign"
    foreign.mkdir()
    (foreign / "photo.jpg").write_bytes(b"")
    with pytest.raises(InputError, match="not empty"):
        open_dataset(foreign, SETTINGS, count=1)


def test_temporaries_ignored_then_removed_and_lock(tmp_path):
    out = tmp_path / "ds"
    out.mkdir()
    (out / ".000001.tmp-1a2b3c4d").mkdir()
    (out / ".dataset.json.tmp-deadbeef.json").write_text("{")
    assert missing_indices(out, 2) == [0, 1] and len(stale_temporaries(out)) == 2
    with open_dataset(out, SETTINGS, count=2):
        assert stale_temporaries(out) == []
        with pytest.raises(InputError, match="another specdepth generate"):
            open_dataset(out, SETTINGS, count=2)
    open_dataset(out, SETTINGS, count=2).close()  # the lock went with the first
