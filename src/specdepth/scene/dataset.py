"""A dataset folder of rendered samples (``specdepth generate``), Blender-free.

Layout: ``OUT/<6-digit index>/`` per sample (:func:`specdepth.scene.blender.render_sample`
renders into ``OUT/.<index>.tmp-<hex>`` and renames it when complete, so a sample folder exists
complete or not at all), plus ``OUT/dataset.json``: ``format`` ("specdepth.dataset/1"),
``generator_version`` (the scene sampler's), ``specdepth_version`` (informative, not compared),
``settings`` (SamplingSettings.to_dict() + mode, seed, camera_preset, resolution), ``count``
(the largest count asked for so far), ``complete`` (sample folders present among indices
0 .. count-1) and ``mixed`` (true once ``force`` wrote into a folder of other settings).

Sample ``i`` depends only on (seed, i, settings): any subset can be (re)rendered in any order and
a larger count extends a dataset. A folder of another generator version or other settings is
refused (one-line :class:`InputError` naming the differing keys) unless ``force``. While open for
writing a dataset holds an exclusive lock (``OUT/.generate.lock``), so two runs never write into
one folder; opening removes the temporary folders a killed run left behind.
"""

from __future__ import annotations

import json
import os
import re
import shutil
from dataclasses import dataclass, field
from pathlib import Path

from specdepth import __version__
from specdepth.errors import InputError
from specdepth.io.jsonfile import write_json
from specdepth.scene.sampling import GENERATOR_VERSION
from specdepth.scene.settings import SamplingSettings

try:  # POSIX; elsewhere the lock is skipped
    import fcntl
except ImportError:  # pragma: no cover
    fcntl = None

DATASET_FORMAT = "specdepth.dataset/1"
DATASET_FILE = "dataset.json"
LOCK_FILE = ".generate.lock"
INDEX_DIGITS = 6
MAX_COUNT = 10**INDEX_DIGITS
MODES = ("depth", "material")  # CLI names; "depth" = the tabletop scenes
SAMPLER_MODES = {"depth": "tabletop", "material": "material"}  # -> specdepth.scene.sampling.SAMPLERS
_SAMPLE_RE = re.compile(rf"^\d{{{INDEX_DIGITS}}}$")
# render_sample's temporary folders and atomic_write's temporary files
_TEMP_RE = re.compile(rf"^\.(\d{{{INDEX_DIGITS}}}\.tmp-[0-9a-f]+|{re.escape(DATASET_FILE)}\.tmp-[0-9a-f]+\.json)$")


def sample_name(index: int) -> str:
    return f"{index:0{INDEX_DIGITS}d}"


def sample_dir(out: str | Path, index: int) -> Path:
    return Path(out) / sample_name(index)


def dataset_settings(mode: str, seed: int, settings: SamplingSettings) -> dict:
    """The settings a dataset is identified by (everything that changes what is rendered)."""
    if mode not in MODES:
        raise InputError(f"mode must be one of {', '.join(MODES)}, got {mode!r}")
    k = settings.intrinsics()
    return settings.to_dict() | {"mode": mode, "seed": int(seed), "camera_preset": settings.preset_name(),
                                 "resolution": [k.width, k.height]}


def present_indices(out: str | Path, count: int | None = None) -> list[int]:
    """Sorted indices (below ``count`` when given) whose sample folder exists. Temporary folders
    of unfinished renders are not samples and are ignored."""
    out = Path(out)
    try:
        names = os.listdir(out)
    except FileNotFoundError:
        return []
    found = sorted(int(n) for n in names if _SAMPLE_RE.match(n) and (out / n).is_dir())
    return found if count is None else [i for i in found if i < count]


def sample_folders(root: str | Path, limit: int | None = None, made_by: str = "specdepth generate") -> list[Path]:
    """The sample folders of dataset ``root`` in index order (the first ``limit``); InputError
    when ``root`` is not a folder or holds none. ``made_by`` is the command the messages suggest."""
    root = Path(root)
    if not root.is_dir():
        raise InputError(f"{root}: {'not a folder' if root.exists() else 'folder not found'}; pass a dataset folder "
                         f"made by {made_by}")
    folders = [sample_dir(root, i) for i in present_indices(root)]
    if limit is not None:
        folders = folders[:limit]
    if not folders:
        raise InputError(f"{root}: no sample folders (000000, 000001, ...); make some with {made_by}")
    return folders


def missing_indices(out: str | Path, count: int) -> list[int]:
    """Indices in 0 .. count-1 whose ``OUT/<6-digit index>`` folder is absent, ascending."""
    present = set(present_indices(out, count))
    return [i for i in range(count) if i not in present]


def stale_temporaries(out: str | Path) -> list[Path]:
    """Temporary folders/files that an interrupted run left in ``out``."""
    out = Path(out)
    try:
        return sorted(out / n for n in os.listdir(out) if _TEMP_RE.match(n))
    except FileNotFoundError:
        return []


def read_dataset(out: str | Path) -> dict | None:
    """The parsed ``dataset.json`` of ``out``, or None when there is none."""
    path = Path(out) / DATASET_FILE
    if not path.exists():
        return None
    try:
        data = json.loads(path.read_text())
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as err:
        raise InputError(f"{path}: not readable as a specdepth dataset.json ({err}); "
                         "choose another output folder") from None
    if not isinstance(data, dict) or not isinstance(data.get("settings"), dict):
        raise InputError(f"{path}: not a specdepth dataset.json (no settings); choose another output folder")
    return data


