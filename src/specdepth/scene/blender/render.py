"""Render one scene description into one sample folder, atomically (:func:`render_sample`).

The colour render (:func:`render_passes`: Cycles' colour, depth, normal and object-index
passes) becomes the sample's parts (:mod:`specdepth.scene.sample`): colour through the plain
sRGB curve (Blender's "Standard" view), then the D435 colour-stream model where the description
asks for it; OpenCV camera-frame normals, background pixels given the inward normal of a large
sphere around the scene so that no pixel is empty; :func:`boundaries`; material classes from the
mask and the materials; with transparent objects, a second depth render with them hidden
(:func:`render_depth_behind_transparent`); with ``render.sensor``, the D435's raw depth
(:func:`simulate_sensor`: by rules, or by stereo matching of the rendered IR pair).

On glass, depth, normals and index are the first surface the camera ray meets (the outer wall).
Depth and index come from each pixel's first camera sample, which the pixel filter jitters (by
default up to 1.5 px): exact for *a* point in the pixel's footprint. Each file: docs/scene/formats.md.
"""

from __future__ import annotations

import os
import secrets
import shutil
import tempfile
from pathlib import Path

import bpy
import numpy as np

from specdepth.colorspace import linear_to_srgb8
from specdepth.scene.blender.build import build_scene, object_poses
from specdepth.scene.blender.cycles import configure_cycles, cycles_seed, depth_from_pass, pass_channels, passes_to_exr, render_exr
from specdepth.scene.description import camera_rotation
from specdepth.truth import TRANSPARENT, class_map, material_class
from specdepth.scene.sample import write_sample
from specdepth.sensor.color_stream import apply_color_stream, color_stream_rng, params_from_json
from specdepth.truth import BOUNDARY_REL_JUMP

#: Relative depth jump that makes a boundary within one instance (self-occlusion); across an
#: instance change the shared :data:`specdepth.truth.BOUNDARY_REL_JUMP` applies.
SELF_OCCLUSION_JUMP = 0.10
#: Cycles' normal pass is not bit-stable between identical renders (depth and index are):
#: normals are quantised to this step so that a sample renders to the same bytes.
NORMAL_STEP = 1e-4
#: The colour render's passes: (EXR layer, render-layer socket, kind).
COLOR_PASSES = (("Image", "Image", "RGBA"), ("Depth", "Depth", "FLOAT"), ("Normal", "Normal", "VECTOR"),
                ("IndexOB", "Object Index", "FLOAT"))


def _configure_render(scene, description: dict, pass_dir: Path) -> None:
    r = description["render"]
    if r["engine"] != "CYCLES":
        raise NotImplementedError(f"render engine {r['engine']!r}: only CYCLES is supported")
    # No adaptive sampling, the light tree off and the FAST denoising prefilter: cheaper at the
    # same quality (docs/scene/notes.md, "Cycles settings").
    configure_cycles(scene, r["samples"], pass_dir, "passes", COLOR_PASSES, light_tree=False,
                     denoise=r["denoise"])
    scene.cycles.seed = cycles_seed(description)
    scene.view_settings.view_transform = "Standard"
    scene.view_settings.look = "None"


def boundaries(depth: np.ndarray, ids: np.ndarray, rel: float = BOUNDARY_REL_JUMP,
               self_rel: float = SELF_OCCLUSION_JUMP) -> np.ndarray:
    """bool (H, W), both pixels of each 4-neighbour pair on a depth boundary: surface against
    background; a change of instance with a depth jump > ``rel`` (silhouettes against the table
    and between objects) or between two different objects; within one instance, a jump
    > ``self_rel`` (self-occlusion: a torus's hole, a mug's handle). The larger same-instance
    threshold keeps the grazing far table, whose depth grows several % per pixel at low
    resolution, from counting as a boundary."""
    out = np.zeros(depth.shape, dtype=bool)
    for axis in (0, 1):
        a = [slice(None)] * 2
        b = [slice(None)] * 2
        a[axis], b[axis] = slice(None, -1), slice(1, None)
        za, zb = depth[tuple(a)], depth[tuple(b)]
        ia, ib = ids[tuple(a)], ids[tuple(b)]
        both = (za > 0) & (zb > 0)
        jump = np.abs(za - zb) / np.where(both, np.minimum(za, zb), 1.0)
        same = ia == ib
        edge = (za > 0) != (zb > 0)
        edge |= both & ~same & ((jump > rel) | ((ia > 0) & (ib > 0)))
        edge |= both & same & (jump > self_rel)
        out[tuple(a)] |= edge
        out[tuple(b)] |= edge
    return out


