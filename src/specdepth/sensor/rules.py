"""The rule level of the D435 sensor model: raw depth from a rendered sample's ground truth.

Fast and Blender-free: what a D435 gets wrong on shiny close objects (thesis III.1) as rules
applied to the rendered passes (depth, normals, mask, colour) and the scene description, in the
order the camera causes them: 1 IR geometry (disparity d = fx_ir · B / Z), 2 range, 3 left-right
occlusion and projector shadow, 4 grazing angles, 5 silhouettes (holes, fattening, thinning),
6 specular surfaces (a mirror shows the table's virtual image; highlights blind the matcher),
6b transparent surfaces (depth on the glass, of what lies behind it, or none), 7 disparity noise
on the ASIC's subpixel grid and the 1 mm depth grid, 8 speckle removal. Random decisions come in
blobs: each effect thresholds its own smooth Gaussian random field (a pixel drops where
Φ(field) < p). Lengths ``*_px`` are IR pixels (the matcher's own).

Everything happens in the colour camera's pixel grid: the result is the raw depth aligned to
colour, float32 (H, W) planar metres, 0 = no depth (:mod:`specdepth.sensor.outputs` writes it).
Each rule in full, the approximations and the calibration: ``docs/sensor/notes.md``.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass

import cv2
import numba as nb
import numpy as np
from scipy.special import ndtri

from specdepth.colorspace import srgb_to_linear
from specdepth.io.intrinsics import intrinsics_from_dict
from specdepth.truth import TRANSPARENT
from specdepth.sensor.d435 import D435Rig, ir_intrinsics
from specdepth.sensor.warp import visible_from

#: Third element of the seed sequence (scene seed, scene index, STREAM): keeps the sensor's
#: random numbers apart from every other stream drawn from the same (seed, index).
RULES_STREAM = 0xD435_0001

#: sRGB code value (0..255) -> linear intensity.
_SRGB_TO_LINEAR = srgb_to_linear(np.arange(256) / 255.0).astype(np.float64)
#: Material of a surface the scene does not describe (a synthetic sample): matte.
_MATTE = {"metallic": 0.0, "roughness": 1.0}


@dataclass(frozen=True)
class RulesParams:
    """Every knob of :func:`simulate_rules`. Lengths ``*_px`` are IR-imager pixels (the
    matcher's own; converted to colour pixels with fx_colour / fx_ir), ``*_m`` metres,
    ``*_deg`` degrees; probabilities in [0, 1]. ``*_blob_px`` is the correlation length
    (Gaussian sigma) of the random field that an effect's decisions threshold: its holes come
    in patches about that wide. The defaults reproduce thesis III.1 and DESIGN.md's active-
    stereo facts: a matte table at 0.5 m is ~100 % filled with ~1 mm median error, mirror-like
    objects lose most of their pixels or take the table's depth, holes line the silhouettes."""

    # -- 3. occlusion and shadow -------------------------------------------------------------
    #: Probability that a point the projector does not light (its shadow) gives no depth: it
    #: has no dot texture, but ambient IR and the surface's own texture sometimes still let the
    #: matcher work, so not 1.
    shadow_dropout_prob: float = 0.9
    #: Correlation length of the shadow decisions (shadows lose whole patches).
    shadow_blob_px: float = 2.0
    #: Tolerance of the visibility tests (:func:`~specdepth.sensor.warp.visible_from`): a point
    #: counts as hidden when it lies behind the surface a viewer sees by more than
    #: ``visibility_rel_tol`` · z + ``visibility_abs_tol_m``: loose enough that a table seen
    #: at a grazing angle does not hide itself through resampling, tight enough to find a
    #: 1.4 cm step at 0.6 m (docs/sensor/notes.md).
    visibility_rel_tol: float = 0.02
    visibility_abs_tol_m: float = 0.002

    # -- 4. grazing angles -------------------------------------------------------------------
    #: Angle between the surface normal and the ray to the left imager at which dropout starts:
    #: beyond ~75 deg the dots stretch into streaks and little IR comes back.
    grazing_start_deg: float = 75.0
    #: Angle at which dropout reaches ``grazing_max_prob`` (smoothstep in between); start and
    #: end follow the stereo level's losses on a matte table (docs/sensor/notes.md).
    grazing_full_deg: float = 88.0
    grazing_max_prob: float = 1.0
    #: Correlation length of the grazing decisions.
    grazing_blob_px: float = 1.5

    # -- 5. silhouettes ----------------------------------------------------------------------
    #: 4-neighbours whose disparities differ by more than this are a depth edge (a matching
    #: window cannot fit both surfaces); a surface beside no depth is one too. 1 px: a slope
    #: of less than one disparity per pixel (a table, a tilted face) is no edge.
    edge_disparity_jump_px: float = 1.0
    #: Width of the hole band on either side of an edge: holes with probability
    #: ``edge_hole_prob`` up to this distance, falling linearly to 0 at twice it (the left-right
    #: check and the texture threshold reject windows that straddle the edge: the black
    #: outlines of thesis Figure 29); set towards the stereo level's holes inside matte
    #: silhouettes (docs/sensor/notes.md).
    edge_hole_band_px: float = 1.0
    edge_hole_prob: float = 0.3
    #: Correlation length of the edge holes (short: the outline is ragged, "randomly thinned").
    edge_hole_blob_px: float = 0.8
    #: Edge fattening: a pixel behind the foreground (by more than an edge's disparity jump)
    #: within ``fatten_px`` of it takes the foreground's depth with probability
    #: ``fatten_prob`` — block matching fattens the foreground by about half its window.
    fatten_px: float = 1.5
    fatten_prob: float = 0.6
    #: The opposite, rarer mix: a foreground pixel within ``thin_px`` of the background takes
    #: the background's depth (the camera "confuses the object's depth with the background
    #: near borders", thesis III.1 failure 3).
    thin_px: float = 1.0
    thin_prob: float = 0.15
    #: Correlation length of the fattening / thinning decisions.
    mix_blob_px: float = 0.8

    # -- 6. specular surfaces ----------------------------------------------------------------
    #: Mirror strength = smoothstep(metallic; ``mirror_metallic``) · (1 - smoothstep(roughness;
    #: ``mirror_roughness``)), in [0, 1]: 1 for the sampler's "mirror" finish (metallic
    #: >= 0.85, roughness <= 0.08), 0 for dielectrics and for metals rougher than 0.3 (their
    #: reflection is too blurred to carry the dots), smooth in between.
    mirror_metallic: tuple[float, float] = (0.5, 0.9)
    mirror_roughness: tuple[float, float] = (0.08, 0.3)
    #: Probability, at full mirror strength, that a pixel shows the reflection — the virtual
    #: image's depth where the reflected ray meets the table, no depth where it misses —
    #: rather than its own surface (scratches, dust and a little roughness still give some
    #: texture of its own). Multiplied by the strength.
    mirror_follow_prob: float = 0.8
    #: Correlation length of the mirror decisions (wrong depth comes in large patches).
    mirror_blob_px: float = 3.0
    #: Glossiness = 1 - smoothstep(roughness; ``gloss_roughness``), whatever the metallic:
    #: how strongly the highlight and noise rules apply (1 below roughness 0.1, 0 above 0.45).
    gloss_roughness: tuple[float, float] = (0.1, 0.45)
    #: A highlight is a glossy pixel whose colour is near saturation: sRGB luminance above
    #: this. There the IR image saturates too, and the matcher finds nothing.
    highlight_luminance: float = 0.9
    #: Auto-exposure, linear luminance: where the surfaces' median exceeds it, the image is
    #: scaled down to it before the highlight test (a camera exposes a bright scene shorter),
    #: so a blown-out render (a white table under the sun) is not one big highlight. The image
    #: is never scaled up.
    exposure_target_linear: float = 0.5
    #: Highlights are grown by this much (the saturated IR blob is wider than the visible one).
    highlight_grow_px: float = 1.0
    #: Probability that a highlight pixel of full glossiness gives no depth (times the gloss).
    highlight_dropout_prob: float = 0.85
    #: Correlation length of the highlight decisions.
    highlight_blob_px: float = 1.5

    # -- 7. noise ----------------------------------------------------------------------------
    #: Disparity noise (pixels RMS) = rig.subpixel_rms_px · (1 + gloss · (glossy_noise_gain
    #: + curved_noise_gain · min(curvature / curvature_ref_rad_per_px, 1))), curvature being
    #: the change of the normal per IR pixel: the noise is "particularly visible on the
    #: curvature of specular objects" (thesis III.1 failure 4). A shiny sphere 5 cm across at
    #: 0.4 m (0.04 rad/px at 424x240) gets ~3x the matte noise.
    glossy_noise_gain: float = 0.5
    curved_noise_gain: float = 2.0
    curvature_ref_rad_per_px: float = 0.05
    #: Share of the noise variance correlated over ``noise_correlation_px`` (the matching
    #: window averages neighbouring errors); the rest is white. The total RMS is unchanged.
    #: Calibrated on real D435 captures (benchmarks/sensor_calibration.py, docs/sensor/notes.md);
    #: the real camera's long-wavelength ripple is not modelled.
    noise_correlated_fraction: float = 0.8
    noise_correlation_px: float = 4.0
    #: Subpixel grid of the reported disparity, pixels: we take the D4 ASIC's 5 fractional bits
    #: (librealsense's disparity format, 32 · f · B / Z); 0 switches the grid off.
    disparity_step_px: float = 1.0 / 32.0

    # -- 8. speckle removal ------------------------------------------------------------------
    #: Connected regions of disparity (4-neighbours differing by at most
    #: ``speckle_max_diff_px``) smaller than this many IR pixels are removed
    #: (cv2.filterSpeckles), as the D435's own filtering leaves no tiny islands in holes.
    speckle_max_area_px: float = 40.0
    speckle_max_diff_px: float = 1.0

    # -- 6b. transparent surfaces (material class TRANSPARENT: glass, clear plastic) ----------
    #: Fitted to the real ClearGrasp D435 frames (benchmarks/sensor_calibration.py; there the
    #: gap behind the glass was found by fitting the table plane to the ground truth).
    #: Per blob, a transparent pixel gives one of: depth on the glass itself (the dots the glass
    #: reflects), the depth of the surface behind it (``sample["depth_behind"]``: too far), or
    #: none. On the glass first: with probability ``on_glass_prob`` where the normal mirrors the
    #: projector into the left imager — full while the angle between the normal and the bisector
    #: of the directions to the two is below ``on_glass_full_deg``, 0 beyond
    #: ``on_glass_zero_deg`` (smoothstep in between) — and ``on_glass_highlight_prob`` on a
    #: highlight of the colour image (found as for glossy surfaces, rule 6). Both are weak: in
    #: the real frames glass facing the camera and bright glass are no more often correct than
    #: the rest.
    on_glass_prob: float = 0.1
    on_glass_full_deg: float = 3.0
    on_glass_zero_deg: float = 10.0
    on_glass_highlight_prob: float = 0.1
    #: And ``on_glass_rim_prob`` · exp(-d / ``on_glass_rim_m``) along the glass's rim, d being
    #: the distance (metres, at the glass's depth) to its outline (its pixels on the near side of
    #: a depth edge, rule 5; not where it stands on the table): near its outline a wall is seen
    #: obliquely, reflects strongly (Fresnel) and bends the view sharply, so it shows texture at
    #: its own depth (fall-off fitted to the real frames, docs/sensor/notes.md).
    on_glass_rim_prob: float = 0.4
    on_glass_rim_m: float = 0.02
    #: Correlation length of the on-glass decisions (spots large enough to outlive rule 8).
    on_glass_blob_px: float = 3.0
    #: Seen through (where not on the glass): probability ``see_through_prob`` · (1 -
    #: smoothstep(gap; ``see_through_full_gap_m``, ``see_through_zero_gap_m``)), gap = planar
    #: depth behind - depth of the glass, metres. Through a short gap (the foot of a glass on the
    #: table) both imagers see nearly the same refracted image of the surface behind; through a
    #: long one their images differ and no window matches (gaps fitted to the real frames,
    #: docs/sensor/notes.md). Nothing behind (the world): no depth.
    see_through_prob: float = 1.0
    see_through_full_gap_m: float = 0.04
    see_through_zero_gap_m: float = 0.18
    #: Correlation length of the see-through decisions (the real frames' regions are large).
    see_through_blob_px: float = 6.0
    #: Refraction, cheaply: the point seen through lies ``refraction_shift_px`` · (1 - 1/ior) ·
    #: |n_xy| IR pixels from the pixel, against the image-plane component n_xy of the glass's
    #: normal (a ray bends into the glass), and its depth is ``depth_behind`` there (never
    #: nearer than the glass). ``default_ior`` for a transparent material without an ``ior``.
    refraction_shift_px: float = 4.0
    default_ior: float = 1.5
    #: Disparity noise of a see-through pixel is (1 + ``see_through_noise_gain``) times a matte
    #: surface's (``rig.subpixel_rms_px``): the matcher sees the surface behind, not the glass's
    #: curvature.
    see_through_noise_gain: float = 0.0

    def __post_init__(self) -> None:
        for name, value in asdict(self).items():
            if name.endswith("_prob") and not 0.0 <= value <= 1.0:
                raise ValueError(f"RulesParams.{name} must be in [0, 1], got {value}")
            if (name.endswith("_px") or name.endswith("_m")) and not value >= 0.0:
                raise ValueError(f"RulesParams.{name} must be >= 0, got {value}")
            if isinstance(value, tuple) and not value[0] < value[1]:
                raise ValueError(f"RulesParams.{name} must be (low, high) with low < high, got {value}")
        if not 0.0 <= self.grazing_start_deg < self.grazing_full_deg <= 90.0:
            raise ValueError("RulesParams: need 0 <= grazing_start_deg < grazing_full_deg <= 90")
        if not 0.0 <= self.noise_correlated_fraction <= 1.0:
            raise ValueError("RulesParams.noise_correlated_fraction must be in [0, 1]")
        if not 0.0 <= self.on_glass_full_deg < self.on_glass_zero_deg <= 90.0:
            raise ValueError("RulesParams: need 0 <= on_glass_full_deg < on_glass_zero_deg <= 90")
        if not self.see_through_full_gap_m < self.see_through_zero_gap_m:
            raise ValueError("RulesParams: need see_through_full_gap_m < see_through_zero_gap_m")
        if not self.default_ior >= 1.0 or not self.see_through_noise_gain >= 0.0:
            raise ValueError("RulesParams: need default_ior >= 1 and see_through_noise_gain >= 0")


# --------------------------------------------------------------------------------------------
# helpers

_NB = dict(cache=True, nogil=True, error_model="numpy", boundscheck=False)


def _smoothstep(x, lo: float, hi: float):
    t = np.clip((np.asarray(x, dtype=np.float32) - lo) / (hi - lo), 0.0, 1.0)
    return t * t * (3.0 - 2.0 * t)


def mirror_strength(metallic, roughness, params: RulesParams = RulesParams()):
    """How mirror-like a material is, in [0, 1]: smoothstep(metallic; params.mirror_metallic)
    · (1 - smoothstep(roughness; params.mirror_roughness))."""
    return _smoothstep(metallic, *params.mirror_metallic) * (1.0 - _smoothstep(roughness, *params.mirror_roughness))


def glossiness(roughness, params: RulesParams = RulesParams()):
    """How glossy a material is, in [0, 1]: 1 - smoothstep(roughness; params.gloss_roughness)."""
    return 1.0 - _smoothstep(roughness, *params.gloss_roughness)


class _Fields:
    """Unit-variance random fields with a Gaussian correlation of ``sigma`` IR pixels, one per
    effect, drawn from one generator in a fixed order. A smooth field is blurred uniform noise
    (over the ≥ 8 pixels a blur of sigma ≥ 0.8 px averages it is Gaussian to within a few
    per cent, and uniform numbers cost a quarter of normal ones); a white one is normal."""

    def __init__(self, rng: np.random.Generator, shape, colour_per_ir_px: float):
        self.rng, self.shape, self.scale = rng, shape, colour_per_ir_px

    def normal(self, sigma_ir_px: float) -> np.ndarray:
        sigma = sigma_ir_px * self.scale
        if sigma < 0.8:
            return self.rng.standard_normal(self.shape, dtype=np.float32)
        g = self.rng.random(self.shape, dtype=np.float32)
        k = cv2.getGaussianKernel(2 * int(math.ceil(3.0 * sigma)) + 1, sigma, cv2.CV_32F)
        g = cv2.sepFilter2D(g, cv2.CV_32F, k, k, delta=-0.5, borderType=cv2.BORDER_REFLECT)
        # the kernel sums to 1, so delta removes the mean 0.5; a uniform's variance is 1/12
        g *= np.float32(math.sqrt(12.0) / np.sum(k.astype(np.float64) ** 2))
        return g


def _draw(field: np.ndarray, p, where: np.ndarray) -> np.ndarray:
    """bool (H, W): pixels in ``where`` whose field lies below its p-quantile (Φ(field) < p).
    ``p`` is a number or a (H, W) map."""
    out = np.zeros(field.shape, dtype=bool)
    idx = np.flatnonzero(where)
    if idx.size:
        pv = np.asarray(p, dtype=np.float64)
        thr = ndtri(np.clip(pv.ravel()[idx], 0.0, 1.0)) if pv.ndim else ndtri(min(max(float(pv), 0.0), 1.0))
        out.ravel()[idx] = field.ravel()[idx] < thr
    return out


@nb.njit(**_NB)
def _prepare(depth, normals, fx, fy, cx, cy, ox, oy, oz, fb, cos_start, cos_full, p_max):
    """(disparity px, grazing-dropout probability) per pixel; 0 where there is no surface. The
    angle is between the normal and the ray to the left imager at (ox, oy, oz)."""
    h, w = depth.shape
    disp = np.zeros((h, w), np.float32)
    prob = np.zeros((h, w), np.float32)
    for v in range(h):
        for u in range(w):
            z = depth[v, u]
            if z <= 0.0:
                continue
            disp[v, u] = fb / z
            tx = ox - (u - cx) / fx * z
            ty = oy - (v - cy) / fy * z
            tz = oz - z
            c = (normals[v, u, 0] * tx + normals[v, u, 1] * ty + normals[v, u, 2] * tz) / np.sqrt(tx * tx + ty * ty + tz * tz)
            # smoothstep in angle, from cos_start (start angle) down to cos_full
            if c >= cos_start:
                continue
            a = np.arccos(min(max(c, -1.0), 1.0))
            a0 = np.arccos(cos_start)
            a1 = np.arccos(cos_full)
            t = min((a - a0) / (a1 - a0), 1.0)
            prob[v, u] = p_max * t * t * (3.0 - 2.0 * t)
    return disp, prob


def _edges(disp: np.ndarray, jump) -> tuple[np.ndarray, np.ndarray]:
    """(fg, bg): pixels on the near / far side of a depth edge between 4-neighbours, whose
    disparities differ by more than ``jump``. A surface pixel next to one without depth is a
    near side; the empty one is not marked."""
    fg = np.zeros(disp.shape, bool)
    bg = np.zeros(disp.shape, bool)
    for first, second in (((slice(None, -1), slice(None)), (slice(1, None), slice(None))),   # vertical pairs
                          ((slice(None), slice(None, -1)), (slice(None), slice(1, None)))):  # horizontal pairs
        a, b = disp[first], disp[second]
        a_empty, b_empty = a <= 0.0, b <= 0.0
        both = ~a_empty & ~b_empty
        a_near = both & (a - b > jump)
        b_near = both & ~a_near & (b - a > jump)
        fg[first] |= (~a_empty & b_empty) | a_near
        fg[second] |= (a_empty & ~b_empty) | b_near
        bg[first] |= b_near
        bg[second] |= a_near
    return fg, bg


@nb.njit(**_NB)
def _curvature(normals, ids, edge, gloss):
    """Change of the normal per colour pixel (radians, central differences) where gloss > 0;
    a difference across an edge or an instance change is left out."""
    h, w = ids.shape
    out = np.zeros((h, w), np.float32)
    for v in range(h):
        for u in range(w):
            if gloss[v, u] <= 0.0 or edge[v, u]:
                continue
            acc = 0.0
            if 0 < u < w - 1 and ids[v, u - 1] == ids[v, u + 1] and not edge[v, u - 1] and not edge[v, u + 1]:
                s = 0.0
                for c in range(3):
                    d = normals[v, u + 1, c] - normals[v, u - 1, c]
                    s += d * d
                acc += 0.25 * s
            if 0 < v < h - 1 and ids[v - 1, u] == ids[v + 1, u] and not edge[v - 1, u] and not edge[v + 1, u]:
                s = 0.0
                for c in range(3):
                    d = normals[v + 1, u, c] - normals[v - 1, u, c]
                    s += d * d
                acc += 0.25 * s
            out[v, u] = np.sqrt(acc)
    return out


@nb.njit(**_NB)
def _measure(z, valid, sigma, white, corr, wa, wb, fb, step, d_max, unit, z_min, z_max, out, fixed, out_of_range):
    """Disparity noise, the ASIC's subpixel grid, range limits and the depth unit. Writes depth
    (metres) into ``out``, 16x fixed-point disparity into ``fixed`` (for speckle removal)."""
    h, w = z.shape
    for v in range(h):
        for u in range(w):
            out[v, u] = 0.0
            fixed[v, u] = 0
            if not valid[v, u]:
                continue
            if z[v, u] > z_max:  # beyond the projector's reach: no dots, whatever the noise
                out_of_range[v, u] = True
                continue
            d = fb / z[v, u] + sigma[v, u] * (wa * white[v, u] + wb * corr[v, u])
            if step > 0.0:
                d = np.floor(d / step + 0.5) * step
            if d <= 0.0 or d > d_max:
                out_of_range[v, u] = True
                continue
            zz = np.floor(fb / d / unit + 0.5) * unit
            if zz < z_min or zz > z_max:
                out_of_range[v, u] = True
                continue
            out[v, u] = zz
            fixed[v, u] = min(int(np.floor(16.0 * d + 0.5)), 32767)


def _distance(mask: np.ndarray) -> np.ndarray:
    """Euclidean distance (pixels, float32) to the nearest True pixel; inf without any."""
    if not mask.any():
        return np.full(mask.shape, np.inf, np.float32)
    return cv2.distanceTransform((~mask).astype(np.uint8), cv2.DIST_L2, cv2.DIST_MASK_5)


def _disc(radius_px: float) -> np.ndarray:
    r = max(int(math.ceil(radius_px)), 1)
    return cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (2 * r + 1, 2 * r + 1))


