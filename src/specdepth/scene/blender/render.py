"""Render one scene description into one sample folder (atomically).

Files written (conventions: :mod:`specdepth`):
- ``color.png``: uint8 sRGB (the linear render through the plain sRGB transfer curve, which is
  Blender's "Standard" view transform), 3 channels; with ``render.color_stream`` (tabletop
  mode's default) through the D435 colour-stream model (:mod:`specdepth.sensor.color_stream`).
- ``depth.exr``: planar z in metres, float32, channel Z; 0 = background (no surface).
- ``normals.exr``: OpenCV camera-frame unit normals towards the camera, float32 R, G, B. Surface
  pixels come from Cycles' normal pass (averaged over the pixel's samples, renormalised);
  background pixels get the inward normal of a large sphere around the scene, so no pixel is
  empty.
- ``mask.png``: uint8 instance ids (the object-index pass = ``pass_index``), 0 = table/background.
- ``material_class.png``: uint8 material class per pixel (:mod:`specdepth.scene.material_class`:
  0 table/background, 1 diffuse, 2 specular, 3 transparent), from the mask and the materials.
- ``depth_behind.exr`` (only when the scene has transparent objects): planar z of the first
  non-transparent surface along each pixel's straight ray, metres, 0 = background: a second
  depth render with the transparent objects hidden, equal to ``depth.exr`` off their pixels.
- ``boundary.png``: uint8, 255 on depth boundaries: both pixels of every 4-neighbour pair whose
  depths differ by more than 2 % of the smaller one (or where one side is background), and of
  every pair with two different non-zero instance ids.
- ``camera.json``: intrinsics {width, height, fx, fy, cx, cy} and ``world_to_camera`` (4x4,
  OpenCV axes).
- ``scene.json``: the description plus ``settled`` (each object's final pose and rest motion)
  and ``settle_frames_simulated`` (the physics frames run until the objects were at rest).
- material mode only: ``material.json`` {"base_color": [r, g, b], "metallic", "roughness"}
  (linear, in [0, 1]: the object's Principled BSDF inputs) and ``mask.png`` binary (255 = the
  object) instead of ids.
- with ``render.sensor`` (:mod:`specdepth.sensor`): ``raw_depth.png``, the D435's simulated raw
  depth aligned to the colour camera (uint16, 1 unit = 1 mm, 0 = no depth), by rules or by
  stereo matching of the rendered IR pair; ``ir_left.png`` / ``ir_right.png`` (uint8) with
  ``keep_ir``.

On glass, depth, normals and index are the first surface the camera ray meets (the outer
wall). Depth and object index in Cycles come from each pixel's first camera sample, which the pixel
filter jitters (by default up to 1.5 px): they are exact for *a* point in the pixel's footprint.
"""

from __future__ import annotations

import json
import os
import secrets
import shutil
import tempfile
from pathlib import Path

import bpy
import numpy as np

from specdepth.colorspace import linear_to_srgb
from specdepth.io.boundaries import write_boundaries_png
from specdepth.io.color import write_color
from specdepth.io.depth import write_depth_exr
from specdepth.io.exr import read_exr
from specdepth.io.normals import write_normals_exr
from specdepth.jsonfile import write_json
from specdepth.scene.blender.build import build_scene, object_poses
from specdepth.scene.description import camera_rotation, description_to_json
from specdepth.scene.material_class import TRANSPARENT, class_map, material_class
from specdepth.sensor.color_stream import apply_color_stream, color_stream_rng, params_from_json

BOUNDARY_RELATIVE_JUMP = 0.02  # across an instance change
SELF_OCCLUSION_JUMP = 0.10  # within one instance
#: Cycles' normal pass varies by ~5e-8 between identical renders (depth and index do not):
#: normals are quantised to this step so that a sample renders to the same bytes.
NORMAL_STEP = 1e-4
#: Depth-pass values at or beyond this are background (Cycles writes a huge value there).
BACKGROUND_DEPTH_M = 1e5
THREADS = 2


