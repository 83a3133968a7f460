"""Cycles settings and pass I/O shared by the colour render (:mod:`~specdepth.scene.blender.render`)
and the IR render (:mod:`~specdepth.scene.blender.ir`): CPU threads, seeds, the compositor that
writes the render layer's passes to a float32 EXR, and reading them back.

Every setting that decides a render's bytes is set here or by the caller, never left to the
scene's defaults, so that the same description renders the same in any process.
"""

from __future__ import annotations

from pathlib import Path

import bpy
import numpy as np

from specdepth.io.exr import read_exr

#: CPU threads of every render (fixed, so that a render does not depend on the machine).
THREADS = 2
#: Depth-pass values at or beyond this are background (Cycles writes a huge value there).
BACKGROUND_DEPTH_M = 1e5

#: Render-layer socket -> the view layer's switch for that pass.
_PASS_SWITCHES = {"Image": "use_pass_combined", "Depth": "use_pass_z", "Normal": "use_pass_normal",
                  "Object Index": "use_pass_object_index"}


def cycles_seed(description: dict) -> int:
    """Cycles' noise seed from (seed, index), so the same description renders the same."""
    return int((description["seed"] * 1_000_003 + description["index"] * 7919) % (2**31 - 1))


def configure_cycles(scene, samples: int, out_dir: Path, file_name: str, passes, *, light_tree: bool,
                     denoise: bool = False) -> None:
    """Cycles on the CPU with ``THREADS`` threads, ``samples`` per pixel (no adaptive sampling),
    no animated seed, no persistent data, an opaque film; the view layer renders exactly the
    sockets of ``passes`` and the compositor writes them to EXR (:func:`passes_to_exr`).
    ``denoise``: OpenImageDenoise on colour, albedo and normal with the FAST prefilter (the
    guides denoised together with the colour). The seed is the caller's to set."""
    scene.render.engine = "CYCLES"
    c = scene.cycles
    c.device = "CPU"
    c.samples = int(samples)
    c.use_adaptive_sampling = False
    c.use_light_tree = light_tree
    c.use_denoising = bool(denoise)
    if denoise:
        c.denoiser = "OPENIMAGEDENOISE"
        c.denoising_input_passes = "RGB_ALBEDO_NORMAL"
        c.denoising_prefilter = "FAST"
    c.use_animated_seed = False
    scene.render.threads_mode = "FIXED"
    scene.render.threads = THREADS
    scene.render.use_persistent_data = False
    scene.render.film_transparent = False
    vl = scene.view_layers[0]
    sockets = {socket for _, socket, _ in passes}
    for socket, switch in _PASS_SWITCHES.items():
        setattr(vl, switch, socket in sockets)
    passes_to_exr(scene, out_dir, file_name, passes)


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


def render_exr(out_dir: Path, what: str) -> dict[str, np.ndarray]:
    """Render the scene (its compositor writing into ``out_dir``, :func:`passes_to_exr`) and
    read the EXR back: {channel name: (H, W) array}. EXRs of an earlier render there are
    removed first; ``what`` names the render in the error when Blender writes none."""
    out_dir = Path(out_dir)
    for f in out_dir.glob("*.exr"):
        f.unlink()
    bpy.ops.render.render(write_still=False)
    files = sorted(out_dir.glob("*.exr"))
    if not files:
        raise RuntimeError(f"Blender wrote no {what} EXR into {out_dir}")
    return read_exr(files[0])


def pass_channels(channels: dict, layer: str, suffixes) -> list[np.ndarray]:
    """The channels ``<layer>.<suffix>`` of a pass EXR (:func:`render_exr`), one per suffix."""
    out = []
    for s in suffixes:
        hits = [k for k in channels if k.endswith(f"{layer}.{s}")]
        if not hits:
            raise RuntimeError(f"pass {layer}.{s} missing from the EXR (channels: {sorted(channels)})")
        out.append(channels[hits[0]])
    return out


def depth_from_pass(z: np.ndarray) -> np.ndarray:
    """Cycles' depth pass -> float32 planar depth in metres, 0 = background (not finite, not
    positive, or at least ``BACKGROUND_DEPTH_M``)."""
    z = np.asarray(z)
    return np.where(np.isfinite(z) & (z > 0) & (z < BACKGROUND_DEPTH_M), z, 0).astype(np.float32)
