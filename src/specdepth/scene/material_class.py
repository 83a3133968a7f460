"""Material classes of a scene's surfaces: the one definition of diffuse, specular and transparent.

``material_class.png`` (uint8 (H, W), one value per pixel) holds them; the sensor model and the
metrics split their figures by them. Pure Python and numpy: no Blender.
"""

from __future__ import annotations

import numpy as np

BACKGROUND = 0  # the table and the world behind it
DIFFUSE = 1
SPECULAR = 2
TRANSPARENT = 3
NAMES = {BACKGROUND: "background", DIFFUSE: "diffuse", SPECULAR: "specular", TRANSPARENT: "transparent"}

#: A surface is specular when it is metallic or glossy enough that the D435 sees the reflected
#: scene or loses its highlights (the sensor model's mirror and gloss ranges start there).
SPECULAR_MIN_METALLIC = 0.5
SPECULAR_MAX_ROUGHNESS = 0.35
#: A surface is transparent when most of the light it does not reflect passes through it.
TRANSPARENT_MIN_TRANSMISSION = 0.5


def material_class(material: dict) -> int:
    """The class (DIFFUSE, SPECULAR or TRANSPARENT) of one description material
    (``metallic``, ``roughness`` and, from generator version 6, ``transmission``)."""
    if float(material.get("transmission", 0.0)) >= TRANSPARENT_MIN_TRANSMISSION:
        return TRANSPARENT
    if float(material["metallic"]) >= SPECULAR_MIN_METALLIC or float(material["roughness"]) <= SPECULAR_MAX_ROUGHNESS:
        return SPECULAR
    return DIFFUSE


def class_table(scene: dict) -> np.ndarray:
    """uint8 (256,): the class of each instance id of ``scene`` (id 0, the table: BACKGROUND;
    ids without an object: BACKGROUND)."""
    table = np.full(256, BACKGROUND, np.uint8)
    for obj in scene.get("objects", ()):
        i = int(obj["pass_index"])
        if 0 < i < 256:
            table[i] = material_class(obj["material"])
    return table


def class_map(mask: np.ndarray, scene: dict) -> np.ndarray:
    """uint8 (H, W) classes from an instance mask (uint8 ids, 0 = table/background) and the
    scene description it was rendered from. In material mode the mask is binary (255 = the
    one object, pass_index 1)."""
    ids = np.asarray(mask)
    if scene.get("mode") == "material":
        ids = np.where(ids > 0, 1, 0)
    return class_table(scene)[ids.astype(np.intp)]