def cycles_seed(description: dict) -> int:
    """Cycles' noise seed from (seed, index), so the same description renders the same."""
    return int((description["seed"] * 1_000_003 + description["index"] * 7919) % (2**31 - 1))


def _configure_render(scene, description: dict, pass_dir: Path) -> None:
    r = description["render"]
    if r["engine"] != "CYCLES":
        raise NotImplementedError(f"render engine {r['engine']!r}: only CYCLES is supported")
    scene.render.engine = "CYCLES"
    c = scene.cycles
    c.device = "CPU"
    c.samples = int(r["samples"])
    c.use_adaptive_sampling = False  # measured: no gain at 16 samples (threshold 0.01 / 0.02)
    # Cost settings (256x256, 16 samples, denoise; CPU-s of the render, 3 default scenes):
    # light tree off 6.83 -> 5.35, then the denoiser's FAST prefilter (colour and the albedo /
    # normal guides denoised together instead of the guides first) 5.35 -> 3.91. sRGB RMSE
    # against a 64-sample render, 0-255 scale: default 2.34, both 2.86.
    # Without the light tree, Cycles 5.0 rendered scenes with emissive *meshes* differently in
    # fresh processes (pixels up to 209 levels apart); since the emitters are Blender lights
    # (build.make_light), 14 scenes of every environment kind gave identical bytes in 3 fresh
    # processes each.
    c.use_light_tree = False
    c.use_denoising = bool(r["denoise"])
    if r["denoise"]:
        c.denoiser = "OPENIMAGEDENOISE"
        c.denoising_input_passes = "RGB_ALBEDO_NORMAL"
        c.denoising_prefilter = "FAST"
    c.seed = cycles_seed(description)
    c.use_animated_seed = False
    scene.render.threads_mode = "FIXED"
    scene.render.threads = THREADS
    scene.render.use_persistent_data = False
    scene.render.film_transparent = False
    scene.view_settings.view_transform = "Standard"
    scene.view_settings.look = "None"
    vl = scene.view_layers[0]
    vl.use_pass_combined = True
    vl.use_pass_z = True
    vl.use_pass_normal = True
    vl.use_pass_object_index = True
    passes_to_exr(scene, pass_dir, "passes", (("Image", "Image", "RGBA"), ("Depth", "Depth", "FLOAT"),
                                              ("Normal", "Normal", "VECTOR"), ("IndexOB", "Object Index", "FLOAT")))


def passes_to_exr(scene, out_dir: Path, file_name: str, passes) -> None:
    """Compositor: the render layer's ``passes`` ((EXR layer name, render-layer socket, kind)
    triples) into one float32 multilayer EXR ``out_dir/<file_name>*.exr`` per render."""
    ng = bpy.data.node_groups.new(f"specdepth_{file_name}", "CompositorNodeTree")
    scene.compositing_node_group = ng
    scene.render.use_compositing = True
    rl = ng.nodes.new("CompositorNodeRLayers")
    fo = ng.nodes.new("CompositorNodeOutputFile")
    fo.format.media_type = "MULTI_LAYER_IMAGE"
    fo.format.file_format = "OPEN_EXR_MULTILAYER"
    fo.format.color_depth = "32"
    fo.format.exr_codec = "NONE"  # a temporary file, read back at once: skip compression
    fo.directory = str(out_dir)
    fo.file_name = file_name
    for name, socket, kind in passes:
        fo.file_output_items.new(kind, name)
        ng.links.new(rl.outputs[socket], fo.inputs[name])


def _pick(channels: dict, layer: str, suffixes) -> list[np.ndarray]:
    out = []
    for s in suffixes:
        hits = [k for k in channels if k.endswith(f"{layer}.{s}") or k == f"{layer}.{s}"]
        if not hits:
            raise RuntimeError(f"pass {layer}.{s} missing from the EXR (channels: {sorted(channels)})")
        out.append(channels[hits[0]])
    return out


def _srgb8(linear: np.ndarray) -> np.ndarray:
    return np.round(linear_to_srgb(linear) * 255.0).astype(np.uint8)