def material_tables(scene: dict | None):
    """(metallic, roughness) per mask id, float32 (256,): id 0 is the table."""
    metallic = np.full(256, _MATTE["metallic"], np.float32)
    roughness = np.full(256, _MATTE["roughness"], np.float32)
    if not scene:
        return metallic, roughness
    table = (scene.get("table") or {}).get("material")
    if table:
        metallic[0], roughness[0] = table["metallic"], table["roughness"]
    for obj in scene.get("objects", ()):
        i = int(obj["pass_index"])
        if 0 < i < 256:
            metallic[i], roughness[i] = obj["material"]["metallic"], obj["material"]["roughness"]
    return metallic, roughness


def _table_plane(sample: dict):
    """(normal (3,), offset c, world_to_camera 4x4, table dict) of the table top n·X = c in
    the colour camera frame, or None when the sample does not say where the table is."""
    scene = sample.get("scene") or {}
    cam = sample.get("camera") or {}
    if "table" not in scene or "world_to_camera" not in cam:
        return None
    m = np.asarray(cam["world_to_camera"], dtype=np.float64)
    r, t = m[:3, :3], m[:3, 3]
    n = r[:, 2]  # world z in the camera frame
    c = float(scene["table"]["z"]) + float(n @ t)
    return n, c, m, scene["table"]


