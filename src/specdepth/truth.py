"""The ground-truth rules every stage shares: what counts as a depth boundary, what raw depth
counts as wrong, how a map without depth is filled from its nearest pixel with depth, and the
material classes (diffuse, specular, transparent) of ``material_class.png``.

The generator, the sensor model, the analytic scenes, the evaluation and the networks' labels
all read these, so a boundary or a wrong pixel means the same thing everywhere (DESIGN.md).
Depth maps are (H, W) planar metres, 0 = no depth (a negative or non-finite value is no depth).
"""

from __future__ import annotations

import numpy as np

#: Relative depth step between two neighbouring surfaces that makes a depth boundary:
#: |z_p - z_q| > BOUNDARY_REL_JUMP · min(z_p, z_q).
BOUNDARY_REL_JUMP = 0.02

#: Raw depth farther than this from the truth counts as wrong (DESIGN.md: "wrong by > 10 mm").
WRONG_DEPTH_M = 0.010
#: ... and, for the raw-depth reliability labels (:mod:`specdepth.metrics.reliability`), also
#: farther than this fraction of the true depth (2 %: 10 mm at 0.5 m, 20 mm at 1 m).
WRONG_DEPTH_REL = 0.02


def as_depth(depth: np.ndarray, name: str = "depth") -> np.ndarray:
    """float64 (H, W) metres with every negative or non-finite value as 0 (no depth); ValueError
    naming ``name`` for an array that is not (H, W)."""
    depth = np.asarray(depth, dtype=np.float64)
    if depth.ndim != 2:
        raise ValueError(f"{name} must be (H, W) metres, got shape {depth.shape}")
    return np.where(np.isfinite(depth) & (depth > 0), depth, 0.0)


def fill_nearest(depth: np.ndarray) -> np.ndarray:
    """Every pixel without depth takes the depth of the nearest pixel with depth.

    Args:
        depth: (H, W) metres, 0 = no depth.

    Returns:
        float64 (H, W) metres, > 0 everywhere (all zeros if ``depth`` has no depth at all).
        Nearest = Euclidean distance between pixel centres (ties: SciPy's choice).
    """
    from scipy import ndimage

    depth = as_depth(depth)
    empty = depth == 0
    if not empty.any() or empty.all():
        return depth.copy()
    index = ndimage.distance_transform_edt(empty, return_distances=False, return_indices=True)
    return depth[index[0], index[1]]


def discontinuities(depth: np.ndarray, rel_jump: float = BOUNDARY_REL_JUMP, empty_is_edge: bool = True) -> np.ndarray:
    """Pixels next to a depth discontinuity: bool (H, W).

    A pair of 4-neighbours (p, q) is a discontinuity when both have depth and
    |z_p - z_q| > rel_jump · min(z_p, z_q), or — with ``empty_is_edge`` — exactly one of them
    has depth (depth next to background in a complete ground truth). Both pixels of the pair
    are marked.

    Args:
        depth: (H, W) metres, 0 = no depth.
        rel_jump: relative step (e.g. 0.02 = 2 %, 1 cm at 0.5 m).
        empty_is_edge: True where 0 means "no surface" (a complete reference, e.g. a rendered
            truth); False where 0 means "unknown" (a raw capture).
    """
    z = as_depth(depth)
    edge = np.zeros(z.shape, dtype=bool)
    for axis in (0, 1):
        a = z[:-1, :] if axis == 0 else z[:, :-1]
        b = z[1:, :] if axis == 0 else z[:, 1:]
        has_a, has_b = a > 0, b > 0
        jump = has_a & has_b & (np.abs(a - b) > rel_jump * np.minimum(a, b))
        if empty_is_edge:
            jump |= has_a != has_b
        if axis == 0:
            edge[:-1, :] |= jump
            edge[1:, :] |= jump
        else:
            edge[:, :-1] |= jump
            edge[:, 1:] |= jump
    return edge


# Material classes: one uint8 value per pixel in material_class.png; the sensor model and the
# metrics split their figures by them.
BACKGROUND = 0  # the table and the world behind it
DIFFUSE = 1
SPECULAR = 2
TRANSPARENT = 3
NAMES = {BACKGROUND: "background", DIFFUSE: "diffuse", SPECULAR: "specular", TRANSPARENT: "transparent"}

#: A surface is specular when it is metallic or glossy enough that the D435 sees the reflected
#: scene or loses its highlights (the sensor model's mirror and gloss ranges start there).
SPECULAR_MIN_METALLIC = 0.5
SPECULAR_MAX_ROUGHNESS = 0.35
#: A surface is transparent when most of the light it does not reflect passes through it.
TRANSPARENT_MIN_TRANSMISSION = 0.5


def material_class(material: dict) -> int:
    """The class (DIFFUSE, SPECULAR or TRANSPARENT) of one description material
    (``metallic``, ``roughness`` and, from generator version 6, ``transmission``)."""
    if float(material.get("transmission", 0.0)) >= TRANSPARENT_MIN_TRANSMISSION:
        return TRANSPARENT
    if float(material["metallic"]) >= SPECULAR_MIN_METALLIC or float(material["roughness"]) <= SPECULAR_MAX_ROUGHNESS:
        return SPECULAR
    return DIFFUSE


def class_table(scene: dict) -> np.ndarray:
    """uint8 (256,): the class of each instance id of ``scene`` (id 0, the table: BACKGROUND;
    ids without an object: BACKGROUND)."""
    table = np.full(256, BACKGROUND, np.uint8)
    for obj in scene.get("objects", ()):
        i = int(obj["pass_index"])
        if 0 < i < 256:
            table[i] = material_class(obj["material"])
    return table


def class_map(mask: np.ndarray, scene: dict) -> np.ndarray:
    """uint8 (H, W) classes from an instance mask (uint8 ids, 0 = table/background) and the
    scene description it was rendered from. In material mode the mask is binary (255 = the
    one object, pass_index 1)."""
    ids = np.asarray(mask)
    if scene.get("mode") == "material":
        ids = np.where(ids > 0, 1, 0)
    return class_table(scene)[ids.astype(np.intp)]
