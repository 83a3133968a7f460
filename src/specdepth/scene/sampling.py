"""Scene sampling: (seed, index, settings) -> a plain JSON-ready scene description.

Every random choice of sample ``index`` draws from ``numpy.random.default_rng([seed, index])``,
so a description depends only on (seed, index, settings): workers can render any subset in any
order. The format is documented in :mod:`specdepth.scene.description`. Bump
:data:`GENERATOR_VERSION` whenever the same inputs would give a different description.
"""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np

from specdepth.errors import InputError
from specdepth.scene import catalog
from specdepth.scene.catalog import Choice
from specdepth.scene.description import FORMAT, TABLE_TOP_Z, validate_description
from specdepth.scene.draws import light_tint, pick, srgb_color, uniform
from specdepth.scene.presets import fov_deg
from specdepth.scene.settings import SamplingSettings
from specdepth.scene.studio import sample_studio_environment
from specdepth.sensor.color_stream import ColorStreamParams, params_to_json, reference_height_for

GENERATOR_VERSION = "specdepth.scene.sampling/6"

# Physics of the settle (recorded in each description's ``physics``; the Blender layer's
# build.settle runs them). Bullet has no rolling resistance: with the description's damping
# alone, cylinders and spheres roll on and convex hulls rock. So from BRAKE_AFTER_S (simulated)
# -- once the drops have landed (a 1 m drop takes 0.45 s) and before a roll gets far -- the
# dynamic bodies' damping is raised to the BRAKE_* values (fractions of velocity lost per
# second). A slow topple can still be under way at settle_frames, so the settle goes on, up to
# SETTLE_EXTENSION x settle_frames, until no bounding-box corner moved more than
# REST_TOLERANCE_M over the last 10 frames. The trials behind the values: docs/scene/notes.md.
PHYSICS_SUBSTEPS = 10  # Bullet sub-steps per frame (cost is roughly linear in both)
PHYSICS_SOLVER_ITERATIONS = 20
BRAKE_AFTER_S = 1.0
BRAKE_LINEAR_DAMPING = 0.8
BRAKE_ANGULAR_DAMPING = 0.99
SETTLE_EXTENSION = 3
REST_TOLERANCE_M = 0.0005
_DIGITS = 6  # micrometres / 1e-6: compact JSON, far below any render's precision

# Sky strength (background multiplier). Tabletop scenes keep the first range. Material scenes
# are framed tightly on one object, which the tabletop's sun-lit sky clips to white; their
# darker sky keeps the object's radiance in the Standard view's range and leaves the point
# light the main light (docs/scene/notes.md).
SKY_STRENGTH = (0.1, 0.6)
MATERIAL_SKY_STRENGTH = (0.015, 0.06)
# Material mode's point light near the camera: its power follows from the irradiance E it gives
# at the object (E = P / (4 pi d^2), W/m^2), so that close objects do not clip
# (docs/scene/notes.md).
POINT_LIGHT_IRRADIANCE_W_M2 = (0.3, 1.5)

# Object finishes and their odds (ranges in sample_object_material). "mirror" objects are what
# breaks the depth camera (low roughness, high metallic); "rough" ones are its easy case.
_FINISHES = {
    "mirror": 0.2,
    "glossy": 0.25,
    "rough": 0.3,
    "any": 0.25,
}


def _check_ids(seed: int, index: int) -> None:
    for name, v in (("seed", seed), ("index", index)):
        if isinstance(v, bool) or not isinstance(v, (int, np.integer)) or v < 0:
            raise InputError(f"{name} must be a non-negative integer, got {v!r}")


def _begin(seed: int, index: int, settings: SamplingSettings, sky_strength=SKY_STRENGTH):
    """What every sample draws first, in this order (the order is part of the format):
    (rng, object distance range m, half the narrower FOV in radians, table, environment)."""
    _check_ids(seed, index)
    rng = np.random.default_rng([int(seed), int(index)])
    half_fov = math.radians(min(fov_deg(settings.intrinsics()))) / 2
    table = sample_table(rng, settings)
    environment = sample_environment(rng, settings, sky_strength)
    return rng, settings.object_distance_m, half_fov, table, environment






def _random_quaternion(rng: np.random.Generator) -> list[float]:
    """Uniform random rotation as a unit quaternion (w, x, y, z), Blender's order."""
    q = rng.normal(size=4)
    q /= np.linalg.norm(q)
    return [float(x) for x in (q if q[0] >= 0 else -q)]


