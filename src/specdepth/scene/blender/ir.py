"""The D435's two infrared views of a built scene, lit by its dot projector (the ``stereo`` level).

:func:`render_ir_pair` runs on the scene :func:`~specdepth.scene.blender.render.render_passes`
built and settled, and returns the left and right IR images, uint8 (H, W) greyscale: the input
of :func:`specdepth.sensor.stereo.stereo_raw_depth`. The model (metres, OpenCV camera axes, rig
from :class:`~specdepth.sensor.d435.D435Rig`): two pinhole imagers shifted along the colour
camera's x axis (an ideally rectified pair); a point spot light projecting :func:`dot_pattern`;
ambient IR, the colour render's luminance times ``AMBIENT_IR``, reprojected into each view
through the true depth (:func:`ambient_in_view`) when the colour passes are given, else rendered
with dimmed lights; one auto-exposure gain for both views, shot-like noise, 8 bits
(:func:`expose`). Each part, and why: ``docs/sensor/notes.md``, "The IR pair".

The scene is left modified (projector added, lights dimmed, compositor replaced); its camera
and resolution are restored. The temporary EXRs go to a private folder, removed afterwards.
"""

from __future__ import annotations

import functools
import math
import tempfile
from dataclasses import dataclass
from pathlib import Path

import bpy
import cv2
import numpy as np
from mathutils import Matrix
from scipy import ndimage

from specdepth.camera import Intrinsics
from specdepth.colorspace import srgb_to_linear
from specdepth.scene.blender.build import make_camera
from specdepth.scene.blender.cycles import configure_cycles, cycles_seed, depth_from_pass, pass_channels, render_exr
from specdepth.scene.description import camera_rotation
from specdepth.sensor.d435 import D435Rig, ir_intrinsics
from specdepth.sensor.rules import material_tables, mirror_strength
from specdepth.sensor.warp import warp_depth

#: Scale of the ambient IR: world, lights and emitters of the colour render are multiplied by it.
AMBIENT_IR = 0.08
#: Gaussian blur (colour pixels) of the reprojected ambient: no render noise, no reflections
#: painted on surfaces as texture (docs/sensor/notes.md).
AMBIENT_BLUR_PX = 2.0
#: Rec. 709 luminance weights (linear RGB), the IR reflectance of a material.
LUMA = np.array([0.2126, 0.7152, 0.0722])
#: Projector power, W (Blender's spot-light watts). A dot of pattern value 1 on a white matte
#: surface 0.5 m away then has radiance ~1, about the colour render's brightest table; only its
#: ratio to the dimmed ambient matters, since exposure is automatic.
PROJECTOR_POWER_W = 8.5


@dataclass(frozen=True)
class DotPattern:
    """The projector's random-dot image, in IR-pixel units (so it scales with the resolution)."""

    #: Dots per IR pixel of the view (0.06: ~6,100 dots at 424x240, ~1,150 at 160x120).
    density: float = 0.06
    #: Gaussian sigma of a dot, IR pixels (FWHM 1.9 px): sharper dots alias (docs/sensor/notes.md).
    sigma_px: float = 0.8
    #: Texels per IR pixel (dot centres on a 1/supersample grid).
    supersample: int = 3
    #: Extra view on each side, as a fraction of fx (horizontal) and of fy (vertical).
    margin: tuple[float, float] = (0.3, 0.1)
    #: Brightness range of the dots (peak values).
    brightness: tuple[float, float] = (0.5, 1.0)
    #: The pattern's seed (fixed: one pattern per camera).
    seed: int = 435


@dataclass(frozen=True)
class IRNoise:
    """Exposure and noise of the IR imagers, in 8-bit digital numbers (DN)."""

    #: Auto-exposure: the mean of the exposed 8-bit pair (or its ``exposure_percentile``) lands
    #: here (:func:`exposure_gain`).
    #: 96 DN = 0.375 of full scale: the D435 (D430 module) default preset's AE set point, 1536,
    #: read on a 12-bit scale.
    exposure_target_dn: float = 96.0
    #: None: expose on the mean (the D435's AE); a number: on that percentile instead.
    exposure_percentile: float | None = None
    #: Read noise, DN RMS.
    read_dn: float = 1.0
    #: Conversion gain, electrons per DN: shot-noise variance = I / conversion (I in DN).
    conversion: float = 25.0


