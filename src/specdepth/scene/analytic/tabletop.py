"""The analytic tabletop scene: a random table, wall and objects, ray-cast exactly in numpy.

A wooden table (the plane z = 0 of a world frame, z up) meets a wall; on it stand a sphere, a
box (rotated about the table normal) and a cylinder, plus up to two more of those, 5-15 cm in
size. The camera looks down at the table at 35-60 degrees from 0.40-0.70 m. Every ray is
intersected exactly (:mod:`.raycast`) and the nearest hit wins, so depth, normals, boundaries
and masks are exact; colour comes from :mod:`.shading`. The first box and sphere are always
shiny, the others shiny or matte at random: a shiny box is polished metal (:data:`MIRROR`), a
shiny sphere or cylinder glossy paint (:data:`GLOSSY`), the rest matte (:data:`ROUGH`).

``raw_depth`` is the rules-level D435 model (:func:`specdepth.sensor.rules.simulate_rules`) on
that truth: a mirror shows the table it reflects (too far) or nothing, a highlight blinds the
matcher, silhouettes lose depth, every depth is noisy. Everything random is drawn from
``numpy.random.default_rng(seed)`` (the sensor from its own stream of the same seed): the same
seed gives the same arrays. Units: metres, pixels, OpenCV camera frame.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from specdepth.camera import Intrinsics
from specdepth.scene.analytic.raycast import bounding_sphere, hit_object, hit_plane, pixel_box
from specdepth.scene.analytic.shading import hsv_to_rgb, shade, to_srgb8
from specdepth.sensor.d435 import D435_DEPTH_FX_848
from specdepth.sensor.rules import simulate_rules_layers
from specdepth.truth import BOUNDARY_REL_JUMP, WRONG_DEPTH_M

#: Materials in the scene description's terms (:mod:`specdepth.scene.description`), as the
#: sensor model reads them. A shiny box: a mirror-like metal, whose faces show the table.
MIRROR = {"finish": "mirror", "metallic": 0.9, "roughness": 0.05}
#: A shiny sphere or cylinder: glossy paint (highlights, no mirror image).
GLOSSY = {"finish": "glossy", "metallic": 0.0, "roughness": 0.05}
#: A matte object, and the table and the wall.
ROUGH = {"finish": "rough", "metallic": 0.0, "roughness": 0.8}


def d435_depth_intrinsics(width: int, height: int) -> Intrinsics:
    """The D435 depth camera's view resampled to ``width`` x ``height``: fx = fy = 427 px at
    848 px wide (about 89 degrees horizontal field of view), principal point at the centre."""
    f = D435_DEPTH_FX_848 / 848.0 * width
    return Intrinsics(int(width), int(height), f, f, (width - 1) / 2.0, (height - 1) / 2.0)


@dataclass
class AnalyticScene:
    """One rendered tabletop scene. Images are (H, W) or (H, W, 3); object id 0 is the table and
    wall (background). ``objects`` describes each object (id = its index + 1) in the world frame
    (metres, z up, table at z = 0): "kind", "shiny", "material" (:data:`MIRROR`, :data:`GLOSSY`
    or :data:`ROUGH`), "albedo_srgb", "top" (height), and "centre", "radius" (sphere); "centre",
    "half" (half sizes), "yaw" (radians) (box); "base", "radius", "height" (cylinder).
    ``camera_to_world`` maps OpenCV camera to world coordinates."""

    intrinsics: Intrinsics
    color: np.ndarray  # uint8 (H, W, 3) RGB
    depth: np.ndarray  # float32 (H, W) metres, exact planar depth, > 0 everywhere
    normals: np.ndarray  # float32 (H, W, 3) camera frame, unit, facing the camera
    boundary: np.ndarray  # float32 (H, W) 1 on depth discontinuities, else 0
    object_mask: np.ndarray  # int32 (H, W) instance id, 0 = table/wall
    specular_mask: np.ndarray  # bool (H, W) pixels of shiny objects
    raw_depth: np.ndarray  # float32 (H, W) metres, simulated D435 depth, 0 = no depth
    hole_mask: np.ndarray  # bool (H, W) truth has depth, raw has none
    wrong_mask: np.ndarray  # bool (H, W) raw has depth > WRONG_DEPTH_M away from the truth
    reflection_mask: np.ndarray  # bool (H, W) raw has the depth of a mirrored (virtual) image
    highlight_mask: np.ndarray  # bool (H, W) depth lost to a highlight of a shiny object
    objects: list[dict] = field(default_factory=list)
    camera_to_world: np.ndarray = field(default_factory=lambda: np.eye(4))  # 4x4, metres
    seed: int = 0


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
        obj["albedo_srgb"] = hsv_to_rgb(hues[i], rng.uniform(0.55, 0.9), rng.uniform(0.55, 0.85))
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
    c, radius = bounding_sphere(obj)
    distance = float(np.linalg.norm(c - eye))
    obj["view"] = ((c - eye) / distance, math.asin(min(radius / distance, 1.0)))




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
        intrinsics: camera; default :func:`d435_depth_intrinsics` (fx = fy = 427/848 * width).

    Returns:
        :class:`AnalyticScene` (float32 depth in metres, camera-frame normals, ...).
    """
    k = intrinsics if intrinsics is not None else d435_depth_intrinsics(width, height)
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
    t, _ = hit_plane(centre, flat, np.zeros(3), np.array([0.0, 0.0, 1.0]))
    t_wall, _ = hit_plane(centre, flat, np.array([0.0, wall_y, 0.0]), np.array([0.0, -1.0, 0.0]))
    on_wall = t_wall < t
    t = np.where(on_wall, t_wall, t).reshape(h, w)
    normal = np.empty((h * w, 3))
    normal[:] = (0.0, 0.0, 1.0)
    normal[on_wall] = (0.0, -1.0, 0.0)
    normal = normal.reshape(h, w, 3)
    if not np.isfinite(t).all():
        raise ValueError(f"the camera {k} sees above the table and wall: use a narrower field of view")
    object_id = np.zeros((h, w), np.int32)
    for i, obj in enumerate(objects, start=1):
        c_world, radius = bounding_sphere(obj)
        window = pixel_box(rot.T @ (c_world - centre), radius, k)
        if window is None:
            continue
        ti, ni = hit_object(obj, centre, rays[window].reshape(-1, 3))
        shape = t[window].shape
        ti, ni = ti.reshape(shape), ni.reshape(shape + (3,))
        closer = ti < t[window]
        t[window] = np.where(closer, ti, t[window])
        normal[window] = np.where(closer[..., None], ni, normal[window])
        object_id[window] = np.where(closer, i, object_id[window])

    depth = t.astype(np.float32)
    normals_cam = (normal @ rot).astype(np.float32)  # world -> camera: R^T n, row-wise
    points = centre + t[..., None] * rays
    color = to_srgb8(rng, shade(rng, objects, object_id, points, normal, centre, light, wall_y))
    to_world = np.eye(4)
    to_world[:3, :3], to_world[:3, 3] = rot, centre
    for obj in objects:
        obj["albedo_srgb"] = [float(v) for v in obj["albedo_srgb"]]
        obj["material"] = dict((MIRROR if obj["kind"] == "box" else GLOSSY) if obj["shiny"] else ROUGH)
    raw, layers = simulate_rules_layers(_sensor_sample(k, depth, normals_cam, color, object_id, objects, to_world),
                                        seed=seed)
    has_raw = raw > 0
    shiny = np.isin(object_id, [i for i, o in enumerate(objects, start=1) if o["shiny"]])
    return AnalyticScene(
        intrinsics=k, color=color, depth=depth, normals=normals_cam, boundary=_boundary(depth, object_id),
        object_mask=object_id, specular_mask=shiny, raw_depth=raw, hole_mask=(depth > 0) & ~has_raw,
        wrong_mask=has_raw & (np.abs(raw - depth) > WRONG_DEPTH_M), reflection_mask=layers["mirror"] & has_raw,
        highlight_mask=layers["highlight_loss"], objects=objects, camera_to_world=to_world, seed=seed)


