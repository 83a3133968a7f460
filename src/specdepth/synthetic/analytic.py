"""An analytic tabletop scene, ray-cast exactly in numpy: ground truth without Blender.

A wooden table (the plane z = 0 of a world frame, z up) meets a wall; on it stand a sphere, a
box (rotated about the table normal) and a cylinder, plus up to two more of those, 5-15 cm
in size. The camera looks down at the table at 35-60 degrees from 0.40-0.70 m. Every ray is
intersected exactly (plane, sphere, box by slabs in its own frame, cylinder side and cap) and the
nearest hit wins, so depth, normals, boundaries and masks are exact; colour is shaded with
Lambert + Blinn-Phong from one point light, with cast shadows.

``raw_depth`` simulates an Intel RealSense D435's failures on that scene:

- silhouettes: a 2-4 px band around them is mostly a hole; in random stretches the nearer
  surface's depth bleeds over the band instead ("edge fattening" of block matching);
- a hole over the highlight of a shiny object and around it;
- a wrong but smooth patch on a shiny box face: it reports the depth of the table it mirrors
  (path length camera -> face -> table), far behind the truth;
- Gaussian noise of sigma_Z = Z^2 * 0.08 / (fx * 0.05) m at every pixel, spatially correlated
  over the matcher's window (Gaussian, NOISE_CORRELATION_PX): independent per-pixel noise of
  that size (0.8x the pixel footprint) would make any normal from depth meaningless;
- 1 mm quantisation.

Everything random is drawn from ``numpy.random.default_rng(seed)``: the same seed gives the same
arrays. Units: metres, pixels, OpenCV camera frame (see :mod:`specdepth`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import cv2
import numpy as np

from specdepth.camera import Intrinsics

BASELINE_M = 0.05  # D435 stereo baseline
SUBPIXEL_RMS_PX = 0.08  # D435 disparity noise
DEPTH_UNIT_M = 0.001  # D435 depth quantum
NOISE_CORRELATION_PX = 3.0  # stereo matching windows correlate neighbouring errors (Gaussian sigma, px)
BOUNDARY_JUMP = 0.02  # relative depth step between two surfaces that makes a boundary
WRONG_THRESHOLD_M = 0.01  # raw depth this far from the truth counts as wrong

_EPS = 1e-9


def d435_intrinsics(width: int, height: int) -> Intrinsics:
    """D435-like colour camera resampled to ``width`` x ``height``: fx = fy = 427 px at 848 px
    wide (about 89 degrees horizontal field of view), principal point at the image centre."""
    f = 427.0 / 848.0 * width
    return Intrinsics(int(width), int(height), f, f, (width - 1) / 2.0, (height - 1) / 2.0)


def depth_noise_sigma(z: np.ndarray, fx: float) -> np.ndarray:
    """D435 depth noise, metres: sigma_Z = Z^2 * subpixel_rms / (fx * baseline)."""
    return z * z * (SUBPIXEL_RMS_PX / (fx * BASELINE_M))


@dataclass
class AnalyticScene:
    """One rendered tabletop scene. Images are (H, W) or (H, W, 3); object id 0 is the table and
    wall (background). ``objects`` describes each object (id = its index + 1) in the world frame
    (metres, z up, table at z = 0): "kind", "shiny", "albedo_srgb", "top" (height), and
    "centre", "radius" (sphere); "centre", "half" (half sizes), "yaw" (radians) (box); "base",
    "radius", "height" (cylinder). ``camera_to_world`` maps OpenCV camera to world coordinates."""

    intrinsics: Intrinsics
    color: np.ndarray  # uint8 (H, W, 3) RGB
    depth: np.ndarray  # float32 (H, W) metres, exact planar depth, > 0 everywhere
    normals: np.ndarray  # float32 (H, W, 3) camera frame, unit, facing the camera
    boundary: np.ndarray  # float32 (H, W) 1 on depth discontinuities, else 0
    object_mask: np.ndarray  # int32 (H, W) instance id, 0 = table/wall
    specular_mask: np.ndarray  # bool (H, W) pixels of shiny objects
    raw_depth: np.ndarray  # float32 (H, W) metres, simulated D435 depth, 0 = no depth
    hole_mask: np.ndarray  # bool (H, W) truth has depth, raw has none
    wrong_mask: np.ndarray  # bool (H, W) raw has depth > 10 mm away from the truth
    reflection_mask: np.ndarray  # bool (H, W) where raw was given the mirrored (wrong) depth
    highlight_mask: np.ndarray  # bool (H, W) the specular hole (highlight and its surround)
    objects: list[dict] = field(default_factory=list)
    camera_to_world: np.ndarray = field(default_factory=lambda: np.eye(4))  # 4x4, metres
    seed: int = 0


# ---------------------------------------------------------------------------------------------
# Ray-primitive intersections. Rays are o + t d (o (3,) or (N, 3), d (N, 3), not unit); each
# returns t (N,) with inf where there is no hit in front (t > 0), and world normals (N, 3).


def _hit_plane(o, d, point, normal):
    denom = d @ normal
    with np.errstate(divide="ignore", invalid="ignore"):
        t = ((point - o) @ normal) / denom
    t = np.where((denom < -_EPS) & (t > 0), t, np.inf)  # only the side facing the ray
    return t, np.broadcast_to(normal, d.shape)


def _hit_sphere(o, d, centre, radius):
    oc = np.broadcast_to(o - centre, d.shape)
    a = np.einsum("ij,ij->i", d, d)
    b = 2.0 * np.einsum("ij,ij->i", d, oc)
    c = np.einsum("ij,ij->i", oc, oc) - radius * radius
    disc = b * b - 4.0 * a * c
    t = (-b - np.sqrt(np.maximum(disc, 0.0))) / (2.0 * a)
    t = np.where((disc >= 0) & (t > 0), t, np.inf)
    hit = o + np.where(np.isfinite(t), t, 0.0)[:, None] * d
    return t, (hit - centre) / radius


def _hit_box(o, d, centre, half, yaw):
    """Box with half sizes ``half`` (3,), rotated by ``yaw`` about world z. Also returns the face
    index (axis * 2 + (1 if on the + side)) and the hit point in the box frame."""
    cz, sz = math.cos(yaw), math.sin(yaw)
    rot = np.array([[cz, -sz, 0.0], [sz, cz, 0.0], [0.0, 0.0, 1.0]])  # box -> world
    lo = (o - centre) @ rot  # = rot.T @ (o - centre), row-wise
    ld = d @ rot
    ld = np.where(np.abs(ld) < _EPS, _EPS, ld)  # a ray parallel to a slab: a huge, finite 1/d
    t1 = (-half - lo) / ld
    t2 = (half - lo) / ld
    tmin = np.minimum(t1, t2)
    tnear = tmin.max(axis=1)
    tfar = np.maximum(t1, t2).min(axis=1)
    t = np.where((tnear <= tfar) & (tnear > 0), tnear, np.inf)
    axis = tmin.argmax(axis=1)
    sign = -np.sign(ld[np.arange(len(ld)), axis])  # the face the ray enters through
    n_local = np.zeros_like(ld)
    n_local[np.arange(len(ld)), axis] = sign
    local_hit = lo + np.where(np.isfinite(t), t, 0.0)[:, None] * ld
    return t, n_local @ rot.T, axis * 2 + (sign > 0), local_hit


def _hit_cylinder(o, d, base, radius, height):
    """Upright cylinder standing on ``base`` (x, y, 0): side and top cap."""
    oc = np.broadcast_to(o - base, d.shape)
    a = d[:, 0] ** 2 + d[:, 1] ** 2
    b = 2.0 * (oc[:, 0] * d[:, 0] + oc[:, 1] * d[:, 1])
    c = oc[:, 0] ** 2 + oc[:, 1] ** 2 - radius * radius
    disc = b * b - 4.0 * a * c
    with np.errstate(divide="ignore", invalid="ignore"):
        t_side = (-b - np.sqrt(np.maximum(disc, 0.0))) / (2.0 * a)
        z_side = oc[:, 2] + t_side * d[:, 2]
        t_side = np.where((disc >= 0) & (a > _EPS) & (t_side > 0) & (z_side >= 0) & (z_side <= height), t_side, np.inf)
        t_cap = (height - oc[:, 2]) / d[:, 2]
        x_cap = oc[:, 0] + t_cap * d[:, 0]
        y_cap = oc[:, 1] + t_cap * d[:, 1]
        t_cap = np.where((d[:, 2] < -_EPS) & (t_cap > 0) & (x_cap**2 + y_cap**2 <= radius * radius), t_cap, np.inf)
    cap = t_cap < t_side
    t = np.minimum(t_side, t_cap)
    hit = oc + np.where(np.isfinite(t), t, 0.0)[:, None] * d
    n = np.zeros_like(d)
    n[:, 0] = hit[:, 0] / radius
    n[:, 1] = hit[:, 1] / radius
    n[cap] = (0.0, 0.0, 1.0)
    return t, n


def _hit_object(obj: dict, o, d):
    if obj["kind"] == "sphere":
        return _hit_sphere(o, d, obj["centre"], obj["radius"])
    if obj["kind"] == "box":
        return _hit_box(o, d, obj["centre"], obj["half"], obj["yaw"])[:2]
    return _hit_cylinder(o, d, obj["base"], obj["radius"], obj["height"])


# ---------------------------------------------------------------------------------------------
# Scene sampling.


def _sample_objects(rng: np.random.Generator, reach: float, wall_y: float, eye: np.ndarray, in_view) -> list[dict]:
    """Objects on the table around the look-at point (world origin): non-overlapping, each with
    its middle in view (``in_view(world point) -> bool``) and none hidden behind another (seen
    from ``eye``, no bounding sphere covers 80 % of another's)."""
    extra = rng.choice(["sphere", "box", "cylinder"], size=rng.integers(0, 3))
    kinds = ["box", "sphere", "cylinder"] + [str(kind) for kind in extra]
    hues = (rng.uniform(0, 1) + np.arange(len(kinds)) / len(kinds)) % 1.0
    rng.shuffle(hues)
    objects: list[dict] = []
    for i, kind in enumerate(kinds):
        if kind == "sphere":
            radius = rng.uniform(0.03, 0.06)
            obj = {"kind": kind, "radius": radius, "footprint": radius, "top": 2 * radius}
        elif kind == "box":
            half = np.array([rng.uniform(0.025, 0.06), rng.uniform(0.025, 0.06), rng.uniform(0.025, 0.075)])
            obj = {"kind": kind, "half": half, "yaw": rng.uniform(0, math.pi / 2),
                   "footprint": float(np.hypot(half[0], half[1])), "top": 2 * half[2]}
        else:
            radius, height = rng.uniform(0.025, 0.05), rng.uniform(0.06, 0.15)
            obj = {"kind": kind, "radius": radius, "height": height, "footprint": radius, "top": height}
        # The first box and sphere are always shiny: every scene has a highlight and a wrong patch.
        obj["shiny"] = bool(i < 2 or rng.uniform() < 0.5)
        obj["albedo_srgb"] = _hsv_to_rgb(hues[i], rng.uniform(0.55, 0.9), rng.uniform(0.55, 0.85))
        for _ in range(400):  # after 400 tries the last draw stays: objects may then touch
            x, y = rng.uniform(-reach, reach), rng.uniform(-0.7 * reach, 0.8 * reach)
            _place(obj, x, y, eye)
            clear = all(math.hypot(x - p["xy"][0], y - p["xy"][1]) > obj["footprint"] + p["footprint"] + 0.01 for p in objects)
            seen = all(
                math.acos(min(float(obj["view"][0] @ p["view"][0]), 1.0)) > 0.8 * max(obj["view"][1], p["view"][1])
                for p in objects
            )
            if clear and seen and y + obj["footprint"] < wall_y - 0.02 and in_view(np.array([x, y, obj["top"] / 2])):
                break
        objects.append(obj)
    for obj in objects:
        del obj["xy"], obj["view"], obj["footprint"]
    return objects


def _place(obj: dict, x: float, y: float, eye: np.ndarray) -> None:
    """Stand ``obj`` on the table at (x, y); note its viewing direction and angular radius."""
    obj["xy"] = (x, y)
    if obj["kind"] == "sphere":
        obj["centre"] = np.array([x, y, obj["radius"]])
    elif obj["kind"] == "box":
        obj["centre"] = np.array([x, y, obj["half"][2]])
    else:
        obj["base"] = np.array([x, y, 0.0])
    c, radius = _bounding_sphere(obj)
    distance = float(np.linalg.norm(c - eye))
    obj["view"] = ((c - eye) / distance, math.asin(min(radius / distance, 1.0)))


def _hsv_to_rgb(h: float, s: float, v: float) -> np.ndarray:
    k = (np.array([5.0, 3.0, 1.0]) + h * 6.0) % 6.0
    return v - v * s * np.clip(np.minimum(k, 4.0 - k), 0.0, 1.0)


def _bounding_sphere(obj: dict) -> tuple[np.ndarray, float]:
    if obj["kind"] == "sphere":
        return obj["centre"], obj["radius"]
    if obj["kind"] == "box":
        return obj["centre"], float(np.linalg.norm(obj["half"]))
    return obj["base"] + (0, 0, obj["height"] / 2), math.hypot(obj["radius"], obj["height"] / 2)


def _pixel_box(centre_cam: np.ndarray, radius: float, k: Intrinsics) -> tuple[slice, slice] | None:
    """Conservative image rectangle of a sphere in camera coordinates (None if off-screen)."""
    x, y, z = centre_cam
    if z - radius <= 1e-3:
        return (slice(0, k.height), slice(0, k.width))  # too close to bound: test every pixel
    us = [k.fx * (x + sx * radius) / (z + sz * radius) + k.cx for sx in (-1, 1) for sz in (-1, 1)]
    vs = [k.fy * (y + sy * radius) / (z + sz * radius) + k.cy for sy in (-1, 1) for sz in (-1, 1)]
    c0, c1 = max(int(math.floor(min(us))) - 1, 0), min(int(math.ceil(max(us))) + 2, k.width)
    r0, r1 = max(int(math.floor(min(vs))) - 1, 0), min(int(math.ceil(max(vs))) + 2, k.height)
    if c0 >= c1 or r0 >= r1:
        return None
    return (slice(r0, r1), slice(c0, c1))


# ---------------------------------------------------------------------------------------------
# Texture.


def _noise_texture(rng: np.random.Generator, size: int = 64) -> np.ndarray:
    """float32 (size, size) random values in [0, 1], sampled smoothly by :func:`_sample`."""
    return rng.uniform(0, 1, size=(size, size)).astype(np.float32)


def _sample(texture: np.ndarray, s: np.ndarray, t: np.ndarray) -> np.ndarray:
    """Bicubic lookup of a tiling texture at continuous texel coordinates (s, t) (N,), wrapping
    around (any range that fits in int16): smooth value noise. OpenCV's remap does it in one
    pass; it wants 2-D maps, so the N samples are laid out in rows of 1024."""
    n = s.size
    rows = max(-(-n // 1024), 1)
    maps = np.zeros((2, rows * 1024), np.float32)
    maps[0, :n] = s
    maps[1, :n] = t
    out = cv2.remap(texture, maps[0].reshape(rows, 1024), maps[1].reshape(rows, 1024), cv2.INTER_CUBIC, borderMode=cv2.BORDER_WRAP)
    return out.reshape(-1)[:n]


def _pow(x: np.ndarray, exponent) -> np.ndarray:
    """x ** exponent for x >= 0 (float32): exp(e log x) is ~5x faster than numpy's float pow."""
    with np.errstate(divide="ignore"):
        return np.exp(exponent * np.log(x))


def _wood(rng: np.random.Generator, x: np.ndarray, y: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Linear RGB albedo of a plank table at world (x, y) metres (float32 (N,)): planks along y,
    each with its own tint and grain, dark joints between them. Returns (base colour (3,),
    brightness (N,)), albedo = base * brightness."""
    plank_w = np.float32(rng.uniform(0.08, 0.14))
    tints = rng.uniform(0.8, 1.15, size=64).astype(np.float32)
    phases = rng.uniform(0, 64, size=64).astype(np.float32)
    texture = _noise_texture(rng)
    base = (np.array([0.62, 0.40, 0.22]) * rng.uniform(0.85, 1.1, size=3) ** 0.3) ** 2.2
    u = x / plank_w + np.float32(rng.uniform(0, 1))
    plank_f = np.floor(u)
    plank = plank_f.astype(np.int64) & 63
    across = u - plank_f  # 0..1 across the plank
    phase = phases[plank]
    warp = 4.0 * _sample(texture, x * 6.0 + phase, y * 1.5)
    grain = 0.5 + 0.5 * np.sin(np.float32(2 * math.pi) * (x * 45.0 + warp + phase))
    fine = _sample(texture, x * 300.0, y * 30.0)
    shade = tints[plank] * (0.78 + 0.17 * grain + 0.08 * fine)
    shade[np.minimum(across, 1 - across) * plank_w < 0.0015] = 0.35  # the joints
    return base.astype(np.float32), _pow(shade, np.float32(2.2))


# ---------------------------------------------------------------------------------------------
# The scene.


def _camera(rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
    """Camera centre C and camera-to-world rotation R (columns: camera x, y, z in world)."""
    elevation = math.radians(rng.uniform(35.0, 60.0))  # optical axis below the horizontal
    distance = rng.uniform(0.40, 0.70)  # to the look-at point on the table (world origin)
    roll = math.radians(rng.uniform(-4.0, 4.0))
    forward = np.array([0.0, math.cos(elevation), -math.sin(elevation)])
    right = np.array([1.0, 0.0, 0.0])
    down = np.cross(forward, right)  # OpenCV: x right, y down, z forward, x cross y = z
    right, down = math.cos(roll) * right + math.sin(roll) * down, -math.sin(roll) * right + math.cos(roll) * down
    return -distance * forward, np.stack([right, down, forward], axis=1)


def make_tabletop_scene(width: int = 424, height: int = 240, seed: int = 0, intrinsics: Intrinsics | None = None) -> AnalyticScene:
    """Ray-cast one random tabletop scene with ground truth and a simulated D435 raw depth.

    Args:
        width, height: image size in pixels (ignored when ``intrinsics`` is given).
        seed: all random choices come from ``numpy.random.default_rng(seed)``.
        intrinsics: camera; default :func:`d435_intrinsics` (fx = fy = 427/848 * width).

    Returns:
        :class:`AnalyticScene` (float32 depth in metres, camera-frame normals, ...).
    """
    k = intrinsics if intrinsics is not None else d435_intrinsics(width, height)
    rng = np.random.default_rng(seed)
    centre, rot = _camera(rng)
    distance = float(np.linalg.norm(centre))
    wall_y = rng.uniform(0.25, 0.45)

    def in_view(point: np.ndarray) -> bool:  # inside the middle 80 % of the image
        x, y, z = rot.T @ (point - centre)
        return z > 0 and 0.1 < (k.fx * x / z + k.cx) / k.width < 0.9 and 0.1 < (k.fy * y / z + k.cy) / k.height < 0.9

    objects = _sample_objects(rng, 0.17 * distance / 0.55, wall_y, centre, in_view)
    light = np.array([rng.uniform(-0.4, 0.4), rng.uniform(-0.45, 0.0), rng.uniform(0.55, 0.9)])

    h, w = k.shape
    # World ray directions R @ (a, b, 1), z_cam = 1 so t is the planar depth; built from the
    # two 1-D ray components (a 3x3 matmul over (H, W, 3) is several times slower).
    a = (np.arange(w) - k.cx) / k.fx
    b = (np.arange(h) - k.cy) / k.fy
    rays = a[None, :, None] * rot[:, 0] + (b[:, None, None] * rot[:, 1] + rot[:, 2])
    flat = rays.reshape(-1, 3)

    # Background: the table (z = 0) and the wall (y = wall_y) facing the camera.
    t, _ = _hit_plane(centre, flat, np.zeros(3), np.array([0.0, 0.0, 1.0]))
    t_wall, _ = _hit_plane(centre, flat, np.array([0.0, wall_y, 0.0]), np.array([0.0, -1.0, 0.0]))
    on_wall = t_wall < t
    t = np.where(on_wall, t_wall, t).reshape(h, w)
    normal = np.empty((h * w, 3))
    normal[:] = (0.0, 0.0, 1.0)
    normal[on_wall] = (0.0, -1.0, 0.0)
    normal = normal.reshape(h, w, 3)
    if not np.isfinite(t).all():
        raise ValueError(f"the camera {k} sees above the table and wall: use a narrower field of view")
    object_id = np.zeros((h, w), np.int32)
    box_face = np.full((h, w), -1, np.int32)
    box_local = np.zeros((h, w, 3))

    for i, obj in enumerate(objects, start=1):
        c_world, radius = _bounding_sphere(obj)
        window = _pixel_box(rot.T @ (c_world - centre), radius, k)
        if window is None:
            continue
        d = rays[window].reshape(-1, 3)
        if obj["kind"] == "box":
            ti, ni, face, local = _hit_box(centre, d, obj["centre"], obj["half"], obj["yaw"])
        else:
            ti, ni = _hit_object(obj, centre, d)
        shape = t[window].shape
        ti, ni = ti.reshape(shape), ni.reshape(shape + (3,))
        closer = ti < t[window]
        t[window] = np.where(closer, ti, t[window])
        normal[window] = np.where(closer[..., None], ni, normal[window])
        object_id[window] = np.where(closer, i, object_id[window])
        if obj["kind"] == "box":
            box_face[window] = np.where(closer, face.reshape(shape), box_face[window])
            box_local[window] = np.where(closer[..., None], local.reshape(shape + (3,)), box_local[window])

    depth = t.astype(np.float32)
    normals_cam = (normal @ rot).astype(np.float32)  # world -> camera: R^T n, row-wise
    points = centre + t[..., None] * rays
    shiny_ids = [i for i, o in enumerate(objects, start=1) if o["shiny"]]
    specular_mask = np.isin(object_id, shiny_ids)

    color, spec = _shade(rng, objects, object_id, points, normal, centre, light, wall_y)
    color = _to_srgb8(rng, color)
    boundary = _boundary(depth, object_id)
    raw, reflection, highlight = _simulate_d435(
        rng, k, depth, points, normal, rays, centre, object_id, box_face, box_local, objects, spec, boundary, wall_y
    )
    has_raw = raw > 0
    to_world = np.eye(4)
    to_world[:3, :3], to_world[:3, 3] = rot, centre
    for obj in objects:
        obj["albedo_srgb"] = [float(v) for v in obj["albedo_srgb"]]
    return AnalyticScene(
        intrinsics=k,
        color=color,
        depth=depth,
        normals=normals_cam,
        boundary=boundary,
        object_mask=object_id,
        specular_mask=specular_mask,
        raw_depth=raw,
        hole_mask=(depth > 0) & ~has_raw,
        wrong_mask=has_raw & (np.abs(raw - depth) > WRONG_THRESHOLD_M),
        reflection_mask=reflection & has_raw,
        highlight_mask=highlight,
        objects=objects,
        camera_to_world=to_world,
        seed=seed,
    )


def _shade(rng, objects, object_id, points, normal, eye, light, wall_y):
    """Linear RGB float32 (H, W, 3) of Lambert + Blinn-Phong from one point light with cast
    shadows, and the specular lobe of the shiny objects (H, W) (used for the highlight hole).
    Shading runs in float32 on per-component planes; shadow rays in float64."""
    h, w = object_id.shape
    ids = object_id.reshape(-1)
    p64 = points.reshape(-1, 3)
    px, py, pz = (p64[:, i].astype(np.float32) for i in range(3))
    nx, ny, nz = (normal.reshape(-1, 3)[:, i].astype(np.float32) for i in range(3))

    # Albedo: wood on the table, painted wall, one colour per object (a lookup by object id).
    table = np.flatnonzero((ids == 0) & (py < wall_y - 1e-6))
    wall = np.flatnonzero((ids == 0) & (py >= wall_y - 1e-6))
    wood_base, wood_shade = _wood(rng, px[table], py[table])
    wall_texture = _noise_texture(rng)
    wall_base = ((np.array([0.80, 0.78, 0.72]) * rng.uniform(0.9, 1.05)) ** 2.2).astype(np.float32)
    wall_shade = _pow(0.96 + 0.06 * _sample(wall_texture, px[wall] * 20, pz[wall] * 20), np.float32(2.2))
    lut = np.zeros((len(objects) + 1, 3), np.float32)
    gloss_lut = np.full(len(objects) + 1, 0.04, np.float32)
    exponent_lut = np.full(len(objects) + 1, 20.0, np.float32)
    for i, obj in enumerate(objects, start=1):
        lut[i] = np.asarray(obj["albedo_srgb"]) ** 2.2
        gloss_lut[i] = 0.9 if obj["shiny"] else 0.06
        exponent_lut[i] = 120.0 if obj["shiny"] else 10.0
    albedo = [lut[:, c][ids] for c in range(3)]
    for c in range(3):
        albedo[c][table] = wood_base[c] * wood_shade
        albedo[c][wall] = wall_base[c] * wall_shade
    gloss, exponent = gloss_lut[ids], exponent_lut[ids]

    lx, ly, lz = (np.float32(light[i]) - q for i, q in enumerate((px, py, pz)))
    dist = np.sqrt(lx * lx + ly * ly + lz * lz)
    vx, vy, vz = (np.float32(eye[i]) - q for i, q in enumerate((px, py, pz)))
    inv_v = 1 / np.sqrt(vx * vx + vy * vy + vz * vz)
    hx, hy, hz = lx / dist + vx * inv_v, ly / dist + vy * inv_v, lz / dist + vz * inv_v
    n_dot_l = (nx * lx + ny * ly + nz * lz) / dist
    n_dot_h = (nx * hx + ny * hy + nz * hz) / np.sqrt(hx * hx + hy * hy + hz * hz)
    lit_any = n_dot_l > 0
    lambert = np.maximum(n_dot_l, 0)

    # Cast shadows: a ray from each lit point to the light, tested against every object whose
    # bounding sphere, seen from the light, covers the point (a cheap cone test culls the rest;
    # a lit point of a convex object cannot shadow itself).
    lit = np.ones(len(ids), np.float32)
    for i, obj in enumerate(objects, start=1):
        c, radius = _bounding_sphere(obj)
        axis = (light - c) / np.linalg.norm(light - c)  # from the object towards the light
        reach = float(np.linalg.norm(c - light))
        cos_cone = math.sqrt(max(1.0 - (radius / reach) ** 2, 0.0)) if radius < reach else -1.0
        cos_point = (lx * np.float32(axis[0]) + ly * np.float32(axis[1]) + lz * np.float32(axis[2])) / dist
        test = np.flatnonzero(lit_any & (cos_point >= cos_cone - 1e-4) & (dist > reach - radius) & (ids != i))
        if test.size:
            origin = p64[test] + 1e-5 * normal.reshape(-1, 3)[test]
            t_hit, _ = _hit_object(obj, origin, light - p64[test])
            lit[test[t_hit < 1.0]] = 0.0  # the ray is not unit: t = 1 is the light itself
    lit = cv2.GaussianBlur(lit.reshape(h, w), (0, 0), 1.2).reshape(-1)  # a soft edge

    falloff = np.float32(np.linalg.norm(light) ** 2) / (dist * dist)  # 1 at the look-at point
    direct = falloff * lit
    spec = _pow(np.maximum(n_dot_h, np.float32(1e-30)), exponent) * lit_any
    diffuse = (0.18 + 0.07 * nz) + 0.85 * direct * lambert  # sky light from above, plus the lamp
    highlight = gloss * spec * direct
    radiance = np.empty((h, w, 3), np.float32)
    for c in range(3):
        radiance[..., c] = (albedo[c] * diffuse + highlight).reshape(h, w)
    return radiance, (spec * (gloss > 0.5)).reshape(h, w)


def _norm(v: np.ndarray) -> np.ndarray:
    return np.sqrt(np.einsum("ij,ij->i", v, v))


def _to_srgb8(rng, linear):
    """Linear RGB -> 8-bit sRGB-like (gamma 2.2), with a little sensor noise."""
    srgb = _pow(np.clip(linear, np.float32(1e-30), np.float32(1)), np.float32(1 / 2.2)) * np.float32(255)
    srgb += rng.standard_normal(srgb.shape, dtype=np.float32) * np.float32(1.2)  # sensor noise
    return np.clip(np.rint(srgb), 0, 255).astype(np.uint8)


def _boundary(depth: np.ndarray, object_id: np.ndarray) -> np.ndarray:
    """1 on both pixels of every 4-neighbour pair that lies on different surfaces (object ids)
    with depths more than BOUNDARY_JUMP apart; contacts and creases are not boundaries. The
    surface test keeps the grazing far table, whose rows step by several %, off the map."""
    out = np.zeros(depth.shape, dtype=bool)
    for lo, hi in (((slice(None), slice(None, -1)), (slice(None), slice(1, None))),
                   ((slice(None, -1), slice(None)), (slice(1, None), slice(None)))):
        jump = np.abs(depth[hi] - depth[lo]) > BOUNDARY_JUMP * np.minimum(depth[hi], depth[lo])
        edge = jump & (object_id[hi] != object_id[lo])
        out[lo] |= edge
        out[hi] |= edge
    return out.astype(np.float32)


def _disc(radius: int) -> np.ndarray:
    return cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (2 * radius + 1, 2 * radius + 1))


def _blobs(rng, shape, scale_px: float, fraction: float) -> np.ndarray:
    """Random smooth blobs covering about ``fraction`` of the image, ``scale_px`` across.
    Drawn at a quarter of the resolution and upsampled: they are smooth, so nothing is lost."""
    h, w = shape
    small = (max(h // 4, 2), max(w // 4, 2))
    field_ = cv2.GaussianBlur(rng.standard_normal(small).astype(np.float32), (0, 0), scale_px / 4)
    level = np.partition(field_.ravel(), int((1 - fraction) * (field_.size - 1)))[int((1 - fraction) * (field_.size - 1))]
    return cv2.resize(field_, (w, h), interpolation=cv2.INTER_LINEAR) > level


def _simulate_d435(rng, k, depth, points, normal, rays, eye, object_id, box_face, box_local, objects, spec, boundary, wall_y):
    """Raw depth with D435 failures; also the reflection (wrong-depth) and highlight masks."""
    shape = depth.shape
    raw = depth.astype(np.float64).copy()

    # Wrong depth on a shiny object: stereo matches the mirror image of the table, whose depth
    # along the ray is the path length camera -> surface -> table (a smooth, too-far surface).
    reflection = _reflection_patch(rng, object_id, box_face, box_local, normal, objects)
    if reflection.any():
        d = rays[reflection]
        d_len = np.linalg.norm(d, axis=1)
        d_unit = d / d_len[:, None]
        n = normal[reflection]
        r = d_unit - 2 * np.einsum("ij,ij->i", d_unit, n)[:, None] * n
        p = points[reflection]
        with np.errstate(divide="ignore", invalid="ignore"):
            to_table = np.where(r[:, 2] < -_EPS, -p[:, 2] / r[:, 2], np.inf)
            to_wall = np.where(r[:, 1] > _EPS, (wall_y - p[:, 1]) / r[:, 1], np.inf)
        travel = np.minimum(to_table, to_wall)
        travel = np.where(np.isfinite(travel), travel, 0.5)  # mirrors the sky: say 0.5 m further
        raw[reflection] = depth[reflection] + travel / d_len

    # Silhouettes: a band of 2 px everywhere and 4 px in random stretches. Most of it is a hole;
    # in other random stretches block matching "fattens" the edge instead: the nearer surface's
    # depth bleeds over the band (wrong depth that the boundary step is there to remove).
    edge = (boundary > 0).astype(np.uint8)
    wide = _blobs(rng, shape, 6.0, 0.4)
    band = (cv2.dilate(edge, _disc(2)) > 0) | ((cv2.dilate(edge, _disc(4)) > 0) & wide)
    fatten = band & _blobs(rng, shape, 8.0, 0.3)
    nearest = cv2.erode(raw.astype(np.float32), _disc(4))  # min filter: the nearer surface
    raw[fatten] = nearest[fatten]

    # Noise: Gaussian with the D435 sigma at every pixel, correlated over the matching window
    # (white noise blurred, then rescaled to unit variance), then 1 mm quantisation.
    ksize = 2 * int(math.ceil(3 * NOISE_CORRELATION_PX)) + 1
    kernel = cv2.getGaussianKernel(ksize, NOISE_CORRELATION_PX)
    white = rng.standard_normal(shape).astype(np.float32)
    noise = cv2.GaussianBlur(white, (ksize, ksize), NOISE_CORRELATION_PX) / float(np.sum(kernel**2))
    raw += noise * depth_noise_sigma(raw, k.fx)
    raw = np.rint(raw / DEPTH_UNIT_M) * DEPTH_UNIT_M

    # A hole over the highlights of shiny objects and around them (the projector's dots are
    # lost in the glare).
    shiny = np.isin(object_id, [i for i, o in enumerate(objects, start=1) if o["shiny"]])
    core = shiny & (spec > 0.5 * max(float(spec.max()), 1e-6))
    if core.sum() < 4 and shiny.any():  # no strong highlight: take the brightest shiny pixels
        core = shiny & (spec >= np.sort(spec[shiny])[-min(8, int(shiny.sum()))])
    grow = int(rng.integers(3, 7)) * max(1, round(shape[1] / 424))
    ids = np.unique(object_id[core])
    highlight = (cv2.dilate(core.astype(np.uint8), _disc(grow)) > 0) & np.isin(object_id, ids[ids > 0])

    raw[(band & ~fatten) | highlight] = 0.0
    return raw.astype(np.float32), reflection & ~fatten, highlight


def _reflection_patch(rng, object_id, box_face, box_local, normal, objects):
    """Pixels of the biggest visible side face of the first shiny box, over a random 60-100 % of
    its width; falls back to the side-facing pixels of a shiny object without a box face."""
    patch = np.zeros(object_id.shape, dtype=bool)
    for i, obj in enumerate(objects, start=1):
        if obj["kind"] != "box" or not obj["shiny"]:
            continue
        faces = box_face[object_id == i]
        sides = faces[faces < 4]  # axes x, y of the box: its vertical faces
        if sides.size < 20:
            continue
        face = int(np.bincount(sides).argmax())
        along = 1 - face // 2  # the face's horizontal axis in the box frame
        half = obj["half"][along]
        span = rng.uniform(0.6, 1.0) * 2 * half
        start = -half + rng.uniform(0, 2 * half - span)
        coord = box_local[..., along]
        return (object_id == i) & (box_face == face) & (coord >= start) & (coord <= start + span)
    for i, obj in enumerate(objects, start=1):
        if obj["shiny"]:
            side = (object_id == i) & (np.abs(normal[..., 2]) < 0.5)
            if side.sum() >= 20:
                return side
    return patch


# ---------------------------------------------------------------------------------------------
# Solver test cases.


@dataclass
class SolverCase:
    """Input and truth for a depth-completion test; unpacks as
    ``depth_observed, normals, boundary, truth, intrinsics = case``."""

    depth_observed: np.ndarray  # float32 (H, W) metres, 0 = unknown
    normals: np.ndarray  # float32 (H, W, 3) true camera-frame normals
    boundary: np.ndarray  # float32 (H, W) true boundaries
    truth: np.ndarray  # float32 (H, W) metres
    intrinsics: Intrinsics
    observed: np.ndarray  # bool (H, W) depth_observed > 0
    kind: str = "holes"
    scene: AnalyticScene | None = None

    def __iter__(self):
        return iter((self.depth_observed, self.normals, self.boundary, self.truth, self.intrinsics))


SOLVER_KINDS = ("holes", "large_hole", "sparse")


def make_solver_case(kind: str = "holes", width: int = 424, height: int = 240, seed: int = 0, noisy: bool = False) -> SolverCase:
    """A tabletop scene turned into a completion problem with exact normals and boundaries.

    kind: 'holes' (the simulated raw depth's holes; its mirrored wrong patch removed too),
    'large_hole' (a rectangle of 40 % of the image over the objects and table is unknown) or
    'sparse' (5 % of the pixels, at random, are known). Observed pixels carry the true depth, or
    with ``noisy=True`` the simulated raw depth (noise, 1 mm steps), less every pixel where raw
    is wrong by > 10 mm.
    """
    if kind not in SOLVER_KINDS:
        raise ValueError(f"kind must be one of {SOLVER_KINDS}, got {kind!r}")
    scene = make_tabletop_scene(width, height, seed)
    h, w = scene.depth.shape
    source = scene.raw_depth if noisy else scene.depth
    rng = np.random.default_rng([seed, SOLVER_KINDS.index(kind)])
    if kind == "holes":
        observed = (scene.raw_depth > 0) & ~scene.reflection_mask
    elif kind == "large_hole":
        rh, rw = int(round(h * math.sqrt(0.4))), int(round(w * math.sqrt(0.4)))
        ys, xs = np.nonzero(scene.object_mask > 0)
        cy, cx = (ys.mean(), xs.mean()) if ys.size else (h / 2, w / 2)
        r0 = int(np.clip(round(cy - rh / 2), 0, h - rh))
        c0 = int(np.clip(round(cx - rw / 2), 0, w - rw))
        observed = np.ones((h, w), dtype=bool)
        observed[r0 : r0 + rh, c0 : c0 + rw] = False
    else:
        observed = np.zeros(h * w, dtype=bool)
        observed[rng.choice(h * w, size=int(round(0.05 * h * w)), replace=False)] = True
        observed = observed.reshape(h, w)
    observed &= source > 0
    if noisy:
        observed &= ~scene.wrong_mask
    depth_observed = np.where(observed, source, 0).astype(np.float32)
    return SolverCase(depth_observed, scene.normals, scene.boundary, scene.depth, scene.intrinsics, observed, kind, scene)
