"""Spheres on a table z = 0, ray cast exactly from a camera looking at them: a sample dict in the
layout of :func:`specdepth.scene.sample.read_sample` (depth, normals, mask, colour, camera, scene),
for the sensor model's tests and benchmarks."""

from __future__ import annotations

import numpy as np

from specdepth.camera import Intrinsics


def look_at(position, target) -> np.ndarray:
    """World-to-camera 4x4 (OpenCV camera axes) of a camera at ``position`` looking at ``target``."""
    pos, look = np.asarray(position, float), np.asarray(target, float)
    z = (look - pos) / np.linalg.norm(look - pos)
    x = np.cross(z, [0.0, 0.0, 1.0])
    x /= np.linalg.norm(x)
    r = np.stack([x, np.cross(z, x), z], axis=1)  # world from camera
    m = np.eye(4)
    m[:3, :3], m[:3, 3] = r.T, -r.T @ pos
    return m


def plain_material(metallic, roughness) -> dict:
    """A grey untextured description material."""
    return {"finish": "any", "base_color": [0.5, 0.5, 0.5], "metallic": metallic, "roughness": roughness,
            "texture": {"kind": "plain", "scale": 1.0, "params": {}}}


def spheres_on_table(k: Intrinsics, position, target, spheres=(), table=(0.0, 0.8), preset_name="custom",
                    seed=7, index=0, table_size=(3.0, 3.0)) -> dict:
    """A read_sample-like dict of ``spheres`` on a matte table, seen from ``position`` looking at
    ``target`` (world metres, z up). ``spheres``: (centre (3,), radius m, (metallic, roughness));
    ``table``: its (metallic, roughness); ``table_size``: (x, y) metres."""
    m = look_at(position, target)
    r = m[:3, :3]
    rays = k.rays()
    d = rays / np.linalg.norm(rays, axis=-1, keepdims=True)
    dw = d @ r  # world directions
    o = np.asarray(position, float)
    with np.errstate(divide="ignore", invalid="ignore"):
        t = -o[2] / dw[..., 2]
    hit = (t > 0) & np.isfinite(t)
    p = o + dw * np.where(hit, t, 0)[..., None]
    hit &= (np.abs(p[..., 0]) <= table_size[0] / 2) & (np.abs(p[..., 1]) <= table_size[1] / 2)
    best = np.where(hit, t, np.inf)
    nw = np.zeros(k.shape + (3,))
    nw[hit] = [0.0, 0.0, 1.0]
    ids = np.zeros(k.shape, np.uint8)
    objects = []
    for i, (c, radius, mat) in enumerate(spheres, start=1):
        oc = o - np.asarray(c, float)
        b = dw @ oc
        disc = b * b - (oc @ oc - radius * radius)
        ts = -b - np.sqrt(np.maximum(disc, 0.0))
        h = (disc > 0) & (ts > 0) & (ts < best)
        best = np.where(h, ts, best)
        ids[h] = i
        nw[h] = (oc + dw[h] * ts[h, None]) / radius
        objects.append({"pass_index": i, "shape": "uv_sphere", "material": plain_material(*mat)})
    has = np.isfinite(best)
    normals = (nw @ r.T).astype(np.float32)  # camera frame
    normals[~has] = [0.0, 0.0, -1.0]
    return {
        "depth": np.where(has, best * d[..., 2], 0.0).astype(np.float32),
        "normals": normals, "mask": ids, "color": np.full(k.shape + (3,), 110, np.uint8),
        "camera": {"intrinsics": k.to_dict(), "world_to_camera": m.tolist()},
        "scene": {"seed": seed, "index": index, "camera": {"preset": preset_name, "intrinsics": k.to_dict()},
                  "table": {"z": 0.0, "size_m": list(table_size), "rotation_deg": 0.0, "material": plain_material(*table)},
                  "objects": objects},
    }
