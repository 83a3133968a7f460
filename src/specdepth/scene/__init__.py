"""Synthetic scenes. This package's pure-Python half samples scene descriptions (a seed -> plain
JSON, :mod:`.sampling`, format in :mod:`.description`); the Blender half that builds and renders
them lives beside it and is the only code of ours that imports ``bpy``. Nothing imported here
needs Blender."""

from specdepth.scene.assets import HDRI_SUFFIXES, TEXTURE_SUFFIXES, scan_asset_folder
from specdepth.scene.description import load_description, save_description, validate_description
from specdepth.scene.presets import PRESET_NAMES, custom, preset
from specdepth.scene.sampling import sample_material_scene, sample_tabletop
from specdepth.scene.settings import SamplingSettings

__all__ = [
    "HDRI_SUFFIXES", "PRESET_NAMES", "SamplingSettings", "TEXTURE_SUFFIXES", "custom",
    "load_description", "preset", "sample_material_scene", "sample_tabletop", "save_description",
    "scan_asset_folder", "validate_description",
]