def _k_key(k: Intrinsics) -> tuple:
    return (k.width, k.height, float(k.fx), float(k.fy), float(k.cx), float(k.cy))


@functools.lru_cache(maxsize=4)
def _pattern_cached(k_key: tuple, pattern: DotPattern):
    w, h, fx, fy, _, _ = k_key
    s = int(pattern.supersample)
    mx, my = pattern.margin
    # The image spans the IR view (edge to edge) plus the margins, symmetric about the axis.
    half_w = w / 2.0 + mx * fx
    half_h = h / 2.0 + my * fy
    tw, th = int(math.ceil(2 * half_w * s)), int(math.ceil(2 * half_h * s))
    rng = np.random.default_rng([pattern.seed, 0x1A5E])
    n = rng.poisson(pattern.density * (tw * th) / (s * s))
    img = np.zeros((th, tw), np.float64)
    ix = rng.integers(0, tw, n)
    iy = rng.integers(0, th, n)
    np.add.at(img, (iy, ix), rng.uniform(*pattern.brightness, n))
    sigma = pattern.sigma_px * s
    img = ndimage.gaussian_filter(img, sigma, mode="constant", truncate=3.0) * (2 * math.pi * sigma * sigma)
    img = np.clip(img, 0.0, 1.0).astype(np.float32)
    img.flags.writeable = False
    # Projector focal length in texels along x and y (same angular scale as the IR camera).
    return img, fx * s, fy * s


def dot_pattern(ir_k: Intrinsics, pattern: DotPattern = DotPattern()) -> tuple[np.ndarray, float, float]:
    """The projector image for IR intrinsics ``ir_k``: float32 (th, tw) in [0, 1], row 0 at the
    top, centred on the projector's axis, and its focal lengths (fx, fy) in texels. A ray with
    direction (x, y, 1) in the projector frame (OpenCV axes) hits texel column
    ``tw / 2 + fx * x`` and row ``th / 2 + fy * y`` (continuous coordinates, 0 = left/top edge)."""
    return _pattern_cached(_k_key(ir_k), pattern)


def _projector_image(img: np.ndarray) -> "bpy.types.Image":
    th, tw = img.shape
    # 8-bit: the pattern needs no more, at a quarter of a float image's memory.
    image = bpy.data.images.new("ir_dot_pattern", tw, th, alpha=False, float_buffer=False)
    image.colorspace_settings.name = "Non-Color"  # before the pixels: changing it resets them
    rgba = np.empty((th, tw, 4), np.float32)
    rgba[..., :3] = img[::-1, :, None]  # Blender's rows go bottom-up
    rgba[..., 3] = 1.0
    image.pixels.foreach_set(rgba.ravel())
    image.update()
    return image


def add_projector(scene, matrix_world: Matrix, ir_k: Intrinsics, pattern: DotPattern = DotPattern(),
                  power_w: float = PROJECTOR_POWER_W) -> "bpy.types.Object":
    """A spot light at ``matrix_world`` (Blender axes: -z forward, +y up) projecting
    :func:`dot_pattern`. Returns the light object."""
    img, pfx, pfy = dot_pattern(ir_k, pattern)
    th, tw = img.shape
    data = bpy.data.lights.new("ir_projector", "SPOT")
    data.energy = power_w
    data.color = (1.0, 1.0, 1.0)
    data.shadow_soft_size = 0.0  # a point source: sharp dots, sharp shadows
    data.spot_blend = 0.0
    half_diag = math.atan(math.hypot(tw / 2 / pfx, th / 2 / pfy))
    data.spot_size = min(math.pi, 2 * half_diag + math.radians(2))
    data.use_nodes = True
    nt = data.node_tree
    coords = nt.nodes.new("ShaderNodeTexCoord")
    sep = nt.nodes.new("ShaderNodeSeparateXYZ")
    nt.links.new(coords.outputs["Normal"], sep.inputs["Vector"])
    forward = nt.nodes.new("ShaderNodeMath")  # -z: the distance along the axis
    forward.operation = "MULTIPLY"
    forward.inputs[1].default_value = -1.0
    nt.links.new(sep.outputs["Z"], forward.inputs[0])
    plane = []
    for axis in ("X", "Y"):
        div = nt.nodes.new("ShaderNodeMath")
        div.operation = "DIVIDE"
        nt.links.new(sep.outputs[axis], div.inputs[0])
        nt.links.new(forward.outputs["Value"], div.inputs[1])
        plane.append(div)
    comb = nt.nodes.new("ShaderNodeCombineXYZ")
    nt.links.new(plane[0].outputs["Value"], comb.inputs["X"])
    nt.links.new(plane[1].outputs["Value"], comb.inputs["Y"])
    # (x, y) on the image plane (y up in Blender's frame) -> texture UV in [0, 1] (v up):
    # U = 0.5 + x * fx / tw, V = 0.5 + y_up * fy / th, which is dot_pattern's row mapping
    # since Blender stores the rows bottom-up.
    mapping = nt.nodes.new("ShaderNodeMapping")
    mapping.vector_type = "POINT"
    mapping.inputs["Scale"].default_value = (pfx / tw, pfy / th, 1.0)
    mapping.inputs["Location"].default_value = (0.5, 0.5, 0.0)
    nt.links.new(comb.outputs["Vector"], mapping.inputs["Vector"])
    tex = nt.nodes.new("ShaderNodeTexImage")
    tex.image = _projector_image(img)
    tex.interpolation = "Linear"
    tex.extension = "CLIP"  # black outside the pattern
    nt.links.new(mapping.outputs["Vector"], tex.inputs["Vector"])
    nt.links.new(tex.outputs["Color"], nt.nodes["Emission"].inputs["Color"])
    obj = bpy.data.objects.new("ir_projector", data)
    obj.matrix_world = matrix_world
    scene.collection.objects.link(obj)
    return obj


