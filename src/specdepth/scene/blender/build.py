"""Build one scene description (:mod:`specdepth.scene.description`) in a fresh bpy scene.

Only this sub-package imports ``bpy``. :func:`build_scene` empties Blender, makes the table,
the objects (meshes built with bmesh and scaled so that their bounding box is exactly
``dimensions`` with its centre at the object origin), the materials, the world, the lights and
the camera, and -- in tabletop mode -- settles the dynamic objects with rigid-body physics and
keeps their final poses (:func:`settle`).
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass, field

import bpy  # noqa: I001 - must come first: bmesh and mathutils exist only after bpy is imported
import bmesh
import numpy as np
from mathutils import Matrix, Quaternion, Vector

from specdepth.scene import catalog
from specdepth.scene import sampling as _physics_defaults  # the settle's parameters, for old descriptions
from specdepth.scene.description import camera_rotation
from specdepth.scene.vessels import vessel_shells

#: Rigid-body collision margin (metres). Blender's default (0.04) is bigger than the objects.
COLLISION_MARGIN_M = 0.0005
#: Frames at the end of the settle whose motion says whether an object is at rest.
REST_WINDOW_FRAMES = 10
#: The table is a slab this thick (metres) below its top plane.
TABLE_THICKNESS_M = 0.05


@dataclass
class SceneHandles:
    """What :func:`build_scene` made: the bpy objects by role, plus the physics report."""

    scene: "bpy.types.Scene"
    camera: "bpy.types.Object"
    table: "bpy.types.Object"
    objects: list = field(default_factory=list)  # in description order
    #: per object (description order): max displacement (m) of its centre over the last
    #: REST_WINDOW_FRAMES frames of the settle, 0 for static objects.
    rest_displacement_m: list = field(default_factory=list)
    #: per object: max rotation (deg) over the same window.
    rest_rotation_deg: list = field(default_factory=list)
    #: frames the settle simulated (settle_frames, or more until at rest; 0 without physics).
    settle_frames_run: int = 0


# ----------------------------------------------------------------------------------- meshes


def _bm_torus(bm, major: float, minor: float, n_major: int = 48, n_minor: int = 16) -> None:
    verts = []
    for i in range(n_major):
        a = 2 * math.pi * i / n_major
        ring = []
        for j in range(n_minor):
            b = 2 * math.pi * j / n_minor
            r = major + minor * math.cos(b)
            ring.append(bm.verts.new((r * math.cos(a), r * math.sin(a), minor * math.sin(b))))
        verts.append(ring)
    for i in range(n_major):
        for j in range(n_minor):
            a, b = verts[i], verts[(i + 1) % n_major]
            bm.faces.new((a[j], b[j], b[(j + 1) % n_minor], a[(j + 1) % n_minor]))


def _bm_tube(bm, outer: float, inner: float, height: float, n: int = 48) -> None:
    """A cylinder of radius ``outer`` with a coaxial through-hole of radius ``inner``."""
    rings = []
    for r, z in ((outer, -height / 2), (outer, height / 2), (inner, height / 2), (inner, -height / 2)):
        rings.append([bm.verts.new((r * math.cos(2 * math.pi * i / n), r * math.sin(2 * math.pi * i / n), z))
                      for i in range(n)])
    for k in range(4):  # outer wall, top annulus, inner wall, bottom annulus
        a, b = rings[k], rings[(k + 1) % 4]
        for i in range(n):
            bm.faces.new((a[i], a[(i + 1) % n], b[(i + 1) % n], b[i]))


def _bm_lathe(bm, profile, n: int = 48) -> None:
    """Revolve ``profile`` [(r, z), ...] about the z axis (``n`` segments). Points with r == 0
    (the ends of a closed profile) become single pole vertices. Walk the profile with the
    solid on its left (outward normals): from the bottom pole outwards and up, e.g. the outer
    wall upwards, then the inner wall downwards."""
    angles = [2 * math.pi * i / n for i in range(n)]
    rings = []
    for r, z in profile:
        if r <= 1e-9:
            rings.append([bm.verts.new((0.0, 0.0, z))] * n)
        else:
            rings.append([bm.verts.new((r * math.cos(a), r * math.sin(a), z)) for a in angles])
    for a, b in zip(rings[:-1], rings[1:]):
        for i in range(n):
            quad = (a[i], a[(i + 1) % n], b[(i + 1) % n], b[i])
            verts = [v for k, v in enumerate(quad) if v not in quad[:k]]  # poles: triangles
            if len(verts) >= 3:
                bm.faces.new(verts)


def _arc(cr, cz, rr, rz, t0, t1, k):
    """k + 1 points (r, z) of the ellipse (cr + rr cos t, cz + rz sin t), t from t0 to t1."""
    return [(cr + rr * math.cos(t0 + (t1 - t0) * i / k), cz + rz * math.sin(t0 + (t1 - t0) * i / k))
            for i in range(k + 1)]


def _bm_handle(bm, centre, major: float, minor: float, half_angle: float, n_arc: int = 24,
               n_minor: int = 12) -> None:
    """A torus segment in the xz plane: spine (centre + major (cos a, 0, sin a)), |a| <=
    half_angle, tube radius ``minor``; open ends (they sit inside the mug's wall)."""
    cx, cz = centre
    rings = []
    for i in range(n_arc + 1):
        a = -half_angle + 2 * half_angle * i / n_arc
        u = (math.cos(a), math.sin(a))
        sx, sz = cx + major * u[0], cz + major * u[1]
        rings.append([bm.verts.new((sx + minor * math.cos(b) * u[0], minor * math.sin(b),
                                    sz + minor * math.cos(b) * u[1]))
                      for b in (2 * math.pi * j / n_minor for j in range(n_minor))])
    for a, b in zip(rings[:-1], rings[1:]):
        for j in range(n_minor):
            bm.faces.new((a[j], b[j], b[(j + 1) % n_minor], a[(j + 1) % n_minor]))


def _bm_walled_box(bm, dims, wall: float, closed: bool) -> None:
    """A box of outer size ``dims`` with walls ``wall`` thick: closed (an outer and an inner,
    inward-facing shell) or open at the top (one shell: outer walls, rim, inner walls)."""
    def box(size, z_top=None):
        sx, sy, sz = (d / 2 for d in size)
        top = sz if z_top is None else z_top
        return [bm.verts.new((x, y, z)) for z in (-sz, top) for y in (-sy, sy) for x in (-sx, sx)]

    def faces(v, flip, with_top):
        quads = [(0, 2, 3, 1), (0, 1, 5, 4), (1, 3, 7, 5), (3, 2, 6, 7), (2, 0, 4, 6)] + ([(4, 5, 7, 6)] if with_top else [])
        for q in quads:
            bm.faces.new([v[i] for i in (reversed(q) if flip else q)])

    outer = box(dims)
    inner_size = [dims[0] - 2 * wall, dims[1] - 2 * wall, dims[2] - 2 * wall]
    if closed:
        faces(outer, False, True)
        faces(box(inner_size), True, True)
        return
    # open: the inner box reaches up to the rim; its floor stays `wall` above the bottom
    inner = box([inner_size[0], inner_size[1], dims[2] - wall], z_top=dims[2] / 2)
    for v in inner:
        v.co.z = max(v.co.z, -dims[2] / 2 + wall)
    faces(outer, False, False)
    faces(inner, True, False)
    for a, b in ((4, 5), (5, 7), (7, 6), (6, 4)):  # the rim between the two top rings
        bm.faces.new((outer[a], outer[b], inner[b], inner[a]))


def _heldout_profile(shape: str, params: dict):
    """Lathe profile (r, z) of a held-out shape in its canonical proportions (catalog
    base_dims); the mug's body (its handle is added separately)."""
    if shape == "capsule":  # base (0.5, 0.5, 1): radius 0.25, cylinder 0.5 long
        r = 0.25
        return _arc(0, r, r, r, -math.pi / 2, 0, 12) + _arc(0, 1 - r, r, r, 0, math.pi / 2, 12)
    if shape == "bottle":  # base (0.4, 0.4, 1): body, shoulder, neck, lip
        r, fillet = 0.2, 0.02
        rn = params.get("neck_ratio", 0.35) * r
        lip = min(rn + 0.012, r)
        prof = [(0.0, 0.0)] + _arc(r - fillet, fillet, fillet, fillet, -math.pi / 2, 0, 4)
        prof += [(r, 0.58)]
        prof += [(rn + (r - rn) * (1 + math.cos(math.pi * i / 10)) / 2, 0.58 + 0.22 * i / 10) for i in range(1, 11)]
        prof += [(rn, 0.93), (lip, 0.93), (lip, 1.0), (0.0, 1.0)]
        return prof
    if shape == "bowl":  # base (1, 1, 0.45): elliptic outer and inner walls, flat foot
        r, h = 0.5, 0.45
        w = params.get("wall_ratio", 0.05) * 2 * r
        foot = 0.35 * r
        t_foot = -math.acos(foot / r)  # outer ellipse crosses r = foot at t_foot
        z_foot = h + h * math.sin(t_foot)
        outer = _arc(0, h, r, h, t_foot, 0, 16)
        inner = _arc(0, h, r - w, h - w, 0, -math.pi / 2, 16)
        # drop the outer ellipse below the foot so the foot is flat at z = 0
        return [(0.0, 0.0), (foot, 0.0)] + [(pr, pz - z_foot) for pr, pz in outer[1:]] \
            + [(r - w, h - z_foot)] + [(pr, pz - z_foot) for pr, pz in inner[1:]]
    if shape == "mug":  # body: base y 0.78, z 0.95; open cylinder, closed bottom
        r, h = 0.39, 0.95
        w = params.get("wall_ratio", 0.08) * 2 * r
        return [(0.0, 0.0), (r, 0.0), (r, h), (r - w, h), (r - w, 1.5 * w), (0.0, 1.5 * w)]
    raise NotImplementedError(shape)


def _shape_bmesh(shape: str, dims, params: dict):
    """(bmesh, smooth) for a catalogue shape, in canonical proportions (fitted later)."""
    bm = bmesh.new()
    smooth = "none"
    if shape in ("cube", "rounded_box"):
        bmesh.ops.create_cube(bm, size=1.0)
        if shape == "rounded_box":
            # Bevel after the stretch would be anisotropic: bevel a box already of the
            # object's proportions (width = bevel_ratio x the smallest side).
            bmesh.ops.scale(bm, vec=Vector(dims), verts=bm.verts)
            width = params.get("bevel_ratio", 0.1) * min(dims)
            bmesh.ops.bevel(bm, geom=list(bm.edges) + list(bm.verts), offset=width, segments=4,
                            profile=0.5, affect="EDGES", clamp_overlap=True)
            smooth = "all"
    elif shape == "uv_sphere":
        bmesh.ops.create_uvsphere(bm, u_segments=32, v_segments=16, radius=0.5)
        smooth = "all"
    elif shape == "ico_sphere":
        bmesh.ops.create_icosphere(bm, subdivisions=1, radius=0.5)
    elif shape == "cylinder":
        bmesh.ops.create_cone(bm, cap_ends=True, cap_tris=False, segments=48, radius1=0.5, radius2=0.5, depth=1.0)
        smooth = "sides"
    elif shape == "cone":
        bmesh.ops.create_cone(bm, cap_ends=True, cap_tris=False, segments=48, radius1=0.5, radius2=0.0, depth=1.0)
        smooth = "sides"
    elif shape == "torus":
        minor = params.get("minor_ratio", 0.25) * 0.5
        _bm_torus(bm, 0.5 - minor, minor)
        smooth = "all"
    elif shape == "tube":
        _bm_tube(bm, 0.5, 0.5 * params.get("inner_ratio", 0.6), 1.0)
        smooth = "sides"
    elif shape == "monkey":
        bmesh.ops.create_monkey(bm)
        # Catmull-Clark-like refinement: subdivide with smoothing once.
        bmesh.ops.subdivide_edges(bm, edges=bm.edges[:], cuts=1, use_grid_fill=True, smooth=1.0)
        smooth = "all"
    elif shape == "glass_box":  # walls built at the object's own size: no anisotropic thickness
        _bm_walled_box(bm, dims, params["wall_ratio"] * max(dims), params["lid"] == "closed")
    elif catalog.SHAPES[shape].vessel:
        for shell in vessel_shells(shape, catalog.SHAPES[shape].base_dims, params):
            _bm_lathe(bm, shell)
        smooth = "sides"
    elif shape in ("capsule", "bottle", "bowl", "mug"):
        _bm_lathe(bm, _heldout_profile(shape, params))
        if shape == "mug":  # handle on +x: 0.22 beyond the body, ends buried in the wall
            _bm_handle(bm, (0.39, 0.95 / 2), 0.16, 0.06, math.radians(95))
        smooth = "all" if shape == "capsule" else "sides"
    else:
        bm.free()
        raise NotImplementedError(f"shape {shape!r} is not built by the Blender layer yet")
    return bm, smooth


def _fit_bmesh(bm, dims) -> None:
    """Move and scale so the bounding box is centred on the origin with size ``dims``."""
    co = np.array([v.co[:] for v in bm.verts])
    lo, hi = co.min(0), co.max(0)
    scale = np.asarray(dims, dtype=float) / np.maximum(hi - lo, 1e-12)
    centre = (lo + hi) / 2
    for v in bm.verts:
        v.co = Vector((np.asarray(v.co[:]) - centre) * scale)


def make_shape_object(name: str, shape: str, dims, params: dict) -> "bpy.types.Object":
    bm, smooth = _shape_bmesh(shape, dims, params)
    _fit_bmesh(bm, dims)
    bm.normal_update()
    mesh = bpy.data.meshes.new(name)
    bm.to_mesh(mesh)
    bm.free()
    if smooth != "none":
        flags = [True] * len(mesh.polygons)
        if smooth == "sides":  # flat caps (faces whose normal is +-z), smooth walls
            flags = [abs(p.normal.z) < 0.999 for p in mesh.polygons]
        mesh.polygons.foreach_set("use_smooth", flags)
    mesh.update()
    obj = bpy.data.objects.new(name, mesh)
    bpy.context.scene.collection.objects.link(obj)
    return obj


# -------------------------------------------------------------------------------- materials


@functools.lru_cache(maxsize=None)
def _skimage_rgb(name: str) -> np.ndarray:
    """uint8 RGB of a scikit-image sample image (cached: a worker reuses them every scene)."""
    import skimage.data

    img = np.asarray(getattr(skimage.data, name)())
    if img.ndim == 2:
        img = np.repeat(img[..., None], 3, axis=2)
    img = img[..., :3]
    if img.dtype != np.uint8:
        img = (255 * (img.astype(float) - img.min()) / max(float(np.ptp(img)), 1e-12)).astype(np.uint8)
    img = np.ascontiguousarray(img)
    img.flags.writeable = False
    return img


def _image_texture(params: dict) -> "bpy.types.Image":
    if params["source"] == "file":
        return bpy.data.images.load(params["image"], check_existing=True)
    rgb = _skimage_rgb(params["image"])
    h, w = rgb.shape[:2]
    image = bpy.data.images.new(params["image"], w, h, alpha=False)
    rgba = np.concatenate([rgb[::-1].astype(np.float32) / 255.0, np.ones((h, w, 1), np.float32)], axis=2)
    image.pixels.foreach_set(rgba.ravel())
    # Not packed: the render reads the in-memory pixels (the same colour), and packing would
    # encode a PNG per texture per scene (docs/scene/notes.md).
    return image


def _make_transmissive(nt, bsdf, m: dict) -> None:
    """Glass: transmission and IOR on the Principled BSDF, and shadow rays let through (tinted)
    instead of blocked. Cycles cannot carry a small light's caustics through glass, so without
    this the glass would cast a black shadow, and the D435's projector dots would not reach
    the table behind it (thin walls barely bend a ray, so a straight passage is close)."""
    bsdf.inputs["Transmission Weight"].default_value = m["transmission"]
    bsdf.inputs["IOR"].default_value = m["ior"]
    out = next(n for n in nt.nodes if n.type == "OUTPUT_MATERIAL")
    path = nt.nodes.new("ShaderNodeLightPath")
    clear = nt.nodes.new("ShaderNodeBsdfTransparent")
    clear.inputs["Color"].default_value = (*m["base_color"], 1.0)
    mixer = nt.nodes.new("ShaderNodeMixShader")
    nt.links.new(path.outputs["Is Shadow Ray"], mixer.inputs["Fac"])
    nt.links.new(bsdf.outputs["BSDF"], mixer.inputs[1])
    nt.links.new(clear.outputs["BSDF"], mixer.inputs[2])
    nt.links.new(mixer.outputs["Shader"], out.inputs["Surface"])


def make_material(name: str, m: dict) -> "bpy.types.Material":
    """Principled BSDF from a description material (texture colour rule: see catalog)."""
    mat = bpy.data.materials.new(name)
    nt = mat.node_tree
    bsdf = nt.nodes["Principled BSDF"]
    bsdf.inputs["Metallic"].default_value = m["metallic"]
    bsdf.inputs["Roughness"].default_value = m["roughness"]
    base = (*m["base_color"], 1.0)
    bsdf.inputs["Base Color"].default_value = base
    if m.get("transmission", 0.0) > 0:
        _make_transmissive(nt, bsdf, m)
    tex = m["texture"]
    kind, p = tex["kind"], tex["params"]
    if kind == "plain":
        return mat
    coords = nt.nodes.new("ShaderNodeTexCoord")
    scaled = nt.nodes.new("ShaderNodeVectorMath")
    scaled.operation = "SCALE"
    scaled.inputs["Scale"].default_value = tex["scale"]
    nt.links.new(coords.outputs["Object"], scaled.inputs[0])
    vec = scaled.outputs["Vector"]

    def mix(fac_socket):
        mixer = nt.nodes.new("ShaderNodeMix")
        mixer.data_type = "RGBA"
        nt.links.new(fac_socket, mixer.inputs["Factor"])
        mixer.inputs["A"].default_value = base
        mixer.inputs["B"].default_value = (*p["color2"], 1.0)
        nt.links.new(mixer.outputs["Result"], bsdf.inputs["Base Color"])

    if kind == "checker":
        n = nt.nodes.new("ShaderNodeTexChecker")
        n.inputs["Scale"].default_value = 1.0
        n.inputs["Color1"].default_value = (0, 0, 0, 1)
        n.inputs["Color2"].default_value = (1, 1, 1, 1)
        nt.links.new(vec, n.inputs["Vector"])
        mix(n.outputs["Fac"])
    elif kind == "noise":
        n = nt.nodes.new("ShaderNodeTexNoise")
        nt.links.new(vec, n.inputs["Vector"])
        n.inputs["Scale"].default_value = 1.0
        n.inputs["Detail"].default_value = p["detail"]
        n.inputs["Roughness"].default_value = p["roughness"]
        n.inputs["Distortion"].default_value = p["distortion"]
        mix(n.outputs["Fac"])
    elif kind == "voronoi":
        n = nt.nodes.new("ShaderNodeTexVoronoi")
        n.feature, n.distance = p["feature"], p["distance"]
        nt.links.new(vec, n.inputs["Vector"])
        n.inputs["Scale"].default_value = 1.0
        n.inputs["Randomness"].default_value = p["randomness"]
        clamp = nt.nodes.new("ShaderNodeClamp")
        nt.links.new(n.outputs["Distance"], clamp.inputs["Value"])
        mix(clamp.outputs["Result"])
    elif kind in ("wave", "wood", "marble"):
        n = nt.nodes.new("ShaderNodeTexWave")
        nt.links.new(vec, n.inputs["Vector"])
        n.inputs["Scale"].default_value = 1.0
        if kind == "wave":
            n.wave_type, n.wave_profile = p["wave_type"], p["profile"]
            n.inputs["Distortion"].default_value = p["distortion"]
        else:  # wood: noisy rings; marble: strongly distorted bands
            n.wave_type = "RINGS" if kind == "wood" else "BANDS"
            n.wave_profile = "SAW" if kind == "wood" else "SIN"
            n.inputs["Distortion"].default_value = p["distortion"]
            n.inputs["Detail"].default_value = p["detail"]
        mix(n.outputs["Fac"])
    elif kind == "brick":
        n = nt.nodes.new("ShaderNodeTexBrick")
        nt.links.new(vec, n.inputs["Vector"])
        n.inputs["Scale"].default_value = 1.0
        n.inputs["Color1"].default_value = base
        n.inputs["Color2"].default_value = (*p["color2"], 1.0)
        n.inputs["Mortar"].default_value = (*p["mortar_color"], 1.0)
        n.inputs["Mortar Size"].default_value = p["mortar_size"]
        n.inputs["Brick Width"].default_value = p["brick_width"]
        n.inputs["Row Height"].default_value = p["row_height"]
        nt.links.new(n.outputs["Color"], bsdf.inputs["Base Color"])
    elif kind == "image":
        n = nt.nodes.new("ShaderNodeTexImage")
        n.image = _image_texture(p)
        n.projection = "BOX"
        n.projection_blend = 0.2
        nt.links.new(vec, n.inputs["Vector"])
        tint = nt.nodes.new("ShaderNodeMix")
        tint.data_type = "RGBA"
        tint.blend_type = "MULTIPLY"
        tint.inputs["Factor"].default_value = 1.0
        nt.links.new(n.outputs["Color"], tint.inputs["A"])
        tint.inputs["B"].default_value = base
        nt.links.new(tint.outputs["Result"], bsdf.inputs["Base Color"])
    else:  # pragma: no cover - the validator knows every kind
        raise NotImplementedError(f"texture kind {kind!r}")
    return mat


# ------------------------------------------------------------------------ world and lights


def make_world(env: dict, render: dict) -> None:
    world = bpy.data.worlds.new("World")
    bpy.context.scene.world = world
    nt = world.node_tree
    bg = nt.nodes["Background"]
    bg.inputs["Strength"].default_value = env["strength"]
    p = env["params"]
    rot = math.radians(env["rotation_deg"])
    if env["kind"] == "sky":
        sky = nt.nodes.new("ShaderNodeTexSky")
        sky.sky_type = "SINGLE_SCATTERING"
        sky.sun_elevation = math.radians(p["sun_elevation_deg"])
        sky.sun_rotation = rot
        sky.air_density = p["air_density"]
        sky.aerosol_density = p["dust_density"]  # Blender 5.0 renamed dust -> aerosol
        sky.ozone_density = p["ozone_density"]
        nt.links.new(sky.outputs["Color"], bg.inputs["Color"])
    elif env["kind"] == "hdri":
        coords = nt.nodes.new("ShaderNodeTexCoord")
        mapping = nt.nodes.new("ShaderNodeMapping")
        mapping.inputs["Rotation"].default_value = (0.0, 0.0, rot)
        tex = nt.nodes.new("ShaderNodeTexEnvironment")
        tex.image = bpy.data.images.load(p["path"], check_existing=True)
        nt.links.new(coords.outputs["Generated"], mapping.inputs["Vector"])
        nt.links.new(mapping.outputs["Vector"], tex.inputs["Vector"])
        nt.links.new(tex.outputs["Color"], bg.inputs["Color"])
    else:  # studio / emitters: a plain background plus the lights
        bg.inputs["Color"].default_value = (*p["background_color"], 1.0)
        for i, light in enumerate(p["lights"]):
            make_light(f"env_light_{i}", light)
    world.cycles.sampling_method = "MANUAL"  # "Automatic" builds a costly map every render (docs/scene/notes.md)
    world.cycles.sample_map_resolution = int(render.get("importance_map_resolution", 256))


def _aim(obj, target, roll_deg: float = 0.0) -> None:
    """Point the object's -z at ``target``, its y as near world z as it goes, then turn it by
    ``roll_deg`` about its own z."""
    direction = Vector(target) - obj.location
    track = direction.to_track_quat("-Z", "Y") @ Quaternion((0.0, 0.0, 1.0), math.radians(roll_deg))
    obj.rotation_euler = track.to_euler()


def make_light(name: str, light: dict) -> "bpy.types.Object":
    kind = light["type"]
    color = tuple(light["color"])
    if kind in ("area", "point", "sun", "spot"):
        data = bpy.data.lights.new(name, kind.upper())
        data.color = color
        data.energy = light.get("power_w", 10.0)
        if kind == "area":  # a square unless the description names an outline (photo studio)
            data.shape = light.get("shape", "SQUARE")
            data.size = light.get("size_m", 0.5)
            data.size_y = light.get("size_y_m", data.size)
        elif kind == "point":
            data.shadow_soft_size = light.get("radius_m", 0.01)
        obj = bpy.data.objects.new(name, data)
        obj.location = light["position"]
        if "look_at" in light:
            _aim(obj, light["look_at"], light.get("roll_deg", 0.0))
    elif kind in ("sphere", "plane"):
        # Emitters: Blender lights rather than emissive meshes. Mesh emitters made Cycles 5.0
        # render differently in fresh processes without the light tree (its mesh-light
        # distribution), and cost more. Power matches an emission shader of strength S on the
        # same surface: P = pi * S * area (checked against mesh emitters: docs/scene/notes.md).
        size = light.get("size_m", 0.5)
        strength = light.get("emission_strength", 5.0)
        if kind == "sphere":
            data = bpy.data.lights.new(name, "POINT")
            data.shadow_soft_size = size / 2
            area = 4.0 * math.pi * (size / 2) ** 2
        else:
            data = bpy.data.lights.new(name, "AREA")
            data.size = size
            area = size * size
        data.color = color
        data.energy = math.pi * strength * area
        obj = bpy.data.objects.new(name, data)
        obj.location = light["position"]
        _aim(obj, light.get("look_at", [0.0, 0.0, 0.0]))
    else:
        raise NotImplementedError(f"light type {kind!r}")
    bpy.context.scene.collection.objects.link(obj)
    return obj


# ---------------------------------------------------------------------------------- camera


def make_camera(cam: dict) -> "bpy.types.Object":
    """Blender camera whose pinhole matches the description's OpenCV intrinsics exactly.

    Sensor fit HORIZONTAL, 36 mm sensor: lens = fx * 36 / W. Blender's optical centre is the
    image centre, which in OpenCV pixel coordinates is ((W - 1) / 2, (H - 1) / 2); shifts (in
    units of the image width) move it to (cx, cy).
    """
    k = cam["intrinsics"]
    w, h, fx, fy = k["width"], k["height"], k["fx"], k["fy"]
    if abs(fx - fy) > 1e-9 * fx:
        raise NotImplementedError(f"fx != fy ({fx} vs {fy}): non-square pixels are not supported yet")
    data = bpy.data.cameras.new("Camera")
    data.sensor_fit = "HORIZONTAL"
    data.sensor_width = 36.0
    data.lens = fx * data.sensor_width / w
    data.shift_x = ((w - 1) / 2.0 - k["cx"]) / w
    data.shift_y = (k["cy"] - (h - 1) / 2.0) / w
    data.clip_start = 0.005
    data.clip_end = 1000.0
    obj = bpy.data.objects.new("Camera", data)
    r_bl = camera_rotation(cam) @ np.diag([1.0, -1.0, -1.0])
    m = np.eye(4)
    m[:3, :3] = r_bl
    m[:3, 3] = cam["position"]
    obj.matrix_world = Matrix(m.tolist())
    scene = bpy.context.scene
    scene.collection.objects.link(obj)
    scene.camera = obj
    scene.render.resolution_x, scene.render.resolution_y = w, h
    scene.render.resolution_percentage = 100
    scene.render.pixel_aspect_x = scene.render.pixel_aspect_y = 1.0
    return obj


# --------------------------------------------------------------------------------- physics


def _add_rigid_body(obj, kind: str, shape: str, physics: dict) -> None:
    with bpy.context.temp_override(object=obj, active_object=obj, selected_objects=[obj]):
        bpy.ops.rigidbody.object_add(type=kind)
    rb = obj.rigid_body
    rb.collision_shape = shape
    rb.use_margin = True
    rb.collision_margin = COLLISION_MARGIN_M
    rb.friction = physics.get("friction", 0.5)
    rb.restitution = 0.0
    if kind == "ACTIVE":
        rb.linear_damping = physics.get("linear_damping", 0.04)
        rb.angular_damping = physics.get("angular_damping", 0.1)
        rb.mass = 0.2


_COLLISION = {"cube": "BOX", "uv_sphere": "SPHERE"}  # everything else: convex hull


def _physics(physics: dict, key: str):
    """A settle parameter from the description (older descriptions lack some: the defaults)."""
    return physics.get(key, getattr(_physics_defaults, key.upper(), None))


def _corners(obj) -> np.ndarray:
    """(8, 3) world positions of the object's bounding-box corners, metres."""
    m = np.array(obj.matrix_world)
    local = np.array([tuple(c) for c in obj.bound_box], dtype=float)
    return local @ m[:3, :3].T + m[:3, 3]


def settle(handles: SceneHandles, description: dict) -> None:
    """Drop the dynamic objects onto the passive table and simulate ``physics.settle_frames``
    frames (raised damping from ``brake_after_s`` on), then on until no bounding-box corner of
    any object moved more than ``rest_tolerance_m`` over the last REST_WINDOW_FRAMES frames, at
    most ``max_settle_frames``; keep the final transforms (rigid bodies removed) and record the
    rest motion and the frames simulated."""
    physics = description["physics"]
    scene = handles.scene
    dynamic = [o["dynamic"] for o in description["objects"]]
    handles.rest_displacement_m = [0.0] * len(dynamic)
    handles.rest_rotation_deg = [0.0] * len(dynamic)
    handles.settle_frames_run = 0
    if not physics or not any(dynamic):
        return
    frames = int(physics["settle_frames"])
    max_frames = max(frames, int(_physics(physics, "max_settle_frames") or frames))
    tolerance = float(_physics(physics, "rest_tolerance_m"))
    with bpy.context.temp_override(scene=scene):
        bpy.ops.rigidbody.world_add()
    world = scene.rigidbody_world
    world.point_cache.frame_start = 1
    world.point_cache.frame_end = max_frames + 1
    world.substeps_per_frame = int(_physics(physics, "substeps"))
    world.solver_iterations = int(_physics(physics, "solver_iterations"))
    scene.frame_start, scene.frame_end = 1, max_frames + 1
    scene.render.fps = int(physics.get("fps", 24))
    _add_rigid_body(handles.table, "PASSIVE", "BOX", physics)
    for obj, o, dyn in zip(handles.objects, description["objects"], dynamic):
        _add_rigid_body(obj, "ACTIVE" if dyn else "PASSIVE", _COLLISION.get(o["shape"], "CONVEX_HULL"), physics)
    brake_at = 1 + max(1, round(float(_physics(physics, "brake_after_s")) * scene.render.fps))
    brake_linear = float(_physics(physics, "brake_linear_damping"))
    brake_angular = float(_physics(physics, "brake_angular_damping"))
    window: list = []  # per frame: (matrices, corners) of every object, the last W + 1 frames
    for f in range(1, max_frames + 2):
        if f == brake_at:  # the setters reach the live Bullet bodies
            for obj, dyn in zip(handles.objects, dynamic):
                if dyn:
                    obj.rigid_body.linear_damping = max(obj.rigid_body.linear_damping, brake_linear)
                    obj.rigid_body.angular_damping = max(obj.rigid_body.angular_damping, brake_angular)
        scene.frame_set(f)
        if f <= frames + 1 - (REST_WINDOW_FRAMES + 1):
            continue
        dg = bpy.context.evaluated_depsgraph_get()
        evaluated = [o.evaluated_get(dg) for o in handles.objects]
        window.append(([np.array(o.matrix_world) for o in evaluated], [_corners(o) for o in evaluated]))
        window = window[-(REST_WINDOW_FRAMES + 1):]
        if f >= frames + 1:
            corner_motion = max(float(np.linalg.norm(c[i] - window[-1][1][i], axis=1).max())
                                for _, c in window for i in range(len(evaluated)))
            if corner_motion <= tolerance:
                break
    handles.settle_frames_run = f - 1
    final = window[-1][0]
    for i in range(len(handles.objects)):
        pos = np.array([m[i][:3, 3] for m, _ in window])
        handles.rest_displacement_m[i] = float(np.linalg.norm(pos - pos[-1], axis=1).max())
        rots = [Matrix(m[i][:3, :3].tolist()).to_quaternion() for m, _ in window]
        handles.rest_rotation_deg[i] = float(max(math.degrees(q.rotation_difference(rots[-1]).angle) for q in rots))
    with bpy.context.temp_override(scene=scene):
        bpy.ops.rigidbody.world_remove()
    for obj in [handles.table, *handles.objects]:
        if obj.rigid_body is not None:
            with bpy.context.temp_override(object=obj, active_object=obj, selected_objects=[obj]):
                bpy.ops.rigidbody.object_remove()
    for obj, m in zip(handles.objects, final):
        obj.matrix_world = Matrix(m.tolist())
    scene.frame_set(1)
    bpy.context.view_layer.update()


# ------------------------------------------------------------------------------ the scene


def reset_blender() -> "bpy.types.Scene":
    """Empty Blender's data (a fresh, empty scene), keeping the loaded add-ons."""
    bpy.ops.wm.read_factory_settings(use_empty=True)
    return bpy.context.scene


def build_scene(description: dict, simulate: bool = True) -> SceneHandles:
    """Build ``description`` in a fresh bpy scene; settle it (tabletop, ``simulate``)."""
    scene = reset_blender()
    table_d = description["table"]
    sx, sy = table_d["size_m"]
    # A slab (top face at the object's z = 0) rather than a plane: Bullet's box for a plane has
    # no thickness, and fast-falling objects tunnelled through it (docs/scene/notes.md).
    bm = bmesh.new()
    bmesh.ops.create_cube(bm, size=1.0)
    bmesh.ops.scale(bm, vec=Vector((sx, sy, TABLE_THICKNESS_M)), verts=bm.verts)
    bmesh.ops.translate(bm, vec=Vector((0.0, 0.0, -TABLE_THICKNESS_M / 2)), verts=bm.verts)
    mesh = bpy.data.meshes.new("table")
    bm.to_mesh(mesh)
    bm.free()
    mesh.materials.append(make_material("table", table_d["material"]))
    table = bpy.data.objects.new("table", mesh)
    table.location = (0.0, 0.0, table_d["z"])
    table.rotation_euler = (0.0, 0.0, math.radians(table_d["rotation_deg"]))
    table.pass_index = 0
    scene.collection.objects.link(table)

    objects = []
    for i, o in enumerate(description["objects"]):
        obj = make_shape_object(f"object_{o['pass_index']:02d}", o["shape"], o["dimensions"], o["shape_params"])
        obj.data.materials.append(make_material(obj.name, o["material"]))
        obj.location = o["position"]
        obj.rotation_mode = "QUATERNION"
        obj.rotation_quaternion = Quaternion(o["rotation_quat_wxyz"])
        obj.pass_index = o["pass_index"]
        objects.append(obj)

    make_world(description["environment"], description["render"])
    for i, light in enumerate(description["lights"]):
        make_light(f"light_{i}", light)
    camera = make_camera(description["camera"])
    bpy.context.view_layer.update()
    handles = SceneHandles(scene=scene, camera=camera, table=table, objects=objects)
    if simulate and description["mode"] == "tabletop":
        settle(handles, description)
    else:
        handles.rest_displacement_m = [0.0] * len(objects)
        handles.rest_rotation_deg = [0.0] * len(objects)
    return handles


def object_poses(handles: SceneHandles) -> list[dict]:
    """Final pose of each object (description order): bounding-box centre and quaternion."""
    out = []
    for obj, disp, rot in zip(handles.objects, handles.rest_displacement_m, handles.rest_rotation_deg):
        m = obj.matrix_world
        q = m.to_quaternion().normalized()
        q = q if q.w >= 0 else -q
        out.append({"pass_index": int(obj.pass_index), "position": [float(x) for x in m.translation],
                    "rotation_quat_wxyz": [float(x) for x in q],
                    "rest_displacement_m": disp, "rest_rotation_deg": rot})
    return out