def _yaw_quaternion(yaw_rad: float) -> list[float]:
    return [math.cos(yaw_rad / 2), 0.0, 0.0, math.sin(yaw_rad / 2)]


def _sample_params(rng: np.random.Generator, specs: dict) -> dict:
    out = {}
    for name, spec in specs.items():
        if name in catalog.COLOR_PARAMS:
            out[name] = srgb_color(rng)
        elif isinstance(spec, Choice):
            out[name] = pick(rng, spec.options)
        else:
            out[name] = uniform(rng, spec)
    return out


def sample_texture(rng: np.random.Generator, settings: SamplingSettings, scale: tuple[float, float]) -> dict:
    """A texture dict: ``kind``, ``scale`` (repetitions per metre), ``params`` (see catalog)."""
    kinds = catalog.TEXTURE_KINDS
    kind = pick(rng, kinds, [catalog.TEXTURE_WEIGHTS[k] for k in kinds])
    tex = {"kind": kind, "scale": uniform(rng, scale)}
    if kind == "image":
        if settings.texture_files:
            tex["params"] = {"source": "file", "image": pick(rng, settings.texture_files)}
        else:
            tex["params"] = {"source": "skimage", "image": pick(rng, catalog.skimage_textures_in(settings.split))}
    else:
        tex["params"] = _sample_params(rng, catalog.PROCEDURAL[kind])
    return tex


def sample_object_material(rng: np.random.Generator, settings: SamplingSettings) -> dict:
    """Principled BSDF values for one tabletop object, from one of the finishes above."""
    finish = pick(rng, _FINISHES, list(_FINISHES.values()))
    if finish == "mirror":
        metallic, roughness = uniform(rng, (0.85, 1.0)), uniform(rng, (0.0, 0.08))
    elif finish == "glossy":
        metallic = 0.0 if rng.random() < 0.6 else uniform(rng, (0.5, 1.0))
        roughness = uniform(rng, (0.05, 0.35))
    elif finish == "rough":
        metallic = 0.0 if rng.random() < 0.7 else uniform(rng, (0.0, 1.0))
        roughness = uniform(rng, (0.6, 1.0))
    else:
        metallic, roughness = uniform(rng, (0.0, 1.0)), uniform(rng, (0.0, 1.0))
    texture = sample_texture(rng, settings, (catalog.TEXTURE_SCALE.lo, catalog.TEXTURE_SCALE.hi))
    base = srgb_color(rng, 0.8, 1.0) if texture["kind"] == "image" else srgb_color(rng)
    return {"finish": finish, "base_color": base, "metallic": metallic, "roughness": roughness, "texture": texture}


#: Transparent objects (glass, clear plastic): index of refraction from water (1.33) to
#: polycarbonate (1.59); nearly smooth; most clear, some faintly tinted.
GLASS_IOR = (1.33, 1.6)
GLASS_ROUGHNESS = (0.0, 0.1)
GLASS_TRANSMISSION = (0.9, 1.0)
GLASS_TINT_PROBABILITY = 0.35
GLASS_TINT_STRENGTH = (0.05, 0.35)  # share of a random colour mixed into white


def sample_transparent_material(rng: np.random.Generator) -> dict:
    """Principled BSDF values of a glass or clear-plastic object: transmission, IOR, a clear or
    faintly tinted base colour (the transmitted light's tint), no texture."""
    tint = [1.0, 1.0, 1.0]
    if rng.random() < GLASS_TINT_PROBABILITY:
        t = uniform(rng, GLASS_TINT_STRENGTH)
        tint = [float(1.0 - t * (1.0 - c)) for c in srgb_color(rng)]
    return {"finish": "transparent", "base_color": tint, "metallic": 0.0,
            "roughness": uniform(rng, GLASS_ROUGHNESS), "transmission": uniform(rng, GLASS_TRANSMISSION),
            "ior": uniform(rng, GLASS_IOR), "texture": {"kind": "plain", "scale": 1.0, "params": {}}}


def sample_table(rng: np.random.Generator, settings: SamplingSettings) -> dict:
    """A square-ish textured plane, top at z = 0, mostly matte dielectric (as real tables)."""
    texture = sample_texture(rng, settings, (0.5, 8.0))
    glossy = rng.random() < 0.15
    material = {
        "finish": "glossy" if glossy else "rough",
        "base_color": srgb_color(rng, 0.8, 1.0) if texture["kind"] == "image" else srgb_color(rng),
        "metallic": 0.0,
        "roughness": uniform(rng, (0.05, 0.3) if glossy else (0.35, 1.0)),
        "texture": texture,
    }
    sx, sy = uniform(rng, settings.table_size_m), uniform(rng, settings.table_size_m)
    return {"size_m": [sx, sy], "z": TABLE_TOP_Z, "rotation_deg": uniform(rng, (0.0, 360.0)), "material": material}


