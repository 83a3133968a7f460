"""User asset folders (textures, HDRIs): scanned once, before sampling, into sorted file lists."""

from __future__ import annotations

from pathlib import Path

from specdepth.errors import InputError

TEXTURE_SUFFIXES = (".png", ".jpg", ".jpeg", ".tif", ".tiff", ".exr")
HDRI_SUFFIXES = (".hdr", ".exr")


def scan_asset_folder(path: str | Path, suffixes: tuple[str, ...] | list[str]) -> list[str]:
    """Absolute paths of the files directly in ``path`` whose suffix is in ``suffixes``
    (case-insensitive), sorted by name so that a seed picks the same file on any machine.

    Raises InputError (one line naming the folder) when the folder is missing, is not a
    folder, cannot be read, or holds no such file.
    """
    folder = Path(path)
    wanted = {s.lower() if s.startswith(".") else "." + s.lower() for s in suffixes}
    listing = ", ".join(sorted(wanted))
    if not folder.exists():
        raise InputError(f"{folder}: folder not found; pass a folder of {listing} files")
    if not folder.is_dir():
        raise InputError(f"{folder}: not a folder; pass a folder of {listing} files")
    try:
        files = [p for p in folder.iterdir() if p.is_file() and p.suffix.lower() in wanted]
    except OSError as err:
        raise InputError(f"{folder}: cannot read folder ({err.strerror or err})") from None
    if not files:
        raise InputError(f"{folder}: no {listing} files in this folder")
    return sorted(str(p.resolve()) for p in files)