def dim_ambient(scene, factor: float, keep=()) -> None:
    """Multiply the world background, every light (but ``keep``) and every emission shader of
    the scene by ``factor``."""
    world = scene.world
    if world is not None and world.node_tree is not None:
        for node in world.node_tree.nodes:
            if node.bl_idname == "ShaderNodeBackground":
                node.inputs["Strength"].default_value *= factor
    keep = {o.name for o in keep}
    for obj in scene.objects:
        if obj.type == "LIGHT" and obj.name not in keep:
            obj.data.energy *= factor
    for mat in bpy.data.materials:
        if mat.node_tree is None:
            continue
        for node in mat.node_tree.nodes:
            if node.bl_idname == "ShaderNodeEmission":
                node.inputs["Strength"].default_value *= factor
            elif node.bl_idname == "ShaderNodeBsdfPrincipled":
                node.inputs["Emission Strength"].default_value *= factor


def _configure_ir_render(scene, samples: int, out_dir: Path) -> None:
    """Cycles settings for the IR views; complete, so that a scene rebuilt without the colour
    render (e.g. to re-simulate an existing sample) renders the same. No denoising: it wipes
    the dots."""
    # The light tree on: without it Cycles 5.0 rendered emissive meshes differently in fresh
    # processes (docs/scene/notes.md).
    configure_cycles(scene, samples, out_dir, "ir", (("Image", "Image", "RGBA"),), light_tree=True)


def _luminance_rgb(rgb: np.ndarray) -> np.ndarray:
    return np.asarray(rgb[..., :3], np.float64) @ LUMA


def ambient_in_view(color_lum: np.ndarray, color_depth: np.ndarray, color_k: Intrinsics, view_k: Intrinsics,
                    view_in_color_m) -> np.ndarray:
    """The colour render's luminance seen from another camera of the same orientation, centre
    ``view_in_color_m`` in the colour frame: each view pixel takes the colour pixel that sees
    its surface point (the colour depth, z-buffered into the view); background pixels look up
    their direction. Parts of the view outside the colour image (the D435's IR imagers see
    89 deg, its colour camera 69) take the nearest colour border pixel. float64 (view H, W)."""
    t = np.asarray(view_in_color_m, dtype=np.float64)
    depth = warp_depth(color_depth, color_k, view_k, t)
    rays = view_k.rays()
    has = depth > 0
    p = rays * np.where(has, depth, 1.0)[..., None]
    p = np.where(has[..., None], p + t, rays)  # colour-frame points (directions where no surface)
    zc = np.maximum(p[..., 2], 1e-9)
    mu = (color_k.fx * p[..., 0] / zc + color_k.cx).astype(np.float32)
    mv = (color_k.fy * p[..., 1] / zc + color_k.cy).astype(np.float32)
    return cv2.remap(color_lum.astype(np.float32), mu, mv, cv2.INTER_LINEAR,
                     borderMode=cv2.BORDER_REPLICATE).astype(np.float64)


