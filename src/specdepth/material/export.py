"""Writers for an estimated material: ``material.json``, a glTF 2.0 material snippet, a Wavefront ``.mtl``.

``material.json``::

    {"base_color": {"linear_rgb": [r, g, b], "srgb_hex": "#rrggbb", "srgb": [r, g, b]},
     "roughness": 0.31, "metallic": 0.0, "metallic_estimated": true,
     "model": "material-resnet18-6ch-4out", "outputs": {...raw network outputs...},
     "inputs": {"image", "mask": {"source": "file" | "depth" | "grabcut", "pixels"}}, "shape_class": "cube"}

All values in [0, 1]; linear RGB is the Principled BSDF / glTF ``baseColorFactor`` space, sRGB
what a colour picker shows. A 4-output network (thesis' second experiment) does not estimate
metallic: it is written as 0 with ``"metallic_estimated": false``. ``material.gltf``: a valid glTF
2.0 asset holding one ``pbrMetallicRoughness`` material (no meshes). ``material.mtl``: Wavefront
MTL with ``Kd`` (linear base colour), the PBR extension's ``Pr`` (roughness) and ``Pm``
(metallic), and a Phong approximation (``Ns``, ``Ks``) for older readers.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from specdepth.colorspace import linear_to_srgb, linear_to_srgb8


def srgb_hex(linear_rgb) -> str:
    """'#rrggbb' of a linear RGB colour in [0, 1].

    >>> srgb_hex([1.0, 0.2159, 0.0])
    '#ff8000'
    """
    return "#" + "".join(f"{int(v):02x}" for v in linear_to_srgb8(linear_rgb))


def material_record(values: dict[str, float], model: str, extra: dict | None = None) -> dict:
    """The material.json content from network outputs ``values`` ({"roughness", "r", "g", "b"[, "metallic"]})."""
    rgb = [round(float(values[c]), 6) for c in ("r", "g", "b")]
    srgb = [round(float(v), 6) for v in linear_to_srgb(np.asarray(rgb))]
    record = {"base_color": {"linear_rgb": rgb, "srgb_hex": srgb_hex(rgb), "srgb": srgb},
              "roughness": round(float(values["roughness"]), 6),
              "metallic": round(float(values.get("metallic", 0.0)), 6),
              "metallic_estimated": "metallic" in values,
              "model": model, "outputs": {k: round(float(v), 6) for k, v in values.items()}}
    return record | (extra or {})


def gltf_material(record: dict, name: str = "estimated_material") -> dict:
    """A glTF 2.0 document with the one material of ``record`` (material.json content)."""
    return {"asset": {"version": "2.0", "generator": f"specdepth material ({record.get('model', '')})"},
            "materials": [{"name": name, "pbrMetallicRoughness": {
                "baseColorFactor": [*record["base_color"]["linear_rgb"], 1.0],
                "metallicFactor": record["metallic"], "roughnessFactor": record["roughness"]}}]}


def mtl_text(record: dict, name: str = "estimated_material") -> str:
    """Wavefront .mtl text for ``record`` (see the module docstring)."""
    r, g, b = record["base_color"]["linear_rgb"]
    rough, metal = record["roughness"], record["metallic"]
    shininess = round(max(1.0, 1000.0 * (1.0 - rough) ** 4), 3)  # Phong exponent: smooth -> sharp highlight
    ks = [round(metal * c + (1 - metal) * 0.04, 6) for c in (r, g, b)]
    kd = [round(c * (1 - metal), 6) for c in (r, g, b)]
    return (f"# specdepth material estimate ({record.get('model', '')}); colours linear RGB\n"
            f"newmtl {name}\n"
            f"Kd {kd[0]:.6f} {kd[1]:.6f} {kd[2]:.6f}\n"
            f"Ks {ks[0]:.6f} {ks[1]:.6f} {ks[2]:.6f}\n"
            f"Ns {shininess}\n"
            "illum 2\n"
            f"Pr {rough:.6f}\n"
            f"Pm {metal:.6f}\n")


def write_outputs(outdir: str | Path, record: dict, name: str = "estimated_material") -> list[Path]:
    """Write material.json, material.gltf and material.mtl into ``outdir`` (atomically); return the paths."""
    from specdepth.io.atomic import atomic_write
    from specdepth.io.jsonfile import write_json

    outdir = Path(outdir)
    paths = [outdir / "material.json", outdir / "material.gltf", outdir / "material.mtl"]
    write_json(paths[0], record)
    write_json(paths[1], gltf_material(record, name))
    with atomic_write(paths[2]) as tmp:
        tmp.write_text(mtl_text(record, name))
    return paths