def sample_environment(rng: np.random.Generator, settings: SamplingSettings,
                       sky_strength: tuple[float, float] = SKY_STRENGTH) -> dict:
    """World lighting: ``kind``, ``rotation_deg`` (world background about z), ``strength``
    (background multiplier; ``sky_strength`` is the range for the sky kind) and kind-specific
    ``params``. Light positions in params are final world positions (metres), already rotated."""
    if settings.hdri_files and rng.random() < settings.hdri_probability:
        kind = "hdri"
    else:
        kind = pick(rng, ("sky", "studio", "emitters"))
    rotation = uniform(rng, (0.0, 360.0))
    if kind == "hdri":
        return {"kind": kind, "rotation_deg": rotation, "strength": uniform(rng, (0.5, 1.5)),
                "params": {"path": pick(rng, settings.hdri_files)}}
    if kind == "sky":
        return {"kind": kind, "rotation_deg": rotation, "strength": uniform(rng, sky_strength),
                "params": {name: uniform(rng, spec) for name, spec in catalog.SKY_PARAMS.items()}}
    lights = []
    n = int(rng.integers(2, 5)) if kind == "studio" else int(rng.integers(1, 6))
    for i in range(n):
        # Spread around the table (studio: evenly, with jitter) above and beyond the objects.
        spread = 2 * math.pi * i / n + uniform(rng, (-0.4, 0.4)) if kind == "studio" else uniform(rng, (0, 2 * math.pi))
        az = math.radians(rotation) + spread
        radius, height = uniform(rng, (1.2, 2.5)), uniform(rng, (0.6, 2.0))
        light = {"position": [radius * math.cos(az), radius * math.sin(az), TABLE_TOP_Z + height],
                 "size_m": uniform(rng, (0.2, 1.0)), "color": light_tint(rng)}
        # Power ranges put a white table's radiance near 0.3-1 (Standard view): irradiance from
        # power P at ~1.8 m is about P / (4 pi r^2) = P / 40 W/m^2, so 2-4 lights of 8-40 W.
        if kind == "studio":  # area lights aimed at the table centre
            light |= {"type": "area", "look_at": [0.0, 0.0, TABLE_TOP_Z], "power_w": uniform(rng, (8.0, 40.0))}
        else:  # emissive objects (visible in reflections, not point-like)
            light |= {"type": pick(rng, ("sphere", "plane")), "emission_strength": uniform(rng, (4.0, 30.0))}
        lights.append(light)
    return {"kind": kind, "rotation_deg": rotation, "strength": uniform(rng, (0.0, 0.3)),
            "params": {"background_color": srgb_color(rng, 0.2, 0.9), "lights": lights}}


def sample_shape(rng: np.random.Generator, settings: SamplingSettings, vessels_only: bool = False) -> dict:
    """Shape kind of the settings' split (``vessels_only``: of its vessels), its ``dimensions``
    (metres, largest = sampled size) and kind-specific ``shape_params``."""
    kind = catalog.SHAPES[pick(rng, catalog.shapes_in(settings.split, vessels_only))]
    stretch = rng.uniform(1 - kind.stretch, 1 + kind.stretch, 3)
    dims = np.asarray(kind.base_dims, dtype=float) * stretch
    dims *= uniform(rng, settings.object_size_m) / dims.max()
    return {"shape": kind.name, "dimensions": [float(x) for x in dims],
            "shape_params": {name: pick(rng, spec.options) if isinstance(spec, Choice) else uniform(rng, spec)
                             for name, spec in kind.params.items()}}


def _camera(settings: SamplingSettings, position, look_at) -> dict:
    return {"preset": settings.preset_name(), "intrinsics": settings.intrinsics().to_dict(),
            "position": [float(x) for x in position], "look_at": [float(x) for x in look_at],
            "up": [0.0, 0.0, 1.0]}


def _color_stream(settings: SamplingSettings) -> dict | None:
    """The D435 colour-stream model's parameters for this camera (tabletop photos), or None."""
    if not settings.color_stream:
        return None
    k = settings.intrinsics()
    return params_to_json(replace(ColorStreamParams(), reference_height_px=reference_height_for(k.fx, k.height)))