def virtual_depth(z, rays, normals, plane) -> np.ndarray:
    """Depth of the virtual image a mirror shows, 0 where the reflected ray misses the table.

    ``z`` (N,) planar depth of the mirror points, ``rays`` (N, 3) their pixels' rays (z = 1),
    ``normals`` (N, 3) (camera frame), ``plane`` from :func:`_table_plane`. The view ray is
    reflected about the normal and meets the table top at Q; the virtual point lies on the
    original ray at the length of the folded path, so its depth is Z · (|P| + |Q - P|) / |P|."""
    n_p, c, m, tab = plane
    p = rays * z[:, None]
    dist = np.linalg.norm(p, axis=1)
    view = p / dist[:, None]
    nrm = normals / np.maximum(np.linalg.norm(normals, axis=1, keepdims=True), 1e-12)
    refl = view - 2.0 * np.sum(view * nrm, axis=1, keepdims=True) * nrm
    denom = refl @ n_p
    with np.errstate(divide="ignore", invalid="ignore"):
        t = (c - p @ n_p) / denom
    hit = (denom < -1e-9) & (t > 1e-4)  # going down onto the top, in front of the point
    t = np.where(hit, t, 0.0)
    q = p + refl * t[:, None]
    # inside the table's rectangle (world x, y turned by -rotation_deg about z)?
    qw = (q - m[:3, 3]) @ m[:3, :3]  # R^T (q - t), row by row
    a = math.radians(float(tab.get("rotation_deg", 0.0)))
    lx = math.cos(a) * qw[:, 0] + math.sin(a) * qw[:, 1]
    ly = -math.sin(a) * qw[:, 0] + math.cos(a) * qw[:, 1]
    sx, sy = tab.get("size_m", (math.inf, math.inf))
    hit &= (np.abs(lx) <= sx / 2.0) & (np.abs(ly) <= sy / 2.0)
    return np.where(hit, z * (dist + t) / dist, 0.0)


