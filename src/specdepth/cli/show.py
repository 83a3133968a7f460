"""``specdepth show``: a contact sheet of a generated dataset, for looking at it.

One row per sample: colour | depth (colourised on the sample's own range, stated in metres) |
normals ((n + 1) / 2 as RGB) | boundary | mask (instance ids, colourised; 0 = black) |
material class (black table, grey diffuse, orange specular, cyan transparent), and when the
dataset carries the D435 simulation, its raw depth (on the ground truth's range; black = no
depth).
"""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import TYPE_CHECKING

from specdepth.cli.options import at_least, deprecated, deprecated_positional, required
from specdepth.errors import InputError

if TYPE_CHECKING:
    import numpy as np

COLUMNS = ("colour", "depth", "normals", "boundary", "mask", "material class")
#: RGB of each material class (specdepth.truth order: background, diffuse,
#: specular, transparent).
CLASS_RGB = ((0, 0, 0), (150, 150, 150), (255, 140, 0), (0, 220, 255))
PANEL_IN = 1.8


def add_parser(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("show", help="contact sheet of a generated dataset (colour, depth, normals, boundary, mask, material class)",
                       description="Write a PNG with one row per sample of a dataset made by `specdepth generate`: "
                                   "colour, depth (own range per sample), normals, boundaries, instance mask and material class.")
    data = p.add_argument("--data", type=Path, default=None, metavar="DIR", help="dataset folder")
    deprecated_positional(p, data, "DIR")
    count = p.add_argument("--count", type=int, default=16, metavar="N",
                           help="number of samples, lowest indices first (default 16)")
    deprecated(p, count, "--n")
    p.add_argument("--start", type=int, default=0, metavar="I", help="first sample index to show (default 0)")
    p.add_argument("-o", "--output", type=Path, required=True, metavar="PNG", help="PNG file to write")
    p.set_defaults(run=run)


def _mask_rgb(ids: np.ndarray) -> np.ndarray:
    import numpy as np
    from matplotlib import colormaps

    table = (colormaps["tab20"](np.arange(20))[:, :3] * 255 + 0.5).astype(np.uint8)
    rgb = table[(ids.astype(int) - 1) % 20]
    rgb[ids == 0] = 0
    return rgb


def load_panels(folder: Path, raw: bool = False) -> tuple[list[np.ndarray], str]:
    """(the RGB uint8 panels of COLUMNS, plus the raw depth's with ``raw``, depth-range label)
    of one sample folder."""
    import numpy as np

    from specdepth.io import normals_to_rgb
    from specdepth.scene.sample import GROUND_TRUTH, missing_files, read_sample
    from specdepth.viz import colorize_depth, depth_range

    has_raw = raw and not missing_files(folder, ("raw_depth",))
    s = read_sample(folder, GROUND_TRUTH + (("raw_depth",) if has_raw else ()))
    near, far = depth_range(s["depth"])
    panels = [s["color"], colorize_depth(s["depth"], near, far),
              normals_to_rgb(s["normals"]),
              np.repeat(s["boundary"][..., None], 3, axis=2),
              _mask_rgb(s["mask"]),
              np.array(CLASS_RGB, np.uint8)[np.minimum(s["material_class"], len(CLASS_RGB) - 1)]]
    if raw:
        panels.append(colorize_depth(s["raw_depth"] if has_raw else np.zeros_like(s["depth"]), near, far))
    return panels, f"{near:.2f}-{far:.2f} m"


def contact_sheet(dataset: Path, indices: list[int], path: Path) -> None:
    from specdepth.scene.dataset import sample_dir
    from specdepth.scene.sample import missing_files
    from specdepth.viz.figures import plt, save_figure

    raw = any(not missing_files(sample_dir(dataset, i), ("raw_depth",)) for i in indices)
    columns = COLUMNS + (("D435 raw",) if raw else ())
    rows = [(i, *load_panels(sample_dir(dataset, i), raw)) for i in indices]
    h, w = rows[0][1][0].shape[:2]
    cell_h = PANEL_IN * h / w
    fig, axes = plt.subplots(len(rows), len(columns), squeeze=False,
                             figsize=(PANEL_IN * len(columns) + 0.5, cell_h * len(rows) + 0.5 + 0.25 * len(rows)),
                             gridspec_kw={"left": 0.08, "right": 0.99, "bottom": 0.01, "top": 0.99, "wspace": 0.04,
                                          "hspace": 0.25})
    for r, (index, panels, depth_label) in enumerate(rows):
        for c, (ax, name, image) in enumerate(zip(axes[r], columns, panels)):
            ax.imshow(image, interpolation="nearest")
            ax.set_xticks([])
            ax.set_yticks([])
            ax.set_title(f"{name} ({depth_label})" if name == "depth" else name, fontsize=7)
            if c == 0:
                ax.set_ylabel(f"{index:06d}", fontsize=8)
    save_figure(fig, path, dpi=100)


def run(args: argparse.Namespace) -> int:
    from specdepth.cli.console import console, stage
    from specdepth.scene.dataset import present_indices, read_dataset

    required(args, "data", "--data")
    out: Path = args.data
    if not out.is_dir():
        raise InputError(f"{out}: {'not a folder' if out.exists() else 'folder not found'}; pass a dataset folder "
                         "made by specdepth generate")
    at_least(args.count, 1, "--count")
    if args.start < 0:
        raise InputError(f"--start must not be negative, got {args.start}")
    if args.output.suffix.lower() != ".png":
        raise InputError(f"{args.output}: the contact sheet is a PNG; give a path ending in .png")
    if args.output.is_dir():
        raise InputError(f"{args.output}: is a folder; give a PNG file path")
    if not args.output.parent.is_dir():
        raise InputError(f"{args.output.parent}: folder not found for the contact sheet")
    read_dataset(out)  # a broken dataset.json is a one-line error; a missing one is fine
    indices = [i for i in present_indices(out) if i >= args.start][: args.count]
    if not indices:
        raise InputError(f"{out}: no sample folders (000000, 000001, ...){' from index ' + str(args.start) if args.start else ''}")
    with stage(f"contact sheet of {len(indices)} sample(s)"):
        contact_sheet(out, indices, args.output)
    console.print(f"contact sheet: [bold]{args.output}[/bold] (samples {indices[0]:06d} .. {indices[-1]:06d})")
    return 0
