"""Material mode's photo studio: the environment kind "photo_studio" (settings.material_environment "studio").

Softboxes, strips, round lights and paned windows -- Blender area lights, seen in glossy
reflections as an HDRI's light sources are -- around and above the object, over a dim backdrop,
so that the reflection of a shaped light shows how rough a surface is. Each key light's mirror
image in a smooth dielectric just saturates (STUDIO_CLIP_MARGIN) and covers at least
STUDIO_MIN_SOLID_ANGLE_SR (else it is sub-pixel at 128 x 128); all are scaled so that no normal
the camera sees gets more than STUDIO_EXPOSURE_W_M2, and key lights are left out where their
minimum sizes would overexpose. The object stands upright; the first key light is, with
STUDIO_TOP_REFLECTION_PROBABILITY, where the camera sees it in the object's top, the others on
the ring its vertical faces mirror (STUDIO_RING_PROBABILITY) or anywhere above; none within
STUDIO_MIN_CAMERA_ANGLE_DEG of the camera, where material mode's point light is. The rules in
full: docs/scene/notes.md, "The photo studio".
"""

from __future__ import annotations

import math

import numpy as np

from specdepth.scene.description import TABLE_TOP_Z
from specdepth.scene.draws import light_tint, pick, srgb_color, uniform

STUDIO_KEY_LIGHTS = (2, 4)  # inclusive
STUDIO_KINDS = {"softbox": 0.35, "strip": 0.3, "round": 0.2, "window": 0.15}
STUDIO_EXPOSURE_W_M2 = (2.0, 3.6)
STUDIO_CLIP_MARGIN = (1.2, 2.5)
STUDIO_MIN_SOLID_ANGLE_SR = 0.03  # per window pane
STUDIO_MAX_SOLID_ANGLE_SR = 0.6
STUDIO_MIN_DIMMING = 0.8
STUDIO_MIN_VISIBLE_COSINE = 0.25  # floor of a back light's reach onto the visible side
STUDIO_DISTANCE_M = (0.6, 2.0)
STUDIO_ELEVATION_DEG = (10.0, 80.0)
STUDIO_TOP_REFLECTION_PROBABILITY = 0.7
STUDIO_TOP_MIN_SOLID_ANGLE_SR = 0.04
STUDIO_RING_PROBABILITY = 0.6
STUDIO_MIN_CAMERA_ANGLE_DEG = 45.0
# A large dim fill panel: broad reflections on metals and dark gloss, never saturating.
STUDIO_FILL_PROBABILITY = 0.9
STUDIO_FILL_RADIANCE = (0.2, 0.6)
STUDIO_FILL_SOLID_ANGLE_SR = (0.2, 0.6)
STUDIO_BACKGROUND_STRENGTH = (0.04, 0.15)
_DIELECTRIC_F0 = 0.04  # Principled BSDF's default IOR 1.5
_WINDOW_PANES = ((2, 1), (1, 2), (2, 2), (3, 2), (2, 3))  # (columns, rows)
_WINDOW_GAP = 0.08  # mullion width / pane size
_EXPOSURE_NORMALS = 400  # directions on which the brightest-lit visible normal is searched


def _fresnel_dielectric(cos_incidence: float) -> float:
    """Schlick's reflectance of an IOR 1.5 dielectric at the given incidence cosine."""
    return _DIELECTRIC_F0 + (1 - _DIELECTRIC_F0) * (1 - cos_incidence) ** 5


def _direction(azimuth_rad: float, elevation_rad: float) -> np.ndarray:
    return np.array([math.cos(elevation_rad) * math.cos(azimuth_rad),
                     math.cos(elevation_rad) * math.sin(azimuth_rad), math.sin(elevation_rad)])


def _visible_normals(to_camera: np.ndarray) -> np.ndarray:
    """(M, 3) unit normals spread evenly (Fibonacci sphere) over those facing the camera."""
    i = np.arange(_EXPOSURE_NORMALS) + 0.5
    z = 1 - 2 * i / _EXPOSURE_NORMALS
    phi = math.pi * (3 - math.sqrt(5)) * i
    n = np.stack([np.sqrt(1 - z * z) * np.cos(phi), np.sqrt(1 - z * z) * np.sin(phi), z], axis=1)
    return n[n @ to_camera >= 0]


def _irradiance(normals: np.ndarray, to_lights: np.ndarray, irradiances: np.ndarray) -> np.ndarray:
    """(M,) irradiance W/m^2 on each normal from lights in directions (K, 3) that give
    ``irradiances`` (K,) face-on (small-light approximation, no shadows)."""
    return np.maximum(normals @ to_lights.T, 0.0) @ irradiances