def ior_table(scene: dict | None, default: float) -> np.ndarray:
    """Index of refraction per mask id, float32 (256,): a material's ``ior``, else ``default``."""
    ior = np.full(256, default, np.float32)
    for obj in (scene or {}).get("objects", ()):
        i = int(obj["pass_index"])
        if 0 < i < 256 and "ior" in obj["material"]:
            ior[i] = obj["material"]["ior"]
    return ior


def _transparent_pixels(sample: dict, surface: np.ndarray) -> np.ndarray:
    """bool (H, W): surface pixels of class TRANSPARENT; none without ``material_class``."""
    classes = sample.get("material_class")
    if classes is None:
        return np.zeros(surface.shape, bool)
    classes = np.asarray(classes)
    if classes.shape != surface.shape:
        raise ValueError(f"sample material_class must be {surface.shape}, got {classes.shape}")
    return surface & (classes == TRANSPARENT)


def _glass_step(where, outline, sample, depth, normals, ids, highlight, f_glass, f_see, k, s, rig, params, scene):
    """Rule 6b on the pixels ``where`` (bool (H, W)); ``outline`` (bool (H, W)) is the glass's
    silhouette, from which the rim is measured; ``k`` the colour intrinsics, ``s`` colour pixels
    per IR pixel. Returns (on_glass, see_through), bool (H, W), and the depth seen through,
    float32 (H, W) metres (0 elsewhere)."""
    h, w = depth.shape
    idx = np.flatnonzero(where)
    v, u = np.divmod(idx, w)
    z = depth.ravel()[idx].astype(np.float64)
    p = np.stack([(u - k.cx) / k.fx * z, (v - k.cy) / k.fy * z, z], axis=1)
    n = normals.reshape(-1, 3)[idx].astype(np.float64)
    n /= np.maximum(np.linalg.norm(n, axis=1, keepdims=True), 1e-12)

    def towards(origin):
        d = np.asarray(origin, dtype=np.float64) - p
        return d / np.maximum(np.linalg.norm(d, axis=1, keepdims=True), 1e-12)

    # on the glass: the normal bisects the directions to the projector and the left imager
    half = towards(rig.projector_in_color_m) + towards(rig.left_ir_in_color_m)
    half /= np.maximum(np.linalg.norm(half, axis=1, keepdims=True), 1e-12)
    angle = np.degrees(np.arccos(np.clip(np.sum(n * half, axis=1), -1.0, 1.0)))
    facing = 1.0 - _smoothstep(angle, params.on_glass_full_deg, params.on_glass_zero_deg)
    rim = np.exp(-_distance(outline).ravel()[idx] * z / (k.fx * max(params.on_glass_rim_m, 1e-9)))
    p_glass = np.zeros((h, w), np.float32)
    p_glass.ravel()[idx] = np.maximum(np.maximum(params.on_glass_prob * facing, params.on_glass_rim_prob * rim),
                                      params.on_glass_highlight_prob * highlight.ravel()[idx])
    on_glass = _draw(f_glass, p_glass, where & (p_glass > 0))

    # seen through, a refraction's shift off the pixel, never nearer than the glass
    behind = sample.get("depth_behind")
    behind = depth if behind is None else np.asarray(behind, dtype=np.float32)
    if behind.shape != depth.shape:
        raise ValueError(f"sample depth_behind must be {depth.shape}, got {behind.shape}")
    ior = ior_table(scene, params.default_ior)[ids.ravel()[idx]].astype(np.float64)
    shift = params.refraction_shift_px * s * (1.0 - 1.0 / ior)
    us = np.clip(np.rint(u - shift * n[:, 0]), 0, w - 1).astype(np.intp)
    vs = np.clip(np.rint(v - shift * n[:, 1]), 0, h - 1).astype(np.intp)
    zb = behind[vs, us].astype(np.float64)
    zb = np.where(zb >= z, zb, behind.ravel()[idx])
    gap = np.where(zb > 0, zb - z, np.inf)
    p_see = np.zeros((h, w), np.float32)
    p_see.ravel()[idx] = params.see_through_prob * (1.0 - _smoothstep(
        gap, params.see_through_full_gap_m, params.see_through_zero_gap_m))
    see_through = _draw(f_see, p_see, where & ~on_glass & (p_see > 0))
    z_see = np.zeros((h, w), np.float32)
    z_see.ravel()[idx] = zb
    z_see[~see_through] = 0.0
    return on_glass, see_through, z_see


