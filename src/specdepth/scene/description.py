"""The scene description: a plain JSON object that the Blender layer builds and renders.

World: metres, right-handed, z up (Blender's); the table top is the plane z = ``table.z`` (0),
centred on the origin, turned by ``table.rotation_deg`` about z. Camera: ``position``, ``look_at``
(world, metres), ``up`` (world z), ``intrinsics`` (OpenCV pinhole, pixels; ``preset`` names it);
in OpenCV axes z = normalise(look_at - position), x = normalise(z x up), y = z x x, and
R_blender = R_opencv @ diag(1, -1, -1) (:func:`camera_rotation`). Objects: ``position`` is the
bounding-box centre (world, metres), ``rotation_quat_wxyz`` the unit quaternion (w, x, y, z) from
the upright canonical pose, ``dimensions`` the bounding box along the object's own axes (metres);
``dynamic`` objects start there and are settled by ``physics``; ``pass_index`` (1..N) is the
object-index value (table and background 0). Colours are linear RGB in [0, 1], angles degrees
(``*_deg``), powers watts.

The top-level keys and the materials: docs/scene/formats.md (:func:`validate_description` checks
them).
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np

from specdepth.errors import InputError
from specdepth.io.jsonfile import read_json
from specdepth.io.atomic import atomic_write
from specdepth.scene import catalog
from specdepth.scene.catalog import Choice

FORMAT = 1
#: Height of the table top, world metres (the sampler always puts it at 0).
TABLE_TOP_Z = 0.0
MODES = ("tabletop", "material")
AREA_LIGHT_SHAPES = ("SQUARE", "RECTANGLE", "DISK", "ELLIPSE")  # Blender area-light outlines
FINISHES = ("mirror", "glossy", "rough", "any", "transparent")


def _get(d: dict, key: str, where: str, types):
    if not isinstance(d, dict):
        raise ValueError(f"{where or 'description'}: expected an object, got {type(d).__name__}")
    name = f"{where}.{key}" if where else key
    if key not in d:
        raise ValueError(f"{name}: missing")
    v = d[key]
    # bool is an int in Python; never accept it as a number.
    if isinstance(v, bool) and bool not in (types if isinstance(types, tuple) else (types,)):
        raise ValueError(f"{name}: expected {types}, got bool")
    if not isinstance(v, types):
        raise ValueError(f"{name}: expected {getattr(types, '__name__', types)}, got {type(v).__name__}")
    return v, name


def _num(d, key, where, lo=-math.inf, hi=math.inf) -> float:
    v, name = _get(d, key, where, (int, float))
    if not (math.isfinite(v) and lo <= v <= hi):
        raise ValueError(f"{name}: {v} outside [{lo}, {hi}]")
    return float(v)


def _vec(d, key, where, n=3, lo=-math.inf, hi=math.inf) -> list:
    v, name = _get(d, key, where, list)
    if len(v) != n:
        raise ValueError(f"{name}: expected {n} numbers, got {len(v)}")
    for i, _ in enumerate(v):
        _num({str(i): v[i]}, str(i), name, lo, hi)
    return v


def _choice(d, key, where, options) -> str:
    v, name = _get(d, key, where, str)
    if v not in options:
        raise ValueError(f"{name}: {v!r} not one of {', '.join(options)}")
    return v


def _check_params(params: dict, specs: dict, where: str) -> None:
    extra = set(params) - set(specs)
    if extra:
        raise ValueError(f"{where}.{sorted(extra)[0]}: unknown parameter")
    for key, spec in specs.items():
        if key in catalog.COLOR_PARAMS:
            _vec(params, key, where, 3, 0.0, 1.0)
        elif isinstance(spec, Choice):
            _choice(params, key, where, spec.options)
        else:
            _num(params, key, where, spec.lo, spec.hi)


def _check_texture(t: dict, where: str) -> None:
    kind = _choice(t, "kind", where, catalog.TEXTURE_KINDS)
    _num(t, "scale", where, 0.0, 1e4)
    params, pwhere = _get(t, "params", where, dict)
    if kind == "image":
        source = _choice(params, "source", pwhere, catalog.IMAGE_SOURCES)
        image, iname = _get(params, "image", pwhere, str)
        if source == "skimage" and image not in catalog.SKIMAGE_TEXTURES:
            raise ValueError(f"{iname}: {image!r} is not a known scikit-image texture")
    else:
        _check_params(params, catalog.PROCEDURAL[kind], pwhere)


def _check_material(m: dict, where: str) -> None:
    _choice(m, "finish", where, FINISHES)
    _vec(m, "base_color", where, 3, 0.0, 1.0)
    _num(m, "metallic", where, 0.0, 1.0)
    _num(m, "roughness", where, 0.0, 1.0)
    # Glass and clear plastic (generator version 6): transmission weight and index of refraction.
    transparent = m["finish"] == "transparent"
    if transparent or "transmission" in m:
        _num(m, "transmission", where, 0.0, 1.0)
    if transparent or "ior" in m:
        _num(m, "ior", where, 1.0, 3.0)
    _check_texture(*_get(m, "texture", where, dict))


def _check_camera(c: dict, where: str) -> None:
    _get(c, "preset", where, str)
    k, kwhere = _get(c, "intrinsics", where, dict)
    for key in ("width", "height"):
        v, name = _get(k, key, kwhere, int)
        if v <= 0:
            raise ValueError(f"{name}: must be positive, got {v}")
    for key in ("fx", "fy"):
        _num(k, key, kwhere, 1e-6)
    _num(k, "cx", kwhere), _num(k, "cy", kwhere)
    pos, look, up = (np.asarray(_vec(c, key, where), dtype=float) for key in ("position", "look_at", "up"))
    axis = look - pos
    if np.linalg.norm(axis) < 1e-6:
        raise ValueError(f"{where}.look_at: equals camera position")
    if np.linalg.norm(np.cross(axis / np.linalg.norm(axis), up)) < 1e-3:
        raise ValueError(f"{where}.up: parallel to the viewing direction (or zero)")


def _check_light(light: dict, where: str) -> None:
    _get(light, "type", where, str)
    _vec(light, "position", where)
    _vec(light, "color", where, 3, 0.0, 1.0)
    for key in ("power_w", "emission_strength", "size_m", "size_y_m", "radius_m"):
        if key in light:
            _num(light, key, where, 0.0)
    if "shape" in light:  # an area light's outline (Blender's names); size_y_m for the oblong ones
        _choice(light, "shape", where, AREA_LIGHT_SHAPES)
    if "roll_deg" in light:  # about the light's axis, after aiming it at look_at
        _num(light, "roll_deg", where, 0.0, 360.0)


def _check_environment(e: dict, where: str) -> None:
    kind = _choice(e, "kind", where, catalog.ENVIRONMENT_KINDS)
    _num(e, "rotation_deg", where, 0.0, 360.0)
    _num(e, "strength", where, 0.0, 100.0)
    params, pwhere = _get(e, "params", where, dict)
    if kind == "hdri":
        _get(params, "path", pwhere, str)
    elif kind == "sky":
        _check_params(params, catalog.SKY_PARAMS, pwhere)
    else:
        _vec(params, "background_color", pwhere, 3, 0.0, 1.0)
        lights, lwhere = _get(params, "lights", pwhere, list)
        for i, light in enumerate(lights):
            _check_light(light, f"{lwhere}[{i}]")
            if kind == "photo_studio":  # aimed area lights of a given outline and power
                _choice(light, "type", f"{lwhere}[{i}]", ("area",))
                _choice(light, "shape", f"{lwhere}[{i}]", AREA_LIGHT_SHAPES)
                for key in ("size_m", "size_y_m", "power_w"):
                    _num(light, key, f"{lwhere}[{i}]", 0.0)
                _vec(light, "look_at", f"{lwhere}[{i}]")


def _check_object(o: dict, where: str, mode: str) -> None:
    shape = _choice(o, "shape", where, tuple(catalog.SHAPES))
    _vec(o, "dimensions", where, 3, 1e-4, 10.0)
    params, pwhere = _get(o, "shape_params", where, dict)
    _check_params(params, catalog.SHAPES[shape].params, pwhere)
    _check_material(*_get(o, "material", where, dict))
    v, name = _get(o, "pass_index", where, int)
    if v < 1:
        raise ValueError(f"{name}: must be >= 1, got {v}")
    _vec(o, "position", where)
    q = _vec(o, "rotation_quat_wxyz", where, 4, -1.0, 1.0)
    if abs(float(np.linalg.norm(q)) - 1.0) > 1e-4:
        raise ValueError(f"{where}.rotation_quat_wxyz: not a unit quaternion")
    _get(o, "dynamic", where, bool)


def validate_description(d: dict) -> None:
    """Check every required key, its type and range; raise ValueError naming the key path
    (e.g. ``objects[2].material.roughness: 1.3 outside [0.0, 1.0]``)."""
    if not isinstance(d, dict):
        raise ValueError(f"description: expected an object, got {type(d).__name__}")
    fmt, _ = _get(d, "format", "", int)
    if fmt != FORMAT:
        raise ValueError(f"format: {fmt} is not supported (this code reads format {FORMAT})")
    _get(d, "generator_version", "", str)
    for key in ("seed", "index"):
        v, _ = _get(d, key, "", int)
        if v < 0:
            raise ValueError(f"{key}: must be >= 0, got {v}")
    mode = _choice(d, "mode", "", MODES)
    _get(d, "settings", "", dict)
    _check_camera(*_get(d, "camera", "", dict))
    table, twhere = _get(d, "table", "", dict)
    _vec(table, "size_m", twhere, 2, 1e-3)
    _num(table, "z", twhere)
    _num(table, "rotation_deg", twhere, 0.0, 360.0)
    _check_material(*_get(table, "material", twhere, dict))
    _check_environment(*_get(d, "environment", "", dict))
    objects, _ = _get(d, "objects", "", list)
    if not objects:
        raise ValueError("objects: empty")
    for i, o in enumerate(objects):
        _check_object(o, f"objects[{i}]", mode)
    if sorted(o["pass_index"] for o in objects) != list(range(1, len(objects) + 1)):
        raise ValueError("objects: pass_index values must be 1..N, each once")
    lights, _ = _get(d, "lights", "", list)
    for i, light in enumerate(lights):
        _check_light(light, f"lights[{i}]")
    if mode == "tabletop":
        physics, pwhere = _get(d, "physics", "", dict)
        v, name = _get(physics, "settle_frames", pwhere, int)
        if v < 1:
            raise ValueError(f"{name}: must be >= 1, got {v}")
    elif d.get("physics", ...) is not None:
        raise ValueError("physics: must be null in material mode")
    render, rwhere = _get(d, "render", "", dict)
    _choice(render, "engine", rwhere, ("CYCLES", "BLENDER_EEVEE"))
    v, name = _get(render, "samples", rwhere, int)
    if v < 1:
        raise ValueError(f"{name}: must be >= 1, got {v}")
    _get(render, "denoise", rwhere, bool)
    _get(render, "passes", rwhere, list)


def description_to_json(d: dict) -> str:
    """The canonical text: sorted keys, 2-space indent, trailing newline (floats as repr, so a
    load gives back exactly the same numbers)."""
    return json.dumps(d, sort_keys=True, indent=2, allow_nan=False) + "\n"


def save_description(path: str | Path, d: dict) -> None:
    """Validate ``d`` and write it atomically as canonical JSON (the folder must exist)."""
    validate_description(d)
    text = description_to_json(d)
    with atomic_write(path) as tmp:
        Path(tmp).write_text(text)


def load_description(path: str | Path) -> dict:
    """Read and validate a description; unreadable files raise InputError, invalid ones
    InputError naming the file and the key."""
    d = read_json(path, "a JSON scene description")
    try:
        validate_description(d)
    except ValueError as err:
        raise InputError(f"{path}: invalid scene description: {err}") from None
    return d


def camera_rotation(camera: dict) -> np.ndarray:
    """3x3 world-from-camera rotation in OpenCV axes (columns: camera x right, y down, z
    forward, in world coordinates) for a description's ``camera``. A world point p has camera
    coordinates ``R.T @ (p - position)``; Blender's camera matrix is ``R @ diag(1, -1, -1)``."""
    pos, look, up = (np.asarray(camera[k], dtype=float) for k in ("position", "look_at", "up"))
    z = (look - pos) / np.linalg.norm(look - pos)
    x = np.cross(z, up)
    x /= np.linalg.norm(x)
    return np.stack([x, np.cross(z, x), z], axis=1)


def project(camera: dict, points: np.ndarray) -> np.ndarray:
    """Pixel coordinates (u, v) and planar depth z (metres) of world points (N, 3) -> (N, 3)."""
    k = camera["intrinsics"]
    pc = (np.asarray(points, dtype=float) - np.asarray(camera["position"], dtype=float)) @ camera_rotation(camera)
    z = pc[:, 2]
    return np.stack([k["fx"] * pc[:, 0] / z + k["cx"], k["fy"] * pc[:, 1] / z + k["cy"], z], axis=1)
