"""Side-by-side comparison figures: a colour image and depth panels on one colour scale."""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")  # headless: never needs a display
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from specdepth.io.atomic import atomic_write  # noqa: E402
from specdepth.viz.colormap import DEFAULT_CMAP, depth_range  # noqa: E402


def comparison_figure(path: str | Path, color: np.ndarray | None, depths: list[tuple[str, np.ndarray]],
                      title: str | None = None, near_far: tuple[float, float] | None = None,
                      cmap: str = DEFAULT_CMAP, panel_width_in: float = 3.2) -> tuple[float, float]:
    """Write a PNG: ``color`` (uint8 (H, W, 3)) then each (label, depth (H, W) metres) panel,
    all depths on one colour scale with a colour bar in metres; black = no depth.

    Each depth panel's label gets its valid-pixel percentage. Returns the (near, far) range used.
    """
    near, far = near_far or depth_range(*(d for _, d in depths))
    panels = ([("colour", color)] if color is not None else []) + depths
    h, w = depths[0][1].shape
    fig_w = panel_width_in * len(panels) + 0.9
    fig_h = panel_width_in * h / w + (0.75 if title else 0.45)
    fig, axes = plt.subplots(1, len(panels), figsize=(fig_w, fig_h), squeeze=False,
                             gridspec_kw={"left": 0.01, "right": 0.92, "bottom": 0.02, "top": 0.86 if title else 0.9,
                                          "wspace": 0.03})
    image = None
    for ax, (label, data) in zip(axes[0], panels):
        ax.set_axis_off()
        if data.ndim == 3:
            ax.imshow(data)
            ax.set_title(label, fontsize=9)
            continue
        masked = np.ma.masked_where(~(data > 0), data)
        cm = matplotlib.colormaps[cmap].with_extremes(bad="black")
        image = ax.imshow(masked, cmap=cm, vmin=near, vmax=far, interpolation="nearest")
        ax.set_title(f"{label} ({100.0 * np.mean(data > 0):.0f}% valid)", fontsize=9)
    if image is not None:
        side_colorbar(fig, image, "depth [m]", [0.935, 0.1, 0.012, 0.72])
    if title:
        fig.suptitle(title, fontsize=10)
    save_figure(fig, path)
    return near, far


def side_colorbar(fig, image, label: str, rect: list[float]) -> None:
    """A colour bar for ``image`` in a new axes at ``rect`` ([left, bottom, width, height], figure fractions)."""
    cax = fig.add_axes(rect)
    fig.colorbar(image, cax=cax).set_label(label, fontsize=8)
    cax.tick_params(labelsize=7)


def save_figure(fig, path: str | Path, dpi: int = 110) -> None:
    """Save ``fig`` as a PNG under a temporary name, rename it to ``path`` and close it."""
    with atomic_write(path) as tmp:
        fig.savefig(tmp, dpi=dpi, format="png")
    plt.close(fig)