def _light_dims(rng: np.random.Generator, kind: str, area_m2: float) -> dict:
    """Blender area-light ``shape``, ``size_m`` (local x), ``size_y_m`` (local y, up before the
    roll) and ``roll_deg`` of a light of ``kind`` and emitting area ``area_m2``."""
    if kind == "strip":
        shape, aspect, roll = "RECTANGLE", uniform(rng, (3.0, 6.0)), uniform(rng, (0.0, 180.0))
    elif kind == "round":
        shape = pick(rng, ("DISK", "ELLIPSE"))
        aspect, roll = (1.0 if shape == "DISK" else uniform(rng, (1.2, 2.0))), uniform(rng, (0.0, 180.0))
    else:  # softbox, window pane
        shape = pick(rng, ("SQUARE", "RECTANGLE"))
        aspect, roll = (1.0 if shape == "SQUARE" else uniform(rng, (0.6, 1.8))), uniform(rng, (-15.0, 15.0))
    unit = math.pi / 4 if shape in ("DISK", "ELLIPSE") else 1.0  # area / (size x size_y)
    width = math.sqrt(area_m2 / (unit * aspect))
    return {"shape": shape, "size_m": width, "size_y_m": width * aspect, "roll_deg": roll % 360.0}


def _area_light(position, target, dims: dict, radiance: float, color) -> dict:
    """One area light aimed at ``target`` whose emitted radiance is ``radiance`` (the pixel
    value of its mirror image; Blender's P = pi x radiance x area, docs/scene/notes.md)."""
    unit = math.pi / 4 if dims["shape"] in ("DISK", "ELLIPSE") else 1.0
    area = unit * dims["size_m"] * dims["size_y_m"]
    return {"type": "area", "position": [float(x) for x in position], "look_at": [float(x) for x in target],
            "power_w": math.pi * radiance * area, "color": color} | dims


def _window(rng, centre, target, panes, area_m2: float, radiance: float) -> list[dict]:
    """A paned window: a (columns, rows) grid of equal rectangles in one plane facing
    ``target``, ``area_m2`` in all."""
    cols, rows = panes
    dims = _light_dims(rng, "window", area_m2 / (cols * rows)) | {"shape": "RECTANGLE", "roll_deg": 0.0}
    normal = (np.asarray(target) - centre) / np.linalg.norm(np.asarray(target) - centre)
    right = np.cross(normal, [0.0, 0.0, 1.0])
    right /= np.linalg.norm(right)
    up = np.cross(right, normal)
    step_x, step_y = dims["size_m"] * (1 + _WINDOW_GAP), dims["size_y_m"] * (1 + _WINDOW_GAP)
    # keep the lowest pane above the table
    centre = centre + [0.0, 0.0, max(0.0, TABLE_TOP_Z + 0.02 + rows * step_y / 2 * up[2] - centre[2])]
    color = light_tint(rng)
    return [_area_light(centre + (c - (cols - 1) / 2) * step_x * right + (r - (rows - 1) / 2) * step_y * up,
                        target, dims, radiance, color)
            for r in range(rows) for c in range(cols)]


def _key_directions(rng, n: int, to_camera: np.ndarray) -> tuple[list[np.ndarray], bool, list[bool]]:
    """(unit directions object -> key light, whether the first is the top reflection's, which
    are on the mirror ring): spread evenly around (jittered), none within
    STUDIO_MIN_CAMERA_ANGLE_DEG of the camera (turned half way round instead), the first maybe
    where the camera sees it mirrored in upward faces."""
    cam_az, cam_el = math.atan2(to_camera[1], to_camera[0]), math.asin(float(to_camera[2]))
    top = rng.random() < STUDIO_TOP_REFLECTION_PROBABILITY
    az0 = uniform(rng, (0.0, 2 * math.pi))
    out, ring = [], [top] + [False] * (n - 1)
    for i in range(n):
        if i == 0 and top:
            az = cam_az + math.pi + uniform(rng, (-0.1, 0.1))
            el = float(np.clip(cam_el + uniform(rng, (-0.03, 0.03)), *np.radians(STUDIO_ELEVATION_DEG)))
        else:
            az = az0 + 2 * math.pi * i / n + uniform(rng, (-0.5, 0.5))
            ring[i] = rng.random() < STUDIO_RING_PROBABILITY
            el = (float(np.clip(cam_el + uniform(rng, (-0.1, 0.1)), *np.radians(STUDIO_ELEVATION_DEG))) if ring[i]
                  else math.radians(uniform(rng, STUDIO_ELEVATION_DEG)))
            if float(_direction(az, el) @ to_camera) > math.cos(math.radians(STUDIO_MIN_CAMERA_ANGLE_DEG)):
                az += math.pi
        out.append(_direction(az, el))
    return out, top, ring


def _visible_cosine(to_light: np.ndarray, to_camera: np.ndarray) -> float:
    """Largest n . l over the normals n the camera sees (n . c >= 0), unit vectors l, c."""
    c = float(to_light @ to_camera)
    return 1.0 if c >= 0 else max(math.sqrt(1 - c * c), STUDIO_MIN_VISIBLE_COSINE)


