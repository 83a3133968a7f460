"""Exact ray-primitive intersections and bounds for the analytic tabletop scenes.

Rays are o + t d (o (3,) or (N, 3), d (N, 3), not unit). Each ``hit_*`` returns t (N,), inf
where there is no hit in front (t > 0), and world normals (N, 3). Objects are the dicts of
:class:`specdepth.scene.analytic.AnalyticScene` (world frame, metres, z up).
"""

from __future__ import annotations

import math

import numpy as np

from specdepth.camera import Intrinsics

EPS = 1e-9


def hit_plane(o, d, point, normal):
    denom = d @ normal
    with np.errstate(divide="ignore", invalid="ignore"):
        t = ((point - o) @ normal) / denom
    t = np.where((denom < -EPS) & (t > 0), t, np.inf)  # only the side facing the ray
    return t, np.broadcast_to(normal, d.shape)


def hit_sphere(o, d, centre, radius):
    oc = np.broadcast_to(o - centre, d.shape)
    a = np.einsum("ij,ij->i", d, d)
    b = 2.0 * np.einsum("ij,ij->i", d, oc)
    c = np.einsum("ij,ij->i", oc, oc) - radius * radius
    disc = b * b - 4.0 * a * c
    t = (-b - np.sqrt(np.maximum(disc, 0.0))) / (2.0 * a)
    t = np.where((disc >= 0) & (t > 0), t, np.inf)
    hit = o + np.where(np.isfinite(t), t, 0.0)[:, None] * d
    return t, (hit - centre) / radius


def hit_box(o, d, centre, half, yaw):
    """Box with half sizes ``half`` (3,), rotated by ``yaw`` about world z (slabs in its frame)."""
    cz, sz = math.cos(yaw), math.sin(yaw)
    rot = np.array([[cz, -sz, 0.0], [sz, cz, 0.0], [0.0, 0.0, 1.0]])  # box -> world
    lo = (o - centre) @ rot  # = rot.T @ (o - centre), row-wise
    ld = d @ rot
    ld = np.where(np.abs(ld) < EPS, EPS, ld)  # a ray parallel to a slab: a huge, finite 1/d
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
    return t, n_local @ rot.T


def hit_cylinder(o, d, base, radius, height):
    """Upright cylinder standing on ``base`` (x, y, 0): side and top cap."""
    oc = np.broadcast_to(o - base, d.shape)
    a = d[:, 0] ** 2 + d[:, 1] ** 2
    b = 2.0 * (oc[:, 0] * d[:, 0] + oc[:, 1] * d[:, 1])
    c = oc[:, 0] ** 2 + oc[:, 1] ** 2 - radius * radius
    disc = b * b - 4.0 * a * c
    with np.errstate(divide="ignore", invalid="ignore"):
        t_side = (-b - np.sqrt(np.maximum(disc, 0.0))) / (2.0 * a)
        z_side = oc[:, 2] + t_side * d[:, 2]
        t_side = np.where((disc >= 0) & (a > EPS) & (t_side > 0) & (z_side >= 0) & (z_side <= height), t_side, np.inf)
        t_cap = (height - oc[:, 2]) / d[:, 2]
        x_cap = oc[:, 0] + t_cap * d[:, 0]
        y_cap = oc[:, 1] + t_cap * d[:, 1]
        t_cap = np.where((d[:, 2] < -EPS) & (t_cap > 0) & (x_cap**2 + y_cap**2 <= radius * radius), t_cap, np.inf)
    cap = t_cap < t_side
    t = np.minimum(t_side, t_cap)
    hit = oc + np.where(np.isfinite(t), t, 0.0)[:, None] * d
    n = np.zeros_like(d)
    n[:, 0] = hit[:, 0] / radius
    n[:, 1] = hit[:, 1] / radius
    n[cap] = (0.0, 0.0, 1.0)
    return t, n


def hit_object(obj: dict, o, d):
    """The intersection with one object of the scene, whatever its kind."""
    if obj["kind"] == "sphere":
        return hit_sphere(o, d, obj["centre"], obj["radius"])
    if obj["kind"] == "box":
        return hit_box(o, d, obj["centre"], obj["half"], obj["yaw"])
    return hit_cylinder(o, d, obj["base"], obj["radius"], obj["height"])


def bounding_sphere(obj: dict) -> tuple[np.ndarray, float]:
    """(centre (3,), radius) of a sphere around ``obj``, world frame, metres."""
    if obj["kind"] == "sphere":
        return obj["centre"], obj["radius"]
    if obj["kind"] == "box":
        return obj["centre"], float(np.linalg.norm(obj["half"]))
    return obj["base"] + (0, 0, obj["height"] / 2), math.hypot(obj["radius"], obj["height"] / 2)


def pixel_box(centre_cam: np.ndarray, radius: float, k: Intrinsics) -> tuple[slice, slice] | None:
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