def _render(settings: SamplingSettings, color_stream: dict | None = None) -> dict:
    return {"engine": "CYCLES", "samples": settings.render_samples, "denoise": settings.denoise,
            "importance_map_resolution": 256,  # a fixed map: "Automatic" is costly (docs/scene/notes.md)
            "passes": ["color", "normal", "depth", "object_index"],
            # what specdepth.sensor adds (raw_depth.png): None or {"level", "keep_ir"}
            "sensor": {"level": settings.sensor, "keep_ir": settings.keep_ir} if settings.sensor else None,
            # what specdepth.sensor.color_stream does to color.png: None (the clean render) or
            # the ColorStreamParams it ran with
            "color_stream": color_stream}


def _header(seed: int, index: int, mode: str, settings: SamplingSettings) -> dict:
    return {"format": FORMAT, "generator_version": GENERATOR_VERSION, "seed": int(seed),
            "index": int(index), "mode": mode, "settings": settings.to_dict()}


def _rounded(x):
    if isinstance(x, float):
        return round(x, _DIGITS) + 0.0  # + 0.0 turns -0.0 into 0.0
    if isinstance(x, dict):
        return {k: _rounded(v) for k, v in x.items()}
    if isinstance(x, list):
        return [_rounded(v) for v in x]
    return x


def _finish(d: dict) -> dict:
    d = _rounded(d)
    validate_description(d)  # the sampler never writes what the validator rejects
    return d


def _orbit(rng, target, distance, settings) -> np.ndarray:
    az = uniform(rng, (0.0, 2 * math.pi))
    el = math.radians(uniform(rng, settings.camera_elevation_deg))
    return np.asarray(target) + distance * np.array([math.cos(el) * math.cos(az), math.cos(el) * math.sin(az), math.sin(el)])


def sample_tabletop(seed: int, index: int, settings: SamplingSettings = SamplingSettings()) -> dict:
    """A table with 1..N objects dropped onto it (Blender's physics settles them), thesis III.2.

    Placement guarantees: every object's centre, both at its drop pose and at its estimated rest
    pose (same x, y; centre at half its height above the table), is within
    ``object_distance_m`` of the camera shrunk by half the object's largest extent, and the
    drop disc lies well inside the camera's view.
    """
    rng, (lo, hi), half_fov, table, environment = _begin(seed, index, settings)
    n = int(rng.integers(settings.min_objects, settings.max_objects + 1))
    objects = []
    for _ in range(n):
        if rng.random() < settings.transparent_fraction:
            objects.append(sample_shape(rng, settings, vessels_only=True) | {"material": sample_transparent_material(rng)})
        else:
            objects.append(sample_shape(rng, settings) | {"material": sample_object_material(rng, settings)})
    for attempt in range(1000):
        distance = uniform(rng, (lo + 0.1, hi - 0.15))
        # Drop disc: small enough to stay in view, objects may roll a little beyond it.
        spawn_r = min(0.15, 0.5 * distance * math.tan(half_fov))
        placed = []  # (x, y, z, bounding radius)
        for obj in objects:
            r = 0.5 * float(np.linalg.norm(obj["dimensions"]))
            for _ in range(30):  # keep bounding spheres apart in x, y when possible
                rho, phi = spawn_r * math.sqrt(rng.random()), uniform(rng, (0.0, 2 * math.pi))
                x, y = rho * math.cos(phi), rho * math.sin(phi)
                if all(math.hypot(x - px, y - py) > r + pr for px, py, _, pr in placed):
                    z = TABLE_TOP_Z + r + uniform(rng, settings.drop_gap_m)
                    break
            else:  # crowded: drop it above everything placed so far
                z = max(pz + pr for _, _, pz, pr in placed) + r + 0.01
            placed.append((x, y, z, r))
        target = np.array([0.0, 0.0, TABLE_TOP_Z + 0.03]) + rng.uniform(-0.02, 0.02, 3) * [1, 1, 0]
        cam = _orbit(rng, target, distance, settings)
        if all(
            lo + max(o["dimensions"]) / 2 <= float(np.linalg.norm(cam - p)) <= hi - max(o["dimensions"]) / 2
            for o, (x, y, z, _) in zip(objects, placed)
            for p in (np.array([x, y, z]), np.array([x, y, TABLE_TOP_Z + o["dimensions"][2] / 2]))
        ):
            break
    else:  # pragma: no cover - the ranges are validated, so this needs absurd settings
        raise InputError(f"could not place the camera within object_distance_m {settings.object_distance_m}")
    for i, (obj, (x, y, z, _)) in enumerate(zip(objects, placed)):
        obj |= {"pass_index": i + 1, "position": [x, y, z],
                "rotation_quat_wxyz": _random_quaternion(rng), "dynamic": True}
    physics = {"settle_frames": settings.settle_frames, "fps": 24, "friction": 0.6,
               # damping so objects come to rest within settle_frames
               "linear_damping": 0.2, "angular_damping": 0.5,
               # and the braking and rest check of the Blender layer (build.settle), recorded
               # so that scene.json alone rebuilds the same settle
               "substeps": PHYSICS_SUBSTEPS, "solver_iterations": PHYSICS_SOLVER_ITERATIONS,
               "brake_after_s": BRAKE_AFTER_S, "brake_linear_damping": BRAKE_LINEAR_DAMPING,
               "brake_angular_damping": BRAKE_ANGULAR_DAMPING,
               "max_settle_frames": SETTLE_EXTENSION * settings.settle_frames,
               "rest_tolerance_m": REST_TOLERANCE_M}
    return _finish(_header(seed, index, "tabletop", settings) | {
        "camera": _camera(settings, cam, target), "table": table, "environment": environment,
        "objects": objects, "lights": [], "physics": physics,
        "render": _render(settings, _color_stream(settings))})