def _sensor_sample(k, depth, normals, color, object_id, objects, camera_to_world) -> dict:
    """The scene as the sensor model reads a rendered sample (:func:`simulate_rules`): the
    truth's passes, the camera's pose, and the table (z = 0, unbounded) and objects' materials."""
    return {
        "depth": depth, "normals": normals, "color": color, "mask": object_id.astype(np.uint8),
        "camera": {"intrinsics": k.to_dict(), "world_to_camera": np.linalg.inv(camera_to_world)},
        "scene": {"table": {"z": 0.0, "material": ROUGH},
                  "objects": [{"pass_index": i, "material": o["material"]} for i, o in enumerate(objects, start=1)]},
    }


def _boundary(depth: np.ndarray, object_id: np.ndarray) -> np.ndarray:
    """1 on both pixels of every 4-neighbour pair that lies on different surfaces (object ids)
    with depths more than BOUNDARY_REL_JUMP apart; contacts and creases are not boundaries. The
    surface test keeps the grazing far table, whose rows step by several %, off the map."""
    out = np.zeros(depth.shape, dtype=bool)
    for lo, hi in (((slice(None), slice(None, -1)), (slice(None), slice(1, None))),
                   ((slice(None, -1), slice(None)), (slice(1, None), slice(None)))):
        jump = np.abs(depth[hi] - depth[lo]) > BOUNDARY_REL_JUMP * np.minimum(depth[hi], depth[lo])
        edge = jump & (object_id[hi] != object_id[lo])
        out[lo] |= edge
        out[hi] |= edge
    return out.astype(np.float32)