def _short(value, limit: int = 40) -> str:
    text = json.dumps(value)
    return text if len(text) <= limit else text[: limit - 3] + "..."


def settings_differences(old: dict, new: dict) -> list[str]:
    """Sorted keys whose values differ (or exist on one side only)."""
    return sorted(k for k in set(old) | set(new) if old.get(k, "<absent>") != new.get(k, "<absent>"))


def _mismatch(path: Path, old: dict, new: dict) -> str | None:
    if old.get("format") != DATASET_FORMAT:
        return f"dataset format {old.get('format')!r}, this is {DATASET_FORMAT!r}"
    if old.get("generator_version") != GENERATOR_VERSION:
        return f"made by generator {old.get('generator_version')!r}, this is {GENERATOR_VERSION!r}"
    keys = settings_differences(old["settings"], new)
    if keys:
        shown = ", ".join(f"{k} {_short(old['settings'].get(k))} there vs {_short(new.get(k))} now" for k in keys[:4])
        more = f" (+{len(keys) - 4} more)" if len(keys) > 4 else ""
        return f"made with other settings: {shown}{more}"
    return None


@dataclass
class Dataset:
    """A dataset folder open for writing (holds the lock until :meth:`close`)."""

    path: Path
    manifest: dict
    _lock_fd: int | None = field(default=None, repr=False)

    @property
    def count(self) -> int:
        return int(self.manifest["count"])

    def missing(self) -> list[int]:
        return missing_indices(self.path, self.count)

    def write_manifest(self) -> dict:
        """Recount the complete samples and write dataset.json atomically."""
        self.manifest["complete"] = len(present_indices(self.path, self.count))
        write_json(self.path / DATASET_FILE, self.manifest)
        return self.manifest

    def close(self) -> None:
        if self._lock_fd is not None:
            os.close(self._lock_fd)  # releases the flock
            self._lock_fd = None

    def __enter__(self) -> Dataset:
        return self

    def __exit__(self, *exc) -> None:
        self.close()


def _lock(out: Path) -> int | None:
    if fcntl is None:  # pragma: no cover
        return None
    fd = os.open(out / LOCK_FILE, os.O_RDWR | os.O_CREAT, 0o666)
    try:
        fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except OSError:
        os.close(fd)
        raise InputError(f"{out}: another specdepth generate is writing into this folder; wait for it "
                         "or choose another folder") from None
    return fd


def open_dataset(out: str | Path, settings: dict, force: bool = False, count: int | None = None) -> Dataset:
    """Create the dataset folder ``out`` or check the one there, lock it, remove temporaries of
    interrupted runs and write dataset.json. ``settings`` is :func:`dataset_settings`' dict.

    ``count`` (> 0) is the number of samples asked for; an existing dataset keeps the larger of
    its count and this one (None: keep its count). Refuses, with one-line InputErrors and
    without touching anything: ``out`` being a file, a non-empty folder that is not a dataset,
    a dataset of another format, generator version or settings (unless ``force``)."""
    out = Path(out)
    if count is not None and (isinstance(count, bool) or not isinstance(count, int) or count <= 0):
        raise InputError(f"--count must be a positive integer, got {count}")
    if count is not None and count > MAX_COUNT:
        raise InputError(f"--count must be at most {MAX_COUNT} (sample folders have {INDEX_DIGITS} digits), got {count}")
    if out.exists() and not out.is_dir():
        raise InputError(f"{out}: the output path is a file; pass a folder for the dataset")
    old = read_dataset(out) if out.is_dir() else None
    if old is None and out.is_dir():
        others = [n for n in os.listdir(out) if n != LOCK_FILE and not _TEMP_RE.match(n)]
        if others and not force:
            raise InputError(f"{out}: folder is not empty and holds no {DATASET_FILE} ({len(others)} entries, e.g. "
                             f"{sorted(others)[0]!r}); choose a new or empty folder, or pass --force")
    if old is not None and not force:
        problem = _mismatch(out, old, settings)
        if problem:
            raise InputError(f"{out}: {problem}; pass --force to mix them, or choose another folder")
    if old is None and count is None:
        raise InputError(f"{out}: no dataset here; give a count to create one")
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as err:
        raise InputError(f"{out}: cannot create the output folder ({err.strerror})") from None
    fd = _lock(out)
    try:
        for stale in stale_temporaries(out):
            shutil.rmtree(stale, ignore_errors=True) if stale.is_dir() else stale.unlink(missing_ok=True)
        mixed = bool(old and (old.get("mixed") or _mismatch(out, old, settings)))
        old_count = int(old.get("count", 0)) if old else 0
        manifest = {"format": DATASET_FORMAT, "generator_version": GENERATOR_VERSION,
                    "specdepth_version": __version__, "settings": settings,
                    "count": max(old_count, count or 0), "complete": 0, "mixed": mixed}
        ds = Dataset(out, manifest, fd)
        ds.write_manifest()
    except BaseException:
        if fd is not None:
            os.close(fd)
        raise
    return ds