def sample_material_scene(seed: int, index: int, settings: SamplingSettings = SamplingSettings()) -> dict:
    """One object at rest on a textured plane under a random environment (thesis IV.2): random
    linear-RGB base colour, metallic (0 when ``settings.material_metallic`` is False) and
    roughness, plain texture; camera aimed at the object; optionally a point light near the
    camera (the thesis's second experiment, so specular highlights are visible). The
    environment is the photo studio (:func:`sample_studio_environment`, drawn last, so that
    everything else is the same draw as with ``material_environment="legacy"``) in place of the
    legacy sky / studio / emitters; a user HDRI (``hdri_files``) is kept."""
    rng, (lo, hi), half_fov, table, environment = _begin(seed, index, settings, MATERIAL_SKY_STRENGTH)
    obj = sample_shape(rng, settings)
    size = max(obj["dimensions"])
    obj["material"] = {
        "finish": "any",
        "base_color": [float(c) for c in rng.uniform(0.0, 1.0, 3)],  # the network's RGB target
        "metallic": uniform(rng, (0.0, 1.0)) if settings.material_metallic else 0.0,
        "roughness": uniform(rng, (0.0, 1.0)),
        "texture": {"kind": "plain", "scale": 1.0, "params": {}},
    }
    centre = [0.0, 0.0, TABLE_TOP_Z + obj["dimensions"][2] / 2]
    obj |= {"pass_index": 1, "position": centre,
            "rotation_quat_wxyz": _yaw_quaternion(uniform(rng, (0.0, 2 * math.pi))), "dynamic": False}
    # Distance so the object fills a good part of the view, clamped to the distance range.
    fit = 0.5 * size / math.tan(half_fov)
    near, far = lo + size / 2, hi - size / 2
    d_lo = min(max(near, 1.3 * fit), far)
    distance = uniform(rng, (d_lo, min(max(d_lo, 3.0 * fit), far)))
    cam = _orbit(rng, centre, distance, settings)
    lights = []
    if rng.random() < settings.point_light_probability:
        offset = rng.normal(size=3)
        offset *= uniform(rng, (0.05, 0.3)) / np.linalg.norm(offset)
        pos = cam + offset
        pos[2] = max(pos[2], TABLE_TOP_Z + 0.05)  # never under the table
        to_object_m = float(np.linalg.norm(pos - np.asarray(centre)))
        power_w = uniform(rng, POINT_LIGHT_IRRADIANCE_W_M2) * 4 * math.pi * to_object_m ** 2
        lights.append({"type": "point", "position": [float(x) for x in pos],
                       "power_w": power_w, "radius_m": uniform(rng, (0.005, 0.05)), "color": light_tint(rng)})
    if settings.material_environment == "studio" and environment["kind"] != "hdri":  # user HDRIs stay
        environment = sample_studio_environment(rng, centre, cam, lights)
    return _finish(_header(seed, index, "material", settings) | {
        "camera": _camera(settings, cam, centre), "table": table, "environment": environment,
        "objects": [obj], "lights": lights, "physics": None, "render": _render(settings)})


SAMPLERS = {"tabletop": sample_tabletop, "material": sample_material_scene}
