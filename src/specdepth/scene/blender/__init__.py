"""The Blender layer: build a scene description in bpy (:mod:`.build`) and render it into a
sample folder (:mod:`.render`; the D435's IR pair: :mod:`.ir`; the Cycles settings and pass I/O
both share: :mod:`.cycles`). Importing this package imports ``bpy`` (the ``[render]`` extra)."""

from specdepth.scene.blender.build import SceneHandles, build_scene
from specdepth.scene.blender.render import render_sample

__all__ = ["SceneHandles", "build_scene", "render_sample"]