def _rng_for(sample: dict, seed) -> np.random.Generator:
    if seed is not None:
        return np.random.default_rng([int(seed), RULES_STREAM])
    scene = sample.get("scene") or {}
    if "seed" not in scene or "index" not in scene:
        raise ValueError("simulate_rules: the sample has no scene seed and index; pass seed=")
    return np.random.default_rng([int(scene["seed"]), int(scene["index"]), RULES_STREAM])


# --------------------------------------------------------------------------------------------
# the model


def simulate_rules(sample: dict, rig: D435Rig = D435Rig(), params: RulesParams = RulesParams(),
                   seed: int | None = None) -> np.ndarray:
    """Raw D435 depth for a rendered sample, by rules (module docstring; docs/sensor/notes.md).

    Args:
        sample: :func:`specdepth.scene.sample.read_sample`'s dict. Needed: ``depth`` (float32
            (H, W) metres, 0 = background), ``normals`` (float32 (H, W, 3), OpenCV camera frame,
            towards the camera), ``camera`` (``intrinsics``; ``world_to_camera`` for the table
            plane). Optional: ``mask`` (uint8 ids, 0 = table), ``color`` (uint8 RGB, for
            highlights), ``scene`` (materials, table, camera preset; seed and index, which are
            needed unless ``seed`` is given), ``material_class`` (uint8 (H, W),
            :mod:`specdepth.truth`; absent = nothing transparent) and
            ``depth_behind`` (float32 (H, W) metres, the first opaque surface behind glass;
            absent = ``depth``).
        rig: the camera's geometry and matcher limits.
        params: the rules' parameters.
        seed: replaces the scene's (seed, index) as the source of randomness.

    Returns:
        float32 (H, W) planar depth in the colour camera frame, metres, 0 = no depth, on the
        ``rig.depth_unit_m`` grid, never closer than ``rig.min_range_m(ir)``. The same sample
        and seed give the same bytes; draws come from ``numpy.random.default_rng([scene seed,
        scene index, RULES_STREAM])`` (or ``[seed, RULES_STREAM]``).
    """
    return simulate_rules_layers(sample, rig, params, seed)[0]


