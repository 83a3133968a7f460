"""The Blender layer: build a scene description in bpy (:mod:`.build`) and render it into a
sample folder (:mod:`.render`). Importing this package imports ``bpy`` (the ``[render]`` extra)."""

from specdepth.scene.blender.build import SceneHandles, build_scene
from specdepth.scene.blender.render import render_sample

__all__ = ["SceneHandles", "build_scene", "render_sample"]