def _background_normals(camera: dict, shape, scene_radius: float) -> np.ndarray:
    """Camera-frame normals of the inside of a sphere (centre look_at, radius scene_radius)."""
    k = camera["intrinsics"]
    h, w = shape
    r = camera_rotation(camera)
    u, v = np.meshgrid(np.arange(w, dtype=float), np.arange(h, dtype=float))
    rays = np.stack([(u - k["cx"]) / k["fx"], (v - k["cy"]) / k["fy"], np.ones_like(u)], axis=-1)
    rays /= np.linalg.norm(rays, axis=-1, keepdims=True)
    o = r.T @ (np.asarray(camera["look_at"], float) - np.asarray(camera["position"], float))  # centre, cam frame
    # |t d - o| = R, t > 0: t = d.o + sqrt((d.o)^2 - |o|^2 + R^2)
    do = rays @ o
    t = do + np.sqrt(np.maximum(do * do - o @ o + scene_radius**2, 0.0))
    p = rays * t[..., None]
    n = (o - p) / scene_radius
    return (n / np.linalg.norm(n, axis=-1, keepdims=True)).astype(np.float32)


def camera_json(camera: dict) -> dict:
    r = camera_rotation(camera)
    m = np.eye(4)
    m[:3, :3] = r.T
    m[:3, 3] = -r.T @ np.asarray(camera["position"], dtype=float)
    k = camera["intrinsics"]
    return {"intrinsics": {key: k[key] for key in ("width", "height", "fx", "fy", "cx", "cy")},
            "world_to_camera": m.tolist(), "convention": "OpenCV: x right, y down, z forward"}


def render_depth_behind_transparent(handles, description: dict, work_dir: Path) -> np.ndarray | None:
    """Planar depth (float32 (H, W) metres, 0 = background) of the scene with its transparent
    objects hidden, or None when it has none: one sample per pixel, depth pass only. The
    objects are shown again afterwards."""
    hidden = [obj for obj, o in zip(handles.objects, description["objects"])
              if material_class(o["material"]) == TRANSPARENT]
    if not hidden:
        return None
    scene = handles.scene
    saved = (scene.cycles.samples, scene.cycles.use_denoising)
    out_dir = work_dir / "behind"
    out_dir.mkdir()
    passes_to_exr(scene, out_dir, "behind", (("Depth", "Depth", "FLOAT"),))
    scene.cycles.samples, scene.cycles.use_denoising = 1, False
    for obj in hidden:
        obj.hide_render = True
    try:
        channels = render_exr(out_dir, "depth")
    finally:
        for obj in hidden:
            obj.hide_render = False
        scene.cycles.samples, scene.cycles.use_denoising = saved
    (z,) = pass_channels(channels, "Depth", ["V"])
    return depth_from_pass(z)


def render_passes(description: dict, work_dir: Path):
    """Build, settle and render; return (handles, dict of numpy passes)."""
    handles = build_scene(description)
    scene = handles.scene
    pass_dir = work_dir / "passes"
    pass_dir.mkdir()
    _configure_render(scene, description, pass_dir)
    ch = render_exr(pass_dir, "pass")
    rgb = np.stack(pass_channels(ch, "Image", "RGB"), axis=-1)
    (z,) = pass_channels(ch, "Depth", ["V"])
    normal_world = np.stack(pass_channels(ch, "Normal", "XYZ"), axis=-1)
    (idx,) = pass_channels(ch, "IndexOB", ["V"])
    behind = render_depth_behind_transparent(handles, description, work_dir)
    return handles, {"rgb": rgb, "z": z, "normal_world": normal_world, "index": idx, "z_behind": behind}


def simulate_sensor(handles, description: dict, sample: dict, folder: Path, level: str, keep_ir: bool = False) -> None:
    """Write the D435 simulation of a rendered sample into ``folder``
    (:mod:`specdepth.sensor.outputs`): level "rules" from the passes in ``sample``
    (:func:`~specdepth.sensor.rules.simulate_rules`), "stereo" from the IR pair of the built
    scene ``handles`` (:func:`~specdepth.scene.blender.ir.render_ir_pair`, matched by
    :func:`~specdepth.sensor.stereo.stereo_raw_depth`)."""
    from specdepth.io.intrinsics import intrinsics_from_dict
    from specdepth.scene.blender.ir import render_ir_pair
    from specdepth.sensor import D435Rig
    from specdepth.sensor.d435 import ir_intrinsics_of
    from specdepth.sensor.outputs import write_sensor_outputs
    from specdepth.sensor.rules import RulesParams, simulate_rules
    from specdepth.sensor.stereo import SGBMParams, stereo_raw_depth

    rig = D435Rig()
    if level == "rules":
        params = RulesParams()
        write_sensor_outputs(folder, simulate_rules(sample, rig, params), level, rig, params,
                             ir=ir_intrinsics_of(description["camera"]))
    elif level == "stereo":
        cam = description["camera"]
        params = SGBMParams()
        left, right = render_ir_pair(handles, description, rig, passes=sample)  # ambient IR from the colour pass
        raw = stereo_raw_depth(left, right, intrinsics_from_dict(cam["intrinsics"]), cam.get("preset"), rig, params)
        write_sensor_outputs(folder, raw, level, rig, params, (left, right) if keep_ir else None,
                             ir=ir_intrinsics_of(cam))
    else:
        raise ValueError(f"sensor level must be 'rules' or 'stereo', got {level!r}")