def _ambient_source(passes: dict, description: dict | None = None) -> tuple[np.ndarray, np.ndarray]:
    """(blurred linear luminance, depth with 0 = none) of the colour view, from render_passes'
    dict ("rgb" linear float, "z" Cycles depth, "index") or a sample's ("color" uint8 sRGB,
    "depth", "mask").

    Mirror-like surfaces get no reprojected ambient (× 1 − mirror strength of their material,
    :func:`~specdepth.sensor.rules.mirror_strength`): what a mirror shows is the reflected
    scene, whose parallax is the reflected surface's, not the mirror's; pinned to the mirror's
    own depth it would be texture that matches at the mirror's depth, and the matcher would
    find the mirror instead of what it shows. The projector's dots it reflects are rendered."""
    if "rgb" in passes:
        lum, z = _luminance_rgb(passes["rgb"]), np.asarray(passes["z"])
        ids = passes.get("index")
    elif "color" in passes:
        lum, z = _luminance_rgb(srgb_to_linear(np.asarray(passes["color"]) / 255.0)), np.asarray(passes["depth"])
        ids = passes.get("mask")
    else:
        raise ValueError(f"passes need 'rgb' and 'z' (render_passes) or 'color' and 'depth' (a sample), "
                         f"got {sorted(passes)}")
    depth = depth_from_pass(z)
    if ids is not None and description is not None:
        ids = np.clip(np.round(np.nan_to_num(np.asarray(ids, dtype=np.float64))), 0, 255).astype(np.intp)
        if description.get("mode") == "material":
            ids = np.where(ids > 0, 1, 0)  # a material sample's mask is binary (255)
        metallic, roughness = material_tables(description)
        lum = lum * (1.0 - mirror_strength(metallic, roughness))[ids]
    return cv2.GaussianBlur(lum.astype(np.float32), (0, 0), AMBIENT_BLUR_PX), depth


def _luminance(channels: dict) -> np.ndarray:
    r, g, b = (c.astype(np.float64) for c in pass_channels(channels, "Image", "RGB"))
    return LUMA[0] * r + LUMA[1] * g + LUMA[2] * b


def ir_seed(description: dict, seed: int | None = None) -> int:
    """The IR pair's seed: ``seed`` if given, else from the description's (seed, index)."""
    return cycles_seed(description) if seed is None else int(seed)


def exposure_gain(lum: np.ndarray, noise: IRNoise = IRNoise()) -> float:
    """DN per unit of linear luminance ``lum`` (any shape): the gain that puts the mean of the
    clipped 8-bit image at ``noise.exposure_target_dn`` (an AE measures the image it outputs, so
    clipped dots do not count at their full brightness), or the ``exposure_percentile`` there."""
    x = np.sort(np.maximum(np.asarray(lum, dtype=np.float64).ravel(), 0.0))
    if noise.exposure_percentile is not None:
        return noise.exposure_target_dn / max(float(np.percentile(x, noise.exposure_percentile)), 1e-6)
    target, n = noise.exposure_target_dn, x.size
    below = np.concatenate([[0.0], np.cumsum(x)])  # below[j]: sum of the j darkest

    def clipped_mean(g: float) -> float:
        j = int(np.searchsorted(x, 255.0 / g, side="right"))  # pixels that do not clip
        return (g * below[j] + 255.0 * (n - j)) / n

    lo = target / max(float(below[-1] / n), 1e-12)  # the unclipped gain: its clipped mean <= target
    hi = lo
    while clipped_mean(hi) < target and hi < lo * 1e6:
        hi *= 2.0
    for _ in range(60):  # the clipped mean rises monotonically with the gain
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if clipped_mean(mid) < target else (lo, mid)
    return hi


def expose(left: np.ndarray, right: np.ndarray, seed: int, noise: IRNoise = IRNoise()):
    """Linear luminance pair -> uint8 pair: one auto-exposure gain for both views, shot-like
    Gaussian noise (variance read² + I / conversion, I in DN), rounding, clipping."""
    gain = exposure_gain(np.concatenate([left.ravel(), right.ravel()]), noise)
    rng = np.random.default_rng([int(seed), 0x12])
    out = []
    for img in (left, right):
        dn = np.maximum(img * gain, 0.0)
        sigma = np.sqrt(noise.read_dn**2 + dn / noise.conversion)
        dn = dn + sigma * rng.standard_normal(dn.shape)
        out.append(np.clip(np.round(dn), 0, 255).astype(np.uint8))
    return out[0], out[1]


