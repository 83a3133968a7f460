"""Preview renders of an estimated material (thesis Fig. 44): Blender Cycles, neutral light.

:func:`render_previews` renders the material on a sphere and on the object's rough shape class
(:mod:`specdepth.material.shape`), each alone on a light-grey floor under a neutral environment:
a uniform grey world (linear 0.5) and two white area lights (a key light up-left of the camera
and a weaker fill), so roughness shows as the size of the highlight and metallic as the colour
of the reflections. The only module of :mod:`specdepth.material` that imports Blender (``bpy``,
the ``[render]`` extra); the scene goes through the same description format and Blender layer as
the generator (:mod:`specdepth.scene.blender`).

:func:`preview_sheet` puts the input crop beside the renders.
"""

from __future__ import annotations

import math
import os
import tempfile
from contextlib import contextmanager
from pathlib import Path

import numpy as np

from specdepth.errors import InputError

PREVIEW_SIZE = 192
PREVIEW_SAMPLES = 32
OBJECT_SIZE_M = 0.1
ELEVATION_DEG = 28.0
FOV_DEG = 30.0


def require_blender() -> None:
    from specdepth.extras import require_extra

    require_extra("render", "the preview render", instead="pass --no-preview")


def _shape_params(shape: str) -> dict:
    from specdepth.scene.catalog import SHAPES, Float

    return {k: (v.lo + v.hi) / 2 if isinstance(v, Float) else v.options[0] for k, v in SHAPES[shape].params.items()}


def preview_description(material: dict, shape: str = "uv_sphere", size: int = PREVIEW_SIZE,
                        samples: int = PREVIEW_SAMPLES, seed: int = 0) -> dict:
    """A scene description (the generator's format) of one object of ``shape`` with
    ``material`` ({"base_color": linear [r, g, b], "metallic", "roughness"}) on a grey floor."""
    from specdepth.scene import SamplingSettings, custom
    from specdepth.scene.catalog import SHAPES
    from specdepth.scene.sampling import sample_material_scene

    if shape not in SHAPES:
        raise InputError(f"unknown preview shape {shape!r}; one of {', '.join(SHAPES)}")
    cam = custom(size, size, FOV_DEG)
    base = sample_material_scene(seed, 0, SamplingSettings(camera=cam, render_samples=samples, denoise=True,
                                                           point_light_probability=0.0))
    dims = [OBJECT_SIZE_M * d for d in SHAPES[shape].base_dims]
    centre = [0.0, 0.0, dims[2] / 2]
    radius = 0.5 * math.sqrt(sum(d * d for d in dims))  # bounding sphere
    distance = 1.25 * radius / math.tan(math.radians(FOV_DEG) / 2)
    el, az = math.radians(ELEVATION_DEG), math.radians(-60.0)
    position = [distance * math.cos(el) * math.cos(az), distance * math.cos(el) * math.sin(az),
                centre[2] + distance * math.sin(el)]
    plain = {"kind": "plain", "scale": 1.0, "params": {}}
    obj = {"shape": shape, "dimensions": dims, "shape_params": _shape_params(shape),
           "material": {"finish": "any", "base_color": [float(c) for c in material["base_color"]],
                        "metallic": float(material["metallic"]), "roughness": float(material["roughness"]),
                        "texture": plain},
           "pass_index": 1, "position": centre, "rotation_quat_wxyz": [math.cos(math.radians(-20)), 0.0, 0.0,
                                                                      math.sin(math.radians(-20))], "dynamic": False}
    key_az, fill_az = az + math.radians(50), az - math.radians(70)
    lights = [{"type": "area", "position": [1.2 * math.cos(key_az), 1.2 * math.sin(key_az), 1.2], "size_m": 0.6,
               "color": [1.0, 1.0, 1.0], "look_at": centre, "power_w": 25.0},
              {"type": "area", "position": [1.5 * math.cos(fill_az), 1.5 * math.sin(fill_az), 0.6], "size_m": 1.0,
               "color": [1.0, 1.0, 1.0], "look_at": centre, "power_w": 8.0}]
    return base | {
        "camera": base["camera"] | {"position": position, "look_at": centre},
        "table": {"size_m": [4.0, 4.0], "z": 0.0, "rotation_deg": 0.0,
                  "material": {"finish": "rough", "base_color": [0.5, 0.5, 0.5], "metallic": 0.0, "roughness": 0.8,
                               "texture": plain}},
        "environment": {"kind": "studio", "rotation_deg": 0.0, "strength": 0.6,
                        "params": {"background_color": [0.5, 0.5, 0.5], "lights": lights}},
        "objects": [obj], "lights": [],
    }


@contextmanager
def _quiet():
    """Blender prints a line per render tile to fd 1/2: send them to /dev/null meanwhile."""
    import sys

    sys.stdout.flush()
    sys.stderr.flush()
    saved = os.dup(1), os.dup(2)
    devnull = os.open(os.devnull, os.O_WRONLY)
    try:
        os.dup2(devnull, 1)
        os.dup2(devnull, 2)
        yield
    finally:
        os.dup2(saved[0], 1)
        os.dup2(saved[1], 2)
        for fd in (*saved, devnull):
            os.close(fd)


def render_description(description: dict) -> tuple[np.ndarray, np.ndarray]:
    """(uint8 (H, W, 3) sRGB colour, bool (H, W) object mask) of a description, rendered with the
    generator's Cycles settings (:func:`specdepth.scene.blender.render.render_passes`)."""
    require_blender()
    from specdepth.colorspace import linear_to_srgb8
    from specdepth.scene.blender.render import render_passes

    with tempfile.TemporaryDirectory(prefix="specdepth-preview-") as work, _quiet():
        _, passes = render_passes(description, Path(work))
    rgb = linear_to_srgb8(passes["rgb"])
    return rgb, np.round(passes["index"]) == 1


def render_previews(material: dict, shape: str, size: int = PREVIEW_SIZE, samples: int = PREVIEW_SAMPLES) -> dict:
    """{"sphere": uint8 (size, size, 3), shape: uint8 (size, size, 3)} (one image when ``shape``
    is the sphere)."""
    out = {"uv_sphere": render_description(preview_description(material, "uv_sphere", size, samples))[0]}
    if shape != "uv_sphere":
        out[shape] = render_description(preview_description(material, shape, size, samples))[0]
    return out


def preview_sheet(crop: np.ndarray, renders: dict, labels: bool = True) -> np.ndarray:
    """uint8 sheet: the input crop | each render, side by side, a 4 px white gap, captions."""
    import cv2

    size = next(iter(renders.values())).shape[0]
    crop = cv2.resize(crop, (size, size), interpolation=cv2.INTER_AREA if crop.shape[0] > size else cv2.INTER_LINEAR)
    panels = [("input", crop)] + [(name.replace("uv_", ""), img) for name, img in renders.items()]
    gap = np.full((size, 4, 3), 255, np.uint8)
    row = []
    for i, (name, img) in enumerate(panels):
        img = np.ascontiguousarray(img)
        if labels:
            cv2.putText(img, name, (5, 16), cv2.FONT_HERSHEY_SIMPLEX, 0.45, (0, 0, 0), 3, cv2.LINE_AA)
            cv2.putText(img, name, (5, 16), cv2.FONT_HERSHEY_SIMPLEX, 0.45, (255, 255, 255), 1, cv2.LINE_AA)
        row += ([gap] if i else []) + [img]
    return np.concatenate(row, axis=1)
