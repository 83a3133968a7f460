"""specdepth.material: an object's material from one photo (thesis chapter IV).

Base colour (linear RGB), roughness and metallic of the Principled BSDF / glTF metallic-roughness
model, estimated by one regression network (:mod:`specdepth.nets.material`) from the photo and
the object's mask, with a Blender Cycles preview of the result.

Modules, one job each (only ``preview`` imports Blender; only the network imports torch):

- ``inputs``: the network's input crop (masked / masked + full), shared by training and inference;
- ``mask``: the mask — read from a file, from a depth map (RANSAC table plane), or by GrabCut;
- ``estimate``: photo loading and checks, the shipped weights, :func:`estimate_material`;
- ``metrics``: MSE and per-parameter MAE (thesis IV.3);
- ``shape``: the object's rough shape class from its silhouette, for the preview;
- ``export``: material.json, glTF 2.0 material, Wavefront .mtl;
- ``preview``: Cycles renders of a sphere and the shape class with the material.
"""

from __future__ import annotations

from specdepth.material.estimate import Estimate, default_weights, estimate_material, load_photo
from specdepth.material.mask import check_mask, mask_from_depth, mask_grabcut, read_mask

__all__ = ["Estimate", "check_mask", "default_weights", "estimate_material", "load_photo", "mask_from_depth",
           "mask_grabcut", "read_mask"]