def render_ir_pair(handles, description: dict, rig: D435Rig = D435Rig(), samples: int | None = None,
                   seed: int | None = None, *, passes: dict | None = None, pattern: DotPattern = DotPattern(),
                   ambient: float = AMBIENT_IR, noise: IRNoise = IRNoise(),
                   projector_power_w: float = PROJECTOR_POWER_W) -> tuple[np.ndarray, np.ndarray]:
    """Render the D435's left and right IR views of the built scene ``handles``.

    Args:
        handles: what :func:`~specdepth.scene.blender.render.render_passes` returned (the
            scene still alive in bpy; the colour render already done).
        description: the scene description it was built from (camera pose, preset, seed).
        rig: the stereo rig (offsets in the colour camera frame).
        samples: Cycles samples per pixel; default the description's render samples.
        seed: the pair's seed (Cycles and sensor noise); default from (seed, index), so the
            same description gives the same bytes.
        passes: the colour view, either render_passes' dict (``"rgb"`` linear float, ``"z"``
            depth pass) or a sample's (``"color"`` uint8 sRGB, ``"depth"`` metres, 0 = none):
            the ambient IR is then reprojected from it (recommended: docs/sensor/notes.md);
            None renders the dimmed lights in Cycles instead (noisier).
        pattern, ambient, noise, projector_power_w: the projector image, the ambient scale,
            exposure and sensor noise, the projector's power (docs/sensor/notes.md).

    Returns:
        (ir_left, ir_right): uint8 (H, W) each, the IR imagers' pixels
        (:func:`~specdepth.sensor.d435.ir_intrinsics` of the colour camera and preset).
    """
    scene = handles.scene
    cam = description["camera"]
    k = cam["intrinsics"]
    color_k = Intrinsics(*(k[key] for key in ("width", "height", "fx", "fy", "cx", "cy")))
    ir_k = ir_intrinsics(color_k, cam.get("preset"))
    r = camera_rotation(cam)  # world-from-camera, OpenCV axes
    pos = np.asarray(cam["position"], float)
    look = np.asarray(cam["look_at"], float)
    seed = ir_seed(description, seed)
    samples = int(description["render"]["samples"] if samples is None else samples)

    m = np.eye(4)
    m[:3, :3] = r @ np.diag([1.0, -1.0, -1.0])  # Blender axes
    m[:3, 3] = pos + r @ rig.projector_in_color_m
    projector = add_projector(scene, Matrix(m.tolist()), ir_k, pattern, projector_power_w)
    reproject = passes is not None
    dim_ambient(scene, 0.0 if reproject else ambient, keep=(projector,))
    if reproject:
        color_lum, color_depth = _ambient_source(passes, description)
        if color_depth.shape != color_k.shape:
            raise ValueError(f"passes are {color_depth.shape}, the colour camera {color_k.shape}")

    old_camera = scene.camera
    old_res = (scene.render.resolution_x, scene.render.resolution_y)
    views = []
    try:
        with tempfile.TemporaryDirectory(prefix="specdepth-ir-") as work:
            work = Path(work)
            _configure_ir_render(scene, samples, work)
            for i, offset in enumerate((np.asarray(rig.left_ir_in_color_m, float), rig.right_ir_in_color_m)):
                shift = r @ offset  # along the camera's x axis, in world coordinates
                make_camera({"intrinsics": ir_k.to_dict(), "position": (pos + shift).tolist(),
                             "look_at": (look + shift).tolist(), "up": cam["up"]})
                scene.cycles.seed = int((seed * 2 + 1 + i) % (2**31 - 1))
                lum = _luminance(render_exr(work, "IR"))
                if lum.shape != ir_k.shape:
                    raise RuntimeError(f"IR render is {lum.shape}, expected {ir_k.shape}")
                if reproject:
                    lum = lum + ambient * ambient_in_view(color_lum, color_depth, color_k, ir_k, offset)
                views.append(lum)
    finally:
        scene.camera = old_camera
        scene.render.resolution_x, scene.render.resolution_y = old_res
    return expose(views[0], views[1], seed, noise)