def rebuild_settled(scene_json: dict):
    """Rebuild a rendered sample's scene (its ``scene.json``: description + ``settled``) with
    the objects at their settled poses, without running the physics again. Returns handles."""
    description = {k: v for k, v in scene_json.items() if k not in ("settled", "settle_frames_simulated")}
    handles = build_scene(description, simulate=False)
    poses = {p["pass_index"]: p for p in scene_json.get("settled", [])}
    for obj in handles.objects:
        pose = poses.get(int(obj.pass_index))
        if pose is not None:
            obj.location = pose["position"]
            obj.rotation_mode = "QUATERNION"
            obj.rotation_quaternion = pose["rotation_quat_wxyz"]
    bpy.context.view_layer.update()
    return description, handles


def resimulate_stereo(folder: str | Path, keep_ir: bool = False) -> None:
    """(Re)write the stereo level's outputs of an existing sample folder: rebuild its settled
    scene in Blender, render the IR pair, match. Files are replaced atomically."""
    from specdepth.scene.sample import read_sample

    folder = Path(folder)
    sample = read_sample(folder)
    description, handles = rebuild_settled(sample["scene"])
    simulate_sensor(handles, description, sample, folder, "stereo", keep_ir)


def render_sample(description: dict, out_dir: str | Path) -> Path:
    """Render ``description`` into the folder ``out_dir`` (which must not exist yet); the
    folder appears complete or not at all. Returns the folder."""
    out_dir = Path(out_dir)
    if out_dir.exists():
        raise FileExistsError(f"{out_dir}: already exists")
    out_dir.parent.mkdir(parents=True, exist_ok=True)
    tmp = out_dir.with_name(f".{out_dir.name}.tmp-{secrets.token_hex(4)}")
    tmp.mkdir()
    try:
        with tempfile.TemporaryDirectory(prefix="specdepth-passes-") as work:
            handles, p = render_passes(description, Path(work))
        cam = description["camera"]
        k = cam["intrinsics"]
        depth = depth_from_pass(p["z"].astype(np.float32))
        has = depth > 0
        # World normals -> OpenCV camera frame: n_cam = R_cv^T n_world (DESIGN's (n @ R) * [1,-1,-1]).
        n = p["normal_world"].astype(np.float64) @ camera_rotation(cam)
        norm = np.linalg.norm(n, axis=-1, keepdims=True)
        surface = has & (norm[..., 0] > 1e-6)
        n = np.where(surface[..., None], n / np.maximum(norm, 1e-12), 0.0)
        distance = float(np.linalg.norm(np.subtract(cam["look_at"], cam["position"])))
        bg = _background_normals(cam, depth.shape, max(10.0, 4 * distance))
        normals = np.where(surface[..., None], n, bg)
        normals = (np.round(normals / NORMAL_STEP) * NORMAL_STEP).astype(np.float32)
        ids = np.where(has, np.round(p["index"]), 0).astype(np.uint8)
        color = linear_to_srgb8(p["rgb"])
        stream = description["render"].get("color_stream")
        if stream:  # the photo a D435 would give; the sensor model sees it too, as on a rerun
            color = apply_color_stream(color, color_stream_rng(description["seed"], description["index"]),
                                       params_from_json(stream))
        material_mode = description["mode"] == "material"
        classes = class_map(ids, description)
        depth_behind = depth
        if p["z_behind"] is not None:  # the truth off the glass; the second render on it
            depth_behind = np.where(classes == TRANSPARENT, p["z_behind"], depth).astype(np.float32)
        scene = dict(description) | {"settled": object_poses(handles),
                                     "settle_frames_simulated": handles.settle_frames_run}
        files = {"color": color, "depth": depth, "normals": normals,
                 "mask": np.where(ids > 0, 255, 0).astype(np.uint8) if material_mode else ids,
                 "boundary": boundaries(depth, ids), "material_class": classes, "camera": camera_json(cam),
                 "scene": scene}
        if p["z_behind"] is not None:
            files["depth_behind"] = depth_behind
        if material_mode:
            m = description["objects"][0]["material"]
            files["material"] = {"base_color": [float(c) for c in m["base_color"]],
                                 "metallic": float(m["metallic"]), "roughness": float(m["roughness"])}
        write_sample(tmp, files)
        sensor = description["render"].get("sensor")
        if sensor:
            sample = {"color": color, "depth": depth, "normals": normals, "mask": ids,
                      "material_class": classes, "depth_behind": depth_behind,
                      "camera": camera_json(cam), "scene": scene}
            simulate_sensor(handles, description, sample, tmp, sensor["level"], bool(sensor.get("keep_ir")))
        assert depth.shape == (k["height"], k["width"])
        os.replace(tmp, out_dir)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise
    return out_dir