def sample_studio_environment(rng: np.random.Generator, target, camera_position, lights=()) -> dict:
    """Material mode's photo studio around the object at ``target`` (world, metres) seen from
    ``camera_position``: 2-4 key lights (softbox, strip, round, window), maybe a fill panel, a
    dim backdrop; the scene's other ``lights`` (the point light) count in its exposure.
    Environment kind ``photo_studio``; its lights in ``params.lights``."""
    target = np.asarray(target, dtype=float)
    to_camera = np.asarray(camera_position, dtype=float) - target
    to_camera /= np.linalg.norm(to_camera)
    normals = _visible_normals(to_camera)
    backdrop, backdrop_color = uniform(rng, STUDIO_BACKGROUND_STRENGTH), srgb_color(rng, 0.2, 0.9)
    # irradiance from what is not sized here: the backdrop (uniform above the table plane) ...
    fixed = math.pi * backdrop * max(backdrop_color) * (1 + normals[:, 2]) / 2
    for light in lights:  # ... point lights (E = P / (4 pi d^2)) ...
        v = np.asarray(light["position"], dtype=float) - target
        d = float(np.linalg.norm(v))
        fixed += _irradiance(normals, (v / d)[None], np.array([light["power_w"] / (4 * math.pi * d * d)]))
    fill = None  # ... and the fill
    if rng.random() < STUDIO_FILL_PROBABILITY:
        fill = (_direction(uniform(rng, (0.0, 2 * math.pi)), math.radians(uniform(rng, STUDIO_ELEVATION_DEG))),
                uniform(rng, STUDIO_FILL_RADIANCE), uniform(rng, STUDIO_FILL_SOLID_ANGLE_SR))
        fixed += _irradiance(normals, fill[0][None], np.array([fill[1] * fill[2]]))
    n = int(rng.integers(STUDIO_KEY_LIGHTS[0], STUDIO_KEY_LIGHTS[1] + 1))
    directions, top, ring = _key_directions(rng, n, to_camera)
    kinds = [pick(rng, STUDIO_KINDS, list(STUDIO_KINDS.values())) for _ in range(n)]
    if top:  # a band across the top face rather than a patch filling it (white, and edgeless)
        kinds[0] = "strip"
    panes = [pick(rng, _WINDOW_PANES) if k == "window" else (1, 1) for k in kinds]
    radiance = np.array([uniform(rng, STUDIO_CLIP_MARGIN) / _fresnel_dielectric(math.sqrt((1 + float(d @ to_camera)) / 2))
                         for d in directions])  # cos of the incidence angle: half the angle l, c
    # Sizes (see above): the key lights get at least half the exposure, however bright the
    # point light; a back light reaches the visible side only at grazing angles, so it may be
    # larger.
    exposure = uniform(rng, STUDIO_EXPOSURE_W_M2)
    room = exposure - np.minimum(fixed, 0.5 * exposure)
    shares = rng.uniform(0.3, 1.0, n)
    reach = np.array([_visible_cosine(d, to_camera) for d in directions])
    solid = float(np.min(room)) * shares / shares.sum() / (radiance * reach)

    def headroom(irradiance_face_on):  # largest factor on the key lights that keeps the exposure
        return float(np.min(room / np.maximum(_irradiance(normals, np.array(directions), irradiance_face_on), 1e-9)))

    smallest = STUDIO_MIN_SOLID_ANGLE_SR * np.array([c * r for c, r in panes])
    if top:
        smallest[0] = max(smallest[0], STUDIO_TOP_MIN_SOLID_ANGLE_SR)
    solid = np.clip(min(1.0, headroom(radiance * solid)) * solid, smallest, STUDIO_MAX_SOLID_ANGLE_SR)
    while len(directions) > 1 and headroom(radiance * solid) < STUDIO_MIN_DIMMING:
        directions, kinds, panes, radiance, solid, ring = (x[:-1] for x in (directions, kinds, panes, radiance, solid,
                                                                            ring))
    radiance = radiance * min(1.0, headroom(radiance * solid))
    env_lights = []
    for direction, kind, pane, r, s, on_ring in zip(directions, kinds, panes, radiance, solid, ring):
        distance = uniform(rng, STUDIO_DISTANCE_M)
        centre, area = target + distance * direction, float(s) * distance ** 2
        if kind == "window":
            env_lights += _window(rng, centre, target, pane, area, float(r))
        else:
            dims = _light_dims(rng, kind, area)
            if on_ring and kind == "strip":  # lying along the ring
                dims["roll_deg"] = 90.0 + uniform(rng, (-15.0, 15.0))
            env_lights.append(_area_light(centre, target, dims, float(r), light_tint(rng)))
    if fill is not None:
        distance = uniform(rng, STUDIO_DISTANCE_M)
        env_lights.append(_area_light(target + distance * fill[0], target,
                                      _light_dims(rng, "softbox", fill[2] * distance ** 2), fill[1], light_tint(rng)))
    return {"kind": "photo_studio", "rotation_deg": 0.0, "strength": backdrop,
            "params": {"background_color": backdrop_color, "lights": env_lights}}