def simulate_rules_layers(sample: dict, rig: D435Rig = D435Rig(), params: RulesParams = RulesParams(),
                          seed: int | None = None) -> tuple[np.ndarray, dict]:
    """:func:`simulate_rules` and what each rule did, for tests and viewers: a dict of bool
    (H, W) maps — ``hidden_left``, ``hidden_right`` (seen by the left imager only), ``shadow``
    (unlit) and ``shadow_loss``, ``grazing``, ``edge`` (either side of a depth edge),
    ``edge_hole``, ``fattened``, ``thinned``, ``mirror`` (shows a virtual image),
    ``mirror_miss`` (its reflection misses the table), ``highlight`` and ``highlight_loss``,
    ``transparent`` (class TRANSPARENT), ``on_glass``, ``see_through`` (depth of what lies
    behind) and ``transparent_loss`` (neither), ``out_of_range``, ``speckle`` — float32 (H, W)
    ``edge_distance_px`` (IR pixels), ``mirror_strength``, ``gloss``, ``noise_sigma_px``; and
    ``ir``, the IR intrinsics."""
    depth = np.ascontiguousarray(sample["depth"], dtype=np.float32)
    if depth.ndim != 2:
        raise ValueError(f"sample depth must be (H, W), got {depth.shape}")
    h, w = depth.shape
    normals = np.ascontiguousarray(sample["normals"], dtype=np.float32)
    if normals.shape != (h, w, 3):
        raise ValueError(f"sample normals must be {(h, w, 3)}, got {normals.shape}")
    mask = sample.get("mask")
    mask = np.zeros((h, w), np.uint8) if mask is None else np.asarray(mask)
    scene = sample.get("scene") or {}
    color_k = intrinsics_from_dict(sample["camera"], "sample camera")
    if color_k.shape != (h, w):
        raise ValueError(f"camera intrinsics are {color_k.width}x{color_k.height}, depth is {w}x{h}")
    ir = ir_intrinsics(color_k, (scene.get("camera") or {}).get("preset"))
    s = color_k.fx / ir.fx  # colour pixels per IR pixel
    fb = ir.fx * rig.baseline_m  # disparity x depth, px m
    fields = _Fields(_rng_for(sample, seed), (h, w), s)
    # Every field is drawn, in this order, whatever the scene holds: one effect's randomness
    # does not shift when another effect has nothing to do.
    f_shadow = fields.normal(params.shadow_blob_px)
    f_grazing = fields.normal(params.grazing_blob_px)
    f_hole = fields.normal(params.edge_hole_blob_px)
    f_mix = fields.normal(params.mix_blob_px)
    f_mirror = fields.normal(params.mirror_blob_px)
    f_high = fields.normal(params.highlight_blob_px)
    f_white = fields.normal(0.0)
    f_corr = fields.normal(params.noise_correlation_px)
    f_glass = fields.normal(params.on_glass_blob_px)  # new fields go last: older outputs keep their bytes
    f_see = fields.normal(params.see_through_blob_px)
    layers: dict = {"ir": ir}
    surface = depth > 0

    # 1 + 4: disparity, and the grazing angle to the left imager
    left = np.asarray(rig.left_ir_in_color_m, dtype=np.float64)
    cos_start, cos_full = (math.cos(math.radians(a)) for a in (params.grazing_start_deg, params.grazing_full_deg))
    disp_true, p_graze = _prepare(depth, normals, color_k.fx, color_k.fy, color_k.cx, color_k.cy,
                                  left[0], left[1], left[2], fb, cos_start, cos_full, params.grazing_max_prob)

    # 3. who sees and who lights each point (true geometry)
    tol = dict(rel_tol=params.visibility_rel_tol, abs_tol_m=params.visibility_abs_tol_m)
    seen_left = visible_from(depth, color_k, ir, left, **tol)
    seen_right = visible_from(depth, color_k, ir, rig.right_ir_in_color_m, **tol)
    lit = visible_from(depth, color_k, ir, rig.projector_in_color_m, **tol)
    layers["hidden_left"] = surface & ~seen_left
    layers["hidden_right"] = surface & seen_left & ~seen_right
    layers["shadow"] = surface & ~lit
    layers["shadow_loss"] = shadow_loss = _draw(f_shadow, params.shadow_dropout_prob, layers["shadow"])
    layers["grazing"] = grazing = _draw(f_grazing, p_graze, p_graze > 0)

    # 5. silhouettes: holes, and foreground / background mixing
    fg_edge, bg_edge = _edges(disp_true, np.float32(params.edge_disparity_jump_px))
    edge = fg_edge | bg_edge
    layers["edge"] = edge
    d_fg, d_bg = _distance(fg_edge) / s, _distance(bg_edge) / s  # IR px
    d_edge = np.minimum(d_fg, d_bg)
    layers["edge_distance_px"] = d_edge
    band = params.edge_hole_band_px
    if band > 0 and params.edge_hole_prob > 0:
        p_hole = params.edge_hole_prob * np.clip(2.0 - d_edge / band, 0.0, 1.0)
        edge_hole = _draw(f_hole, p_hole, surface & (p_hole > 0))
    else:
        edge_hole = np.zeros((h, w), bool)
    layers["edge_hole"] = edge_hole
    z = depth.copy()
    big = np.float32(3.0e38)
    z_fg = cv2.erode(np.where(surface, depth, big), _disc(params.fatten_px * s))  # nearest surface around
    # behind the foreground by more than an edge's disparity jump (a smooth slope is no edge)
    jump = np.float32(params.edge_disparity_jump_px)
    behind = ~surface | (fb / np.minimum(z_fg, big) - disp_true > jump)
    fattened = _draw(f_mix, params.fatten_prob, (d_fg <= params.fatten_px) & behind & ~fg_edge & (z_fg < big))
    z_bg = cv2.dilate(depth, _disc(params.thin_px * s))  # farthest surface around
    in_front = surface & (disp_true - fb / np.maximum(z_bg, np.float32(1e-6)) > jump)
    thinned = _draw(f_mix, params.thin_prob, (d_bg <= params.thin_px) & in_front & ~bg_edge & ~fattened)
    z[fattened] = z_fg[fattened]
    z[thinned] = z_bg[thinned]
    layers["fattened"], layers["thinned"] = fattened, thinned

    # 6. specular surfaces: mirrors show a virtual image, glossy highlights blind the matcher
    met_lut, rough_lut = material_tables(scene)
    ids = np.where(surface, mask, 0).astype(np.intp)
    if scene.get("mode") == "material":  # its mask is 255 on the one object (pass_index 1)
        ids = np.where(ids > 0, 1, 0)
    strength = np.where(surface, mirror_strength(met_lut, rough_lut, params)[ids], 0.0).astype(np.float32)
    gloss = np.where(surface, glossiness(rough_lut, params)[ids], 0.0).astype(np.float32)
    layers["mirror_strength"], layers["gloss"] = strength, gloss
    mirror = _draw(f_mirror, params.mirror_follow_prob * strength, (strength > 0) & ~fattened & ~thinned)
    mirror_miss = np.zeros((h, w), bool)
    if mirror.any():
        plane = _table_plane(sample)
        idx = np.flatnonzero(mirror)
        if plane is None:
            zv = np.zeros(idx.size)
        else:
            v, u = np.divmod(idx, w)
            rays = np.stack([(u - color_k.cx) / color_k.fx, (v - color_k.cy) / color_k.fy, np.ones(idx.size)], axis=1)
            zv = virtual_depth(depth.ravel()[idx].astype(np.float64), rays,
                               normals.reshape(-1, 3)[idx].astype(np.float64), plane)
        z.ravel()[idx] = zv
        mirror_miss.ravel()[idx] = zv <= 0
    layers["mirror"], layers["mirror_miss"] = mirror & ~mirror_miss, mirror_miss
    highlight = np.zeros((h, w), bool)
    color = sample.get("color")
    glossy = gloss > 0
    if color is not None and glossy.any():
        grey = cv2.cvtColor(np.ascontiguousarray(color, dtype=np.uint8), cv2.COLOR_RGB2GRAY)
        hist = np.bincount(grey[surface], minlength=256)
        median = _SRGB_TO_LINEAR[int(np.searchsorted(np.cumsum(hist), (hist.sum() + 1) // 2))]
        gain = min(1.0, params.exposure_target_linear / max(float(median), 1e-6))
        threshold = float(srgb_to_linear(np.float64(params.highlight_luminance))) / gain
        highlight = _SRGB_TO_LINEAR[grey] > threshold
        grow = int(round(params.highlight_grow_px * s))
        if grow > 0 and highlight.any():
            highlight = cv2.dilate(highlight.astype(np.uint8), _disc(grow)).astype(bool)
        highlight &= glossy
    layers["highlight"] = highlight
    # 6b. transparent surfaces follow their own rule, highlights included
    transparent = _transparent_pixels(sample, surface)
    high_loss = _draw(f_high, params.highlight_dropout_prob * gloss, highlight & ~transparent)
    layers["highlight_loss"] = high_loss
    glass = transparent & ~fattened & ~thinned & ~mirror
    on_glass, see_through = np.zeros((h, w), bool), np.zeros((h, w), bool)
    if glass.any():
        on_glass, see_through, z_see = _glass_step(glass, transparent & fg_edge, sample, depth, normals, ids,
                                                   highlight, f_glass, f_see, color_k, s, rig, params, scene)
        z[see_through] = z_see[see_through]
    glass_loss = glass & ~on_glass & ~see_through
    layers.update(transparent=transparent, on_glass=on_glass, see_through=see_through, transparent_loss=glass_loss)

    # 7. disparity noise (larger on curved shiny surfaces), range, subpixel and depth grids
    sigma = np.full((h, w), rig.subpixel_rms_px, np.float32)
    if glossy.any():
        bend = np.minimum(_curvature(normals, ids, edge, gloss) * np.float32(s) / params.curvature_ref_rad_per_px, 1.0)
        sigma *= 1.0 + gloss * (params.glossy_noise_gain + params.curved_noise_gain * bend)
    sigma[see_through] = np.float32(rig.subpixel_rms_px * (1.0 + params.see_through_noise_gain))
    layers["noise_sigma_px"] = sigma
    # a pixel's own point must be seen by both imagers; a pixel fattened over empty background
    # has no point of its own and shows the foreground
    valid = np.where(surface, seen_left & seen_right, fattened)
    valid &= (z > 0) & ~shadow_loss & ~grazing & ~edge_hole & ~high_loss & ~glass_loss
    a = params.noise_correlated_fraction
    out = np.empty((h, w), np.float32)
    fixed = np.empty((h, w), np.int16)
    out_of_range = np.zeros((h, w), bool)
    _measure(z, valid, sigma, f_white, f_corr, math.sqrt(1.0 - a), math.sqrt(a), fb,
             float(params.disparity_step_px), float(rig.disparity_search_px - 1), rig.depth_unit_m,
             rig.min_range_m(ir), rig.max_range_m, out, fixed, out_of_range)
    layers["out_of_range"] = out_of_range

    # 8. speckle removal on the 1/16 px fixed-point disparity (OpenCV's matchers' format)
    area = int(round(params.speckle_max_area_px * s * s))
    speckle = np.zeros((h, w), bool)
    if area > 0:
        before = fixed > 0
        fixed, _ = cv2.filterSpeckles(fixed, 0, area, int(round(16.0 * params.speckle_max_diff_px)))
        speckle = before & (fixed == 0)
        out[speckle] = 0.0
    layers["speckle"] = speckle
    return out, layers
