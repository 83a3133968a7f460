"""What the generator can put in a scene: shape, texture and environment kinds, with their splits.

Plain data shared by the sampler (what to draw) and the validator (what is allowed); the Blender
layer maps each kind to meshes and nodes. ``"train"`` shapes and textures build training scenes;
``"heldout"`` ones never appear in them, so a held-out benchmark measures generalisation to unseen
shapes and images (procedural textures, parameter families rather than fixed images, serve both).

Shapes: ``base_dims`` are the canonical bounding-box proportions (largest = 1); the sampler
stretches each axis by up to ``stretch``, scales the largest extent to the sampled size and writes
the result as ``dimensions`` in metres (Blender's ``object.dimensions``). Every shape sits upright
with its bounding-box centre at the object origin. Texture colour (Principled BSDF Base Color):
``plain`` base_color; procedural kinds mix(base_color, params.color2, pattern), pattern in [0, 1];
``image`` image colour x base_color (a near-white tint; grey images act as intensity). Texture
``scale`` is pattern repetitions per metre of the scaled object (object coordinates).
"""

from __future__ import annotations

from dataclasses import dataclass, field

SPLITS = ("train", "heldout")


@dataclass(frozen=True)
class Float:
    """A float parameter drawn uniformly from [lo, hi] (validation accepts exactly that range)."""

    lo: float
    hi: float


@dataclass(frozen=True)
class Choice:
    """A parameter drawn from a fixed set of values."""

    options: tuple


@dataclass(frozen=True)
class ShapeKind:
    name: str
    split: str
    base_dims: tuple[float, float, float]
    stretch: float
    blender: str  # how the Blender layer makes it
    params: dict = field(default_factory=dict)
    #: a shape real glass and clear plastic come as (hollow, thin-walled): transparent objects
    #: draw their shape from these; opaque ones from every shape of the split
    vessel: bool = False


_SHAPES = (
    # Nine training primitives, as the thesis's Figure 33: smooth, sharp-edged and holed.
    ShapeKind("cube", "train", (1, 1, 1), 0.3, "primitive_cube_add"),
    ShapeKind("uv_sphere", "train", (1, 1, 1), 0.1, "primitive_uv_sphere_add, smooth shading"),
    ShapeKind("ico_sphere", "train", (1, 1, 1), 0.1, "primitive_ico_sphere_add(subdivisions=1), flat shading"),
    ShapeKind("cylinder", "train", (1, 1, 1), 0.3, "primitive_cylinder_add"),
    ShapeKind("cone", "train", (1, 1, 1), 0.25, "primitive_cone_add"),
    ShapeKind("torus", "train", (1, 1, 0.3), 0.1, "primitive_torus_add; z from minor_ratio",
              {"minor_ratio": Float(0.15, 0.35)}),
    ShapeKind("monkey", "train", (1.0, 0.62, 0.72), 0.15, "primitive_monkey_add, subdivided, smooth"),
    ShapeKind("rounded_box", "train", (1, 1, 1), 0.35, "cube + bevel modifier (width = bevel_ratio x size)",
              {"bevel_ratio": Float(0.05, 0.3)}),
    ShapeKind("tube", "train", (1, 1, 1), 0.3, "cylinder with a coaxial hole (solidify/boolean)",
              {"inner_ratio": Float(0.4, 0.85)}),
    # Vessels: hollow surfaces of revolution from random profiles (specdepth.scene.vessels) and a
    # thin-walled box; wall_ratio is the wall's thickness over the widest diameter.
    ShapeKind("tumbler", "train", (0.75, 0.75, 1.0), 0.15, "lathe: straight widening wall, thick base",
              {"taper": Float(1.0, 1.4), "wall_ratio": Float(0.02, 0.05), "base_ratio": Float(0.04, 0.15)},
              vessel=True),
    ShapeKind("cup", "train", (1.0, 1.0, 0.85), 0.15, "lathe: rounded bowl, thin wall",
              {"bottom_ratio": Float(0.55, 0.85), "wall_ratio": Float(0.015, 0.04)}, vessel=True),
    ShapeKind("jar", "train", (0.8, 0.8, 1.0), 0.15, "lathe: body, shoulder, wide neck; open or closed",
              {"shoulder_height": Float(0.65, 0.85), "neck_ratio": Float(0.55, 0.9), "wall_ratio": Float(0.02, 0.05),
               "lid": Choice(("open", "closed"))}, vessel=True),
    ShapeKind("vase", "train", (0.7, 0.7, 1.0), 0.1, "lathe: foot, belly, neck, flared lip",
              {"belly_height": Float(0.2, 0.5), "neck_ratio": Float(0.3, 0.6), "lip_flare": Float(1.0, 1.6),
               "wall_ratio": Float(0.02, 0.04)}, vessel=True),
    ShapeKind("glass_box", "train", (1.0, 1.0, 1.0), 0.35, "box with walls; open or closed",
              {"wall_ratio": Float(0.015, 0.04), "lid": Choice(("open", "closed"))}, vessel=True),
    # Held-out: everyday objects built from several primitives, never seen in training.
    ShapeKind("mug", "heldout", (1.0, 0.78, 0.95), 0.1, "open cylinder + torus-segment handle",
              {"wall_ratio": Float(0.05, 0.12)}),
    ShapeKind("bottle", "heldout", (0.4, 0.4, 1.0), 0.15, "lathe profile: body, shoulder, neck",
              {"neck_ratio": Float(0.25, 0.45)}),
    ShapeKind("bowl", "heldout", (1.0, 1.0, 0.45), 0.15, "half UV sphere, solidified",
              {"wall_ratio": Float(0.03, 0.08)}),
    ShapeKind("capsule", "heldout", (0.5, 0.5, 1.0), 0.1, "cylinder with hemispherical caps"),
    ShapeKind("wine_glass", "heldout", (0.6, 0.6, 1.0), 0.1, "lathe: foot, stem, bowl",
              {"foot_ratio": Float(0.7, 1.0), "stem_ratio": Float(0.06, 0.12), "stem_height": Float(0.3, 0.5),
               "rim_ratio": Float(0.75, 1.0), "wall_ratio": Float(0.015, 0.035)}, vessel=True),
    ShapeKind("flask", "heldout", (0.8, 0.8, 1.0), 0.1, "lathe: Erlenmeyer cone and neck",
              {"neck_ratio": Float(0.2, 0.35), "cone_height": Float(0.55, 0.75), "wall_ratio": Float(0.02, 0.04)},
              vessel=True),
)
SHAPES: dict[str, ShapeKind] = {s.name: s for s in _SHAPES}