def boundaries(depth: np.ndarray, ids: np.ndarray, rel: float = BOUNDARY_RELATIVE_JUMP,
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
        bpy.ops.render.render(write_still=False)
    finally:
        for obj in hidden:
            obj.hide_render = False
        scene.cycles.samples, scene.cycles.use_denoising = saved
    files = sorted(out_dir.glob("*.exr"))
    if not files:
        raise RuntimeError(f"Blender wrote no depth EXR into {out_dir}")
    (z,) = _pick(read_exr(files[0]), "Depth", ["V"])
    return np.where(np.isfinite(z) & (z > 0) & (z < BACKGROUND_DEPTH_M), z, 0).astype(np.float32)


def render_passes(description: dict, work_dir: Path):
    """Build, settle and render; return (handles, dict of numpy passes)."""
    handles = build_scene(description)
    scene = handles.scene
    pass_dir = work_dir / "passes"
    pass_dir.mkdir()
    _configure_render(scene, description, pass_dir)
    bpy.ops.render.render(write_still=False)
    files = sorted(pass_dir.glob("*.exr"))
    if not files:
        raise RuntimeError(f"Blender wrote no pass EXR into {pass_dir}")
    ch = read_exr(files[0])
    rgb = np.stack(_pick(ch, "Image", "RGB"), axis=-1)
    (z,) = _pick(ch, "Depth", ["V"])
    normal_world = np.stack(_pick(ch, "Normal", "XYZ"), axis=-1)
    (idx,) = _pick(ch, "IndexOB", ["V"])
    behind = render_depth_behind_transparent(handles, description, work_dir)
    return handles, {"rgb": rgb, "z": z, "normal_world": normal_world, "index": idx, "z_behind": behind}


def simulate_sensor(handles, description: dict, sample: dict, folder: Path, level: str, keep_ir: bool = False) -> None:
    """Write the D435 simulation of a rendered sample into ``folder``
    (:mod:`specdepth.sensor.outputs`): level "rules" from the passes in ``sample``
    (:func:`~specdepth.sensor.rules.simulate_rules`), "stereo" from the IR pair of the built
    scene ``handles`` (:func:`~specdepth.scene.blender.ir.render_ir_pair`, matched by
    :func:`~specdepth.sensor.stereo.stereo_raw_depth`)."""
    from specdepth.camera.intrinsics import intrinsics_from_dict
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
        z = p["z"].astype(np.float32)
        has = np.isfinite(z) & (z > 0) & (z < BACKGROUND_DEPTH_M)
        depth = np.where(has, z, 0).astype(np.float32)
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
        color = _srgb8(p["rgb"])
        stream = description["render"].get("color_stream")
        if stream:  # the photo a D435 would give; the sensor model sees it too, as on a rerun
            color = apply_color_stream(color, color_stream_rng(description["seed"], description["index"]),
                                       params_from_json(stream))
        write_color(tmp / "color.png", color)
        write_depth_exr(tmp / "depth.exr", depth)
        write_normals_exr(tmp / "normals.exr", normals)
        material_mode = description["mode"] == "material"
        write_color(tmp / "mask.png", np.where(ids > 0, 255, 0).astype(np.uint8) if material_mode else ids)
        write_boundaries_png(tmp / "boundary.png", boundaries(depth, ids).astype(np.float32))
        classes = class_map(ids, description)
        write_color(tmp / "material_class.png", classes)
        depth_behind = depth
        if p["z_behind"] is not None:  # the truth off the glass; the second render on it
            depth_behind = np.where(classes == TRANSPARENT, p["z_behind"], depth).astype(np.float32)
            write_depth_exr(tmp / "depth_behind.exr", depth_behind)
        (tmp / "camera.json").write_text(json.dumps(camera_json(cam), indent=2) + "\n")
        scene = dict(description) | {"settled": object_poses(handles),
                                     "settle_frames_simulated": handles.settle_frames_run}
        (tmp / "scene.json").write_text(description_to_json(scene))
        if material_mode:
            m = description["objects"][0]["material"]
            write_json(tmp / "material.json", {"base_color": [float(c) for c in m["base_color"]],
                                               "metallic": float(m["metallic"]), "roughness": float(m["roughness"])})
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
