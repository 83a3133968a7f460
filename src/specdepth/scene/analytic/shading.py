"""Colour of the analytic tabletop scenes: a plank table, a painted wall and one colour per
object, shaded with Lambert + Blinn-Phong from one point light with cast shadows, then written
as 8-bit sRGB with a little sensor noise. Every random draw comes from the caller's generator.
"""

from __future__ import annotations

import math

import cv2
import numpy as np

from specdepth.scene.analytic.raycast import bounding_sphere, hit_object


def hsv_to_rgb(h: float, s: float, v: float) -> np.ndarray:
    """RGB (3,) in [0, 1] of a hue, saturation and value in [0, 1]."""
    k = (np.array([5.0, 3.0, 1.0]) + h * 6.0) % 6.0
    return v - v * s * np.clip(np.minimum(k, 4.0 - k), 0.0, 1.0)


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
    bright = tints[plank] * (0.78 + 0.17 * grain + 0.08 * fine)
    bright[np.minimum(across, 1 - across) * plank_w < 0.0015] = 0.35  # the joints
    return base.astype(np.float32), _pow(bright, np.float32(2.2))


def shade(rng, objects, object_id, points, normal, eye, light, wall_y):
    """Linear RGB float32 (H, W, 3) of Lambert + Blinn-Phong from one point light with cast
    shadows. ``object_id`` (H, W) (0 = table and wall), ``points`` and ``normal`` (H, W, 3)
    world frame; ``eye``, ``light`` (3,). Shading runs in float32 on per-component planes;
    shadow rays in float64."""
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
        c, radius = bounding_sphere(obj)
        axis = (light - c) / np.linalg.norm(light - c)  # from the object towards the light
        reach = float(np.linalg.norm(c - light))
        cos_cone = math.sqrt(max(1.0 - (radius / reach) ** 2, 0.0)) if radius < reach else -1.0
        cos_point = (lx * np.float32(axis[0]) + ly * np.float32(axis[1]) + lz * np.float32(axis[2])) / dist
        test = np.flatnonzero(lit_any & (cos_point >= cos_cone - 1e-4) & (dist > reach - radius) & (ids != i))
        if test.size:
            origin = p64[test] + 1e-5 * normal.reshape(-1, 3)[test]
            t_hit, _ = hit_object(obj, origin, light - p64[test])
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
    return radiance


def to_srgb8(rng, linear):
    """Linear RGB -> 8-bit sRGB-like (gamma 2.2), with a little sensor noise."""
    srgb = _pow(np.clip(linear, np.float32(1e-30), np.float32(1)), np.float32(1 / 2.2)) * np.float32(255)
    srgb += rng.standard_normal(srgb.shape, dtype=np.float32) * np.float32(1.2)  # sensor noise
    return np.clip(np.rint(srgb), 0, 255).astype(np.uint8)