def shapes_in(split: str, vessels_only: bool = False) -> tuple[str, ...]:
    """Names of the shape kinds in ``split`` (catalogue order); ``vessels_only``: only those
    transparent objects are drawn from."""
    if split not in SPLITS:
        raise ValueError(f"split must be one of {SPLITS}, got {split!r}")
    return tuple(s.name for s in _SHAPES if s.split == split and (s.vessel or not vessels_only))


_COLOR = Float(0.0, 1.0)  # one linear-RGB channel; color params are 3 of these
TEXTURE_SCALE = Float(2.0, 30.0)  # repetitions per metre

#: Procedural textures: kind -> parameter specs (besides ``scale``; ``color2`` is linear RGB).
PROCEDURAL = {
    "plain": {},
    "noise": {"color2": _COLOR, "detail": Float(0.0, 8.0), "roughness": Float(0.3, 0.8),
              "distortion": Float(0.0, 2.0)},
    "voronoi": {"color2": _COLOR, "feature": Choice(("F1", "F2", "SMOOTH_F1")),
                "distance": Choice(("EUCLIDEAN", "MANHATTAN", "CHEBYCHEV")), "randomness": Float(0.5, 1.0)},
    # Blender has no wood/marble node: wood = ring waves + noise, marble = noisy bands.
    "wood": {"color2": _COLOR, "distortion": Float(1.0, 6.0), "detail": Float(1.0, 6.0)},
    "marble": {"color2": _COLOR, "distortion": Float(5.0, 15.0), "detail": Float(2.0, 8.0)},
    "brick": {"color2": _COLOR, "mortar_color": _COLOR, "mortar_size": Float(0.005, 0.03),
              "brick_width": Float(0.3, 0.7), "row_height": Float(0.15, 0.35)},
    "checker": {"color2": _COLOR},
    "wave": {"color2": _COLOR, "wave_type": Choice(("BANDS", "RINGS")),
             "profile": Choice(("SIN", "SAW", "TRI")), "distortion": Float(0.0, 5.0)},
}
COLOR_PARAMS = ("color2", "mortar_color")

#: Image textures from scikit-image's bundled data (names = ``skimage.data`` functions, all in
#: the wheel, no download), by split.
SKIMAGE_TEXTURES = {
    "astronaut": "train", "brick": "train", "camera": "train", "coffee": "train",
    "coins": "train", "grass": "train", "hubble_deep_field": "train", "logo": "train",
    "chelsea": "heldout", "gravel": "heldout", "rocket": "heldout", "retina": "heldout",
    "immunohistochemistry": "heldout", "text": "heldout",
}


def skimage_textures_in(split: str) -> tuple[str, ...]:
    if split not in SPLITS:
        raise ValueError(f"split must be one of {SPLITS}, got {split!r}")
    return tuple(n for n, s in SKIMAGE_TEXTURES.items() if s == split)


TEXTURE_KINDS = (*PROCEDURAL, "image")
#: Relative odds of each texture kind (plain and image more common, as in the thesis's sets).
TEXTURE_WEIGHTS = {k: 1.0 for k in TEXTURE_KINDS} | {"plain": 2.0, "image": 2.0}
IMAGE_SOURCES = ("skimage", "file")

#: World lighting. ``hdri`` needs user files (SamplingSettings.hdri_files).
ENVIRONMENT_KINDS = ("sky", "studio", "emitters", "hdri", "photo_studio")  # photo_studio: material mode
SKY_PARAMS = {"sun_elevation_deg": Float(5.0, 70.0), "air_density": Float(0.5, 2.0),
              "dust_density": Float(0.0, 3.0), "ozone_density": Float(0.5, 2.0)}
