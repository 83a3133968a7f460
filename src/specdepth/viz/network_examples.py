"""A sheet of example predictions of the normal/boundary networks, one sample a row:
colour | true normals | predicted normals | angle error (degrees, with a colour bar) |
true boundaries | predicted boundary probability."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from specdepth.metrics.normals import normal_angle_map
from specdepth.io.normals import normals_to_rgb
from specdepth.viz.figures import plt, save_figure, side_colorbar

#: the angle-error panel's colour scale, degrees (the thesis's bins end at 30; 45 shows what is worse)
ERROR_RANGE_DEG = (0.0, 45.0)


@dataclass
class ExampleRow:
    """One sample's maps: ``color`` uint8 (H, W, 3); normals float (H, W, 3) unit vectors
    (``true_normals`` may be None); boundaries float (H, W) in [0, 1] (either may be None)."""

    name: str
    color: np.ndarray
    true_normals: np.ndarray | None
    pred_normals: np.ndarray | None
    true_boundary: np.ndarray | None
    pred_boundary: np.ndarray | None


def network_examples_figure(path: str | Path, rows: list[ExampleRow], title: str | None = None,
                            panel_width_in: float = 2.0) -> list[float]:
    """Write the sheet as a PNG (atomically); returns each row's mean angle error in degrees
    (NaN where the row has no normals to compare)."""
    if not rows:
        raise ValueError("network_examples_figure needs at least one row")
    columns = ["colour", "true normals", "predicted normals", "angle error", "true boundaries",
               "predicted boundary p"]
    h, w = rows[0].color.shape[:2]
    fig_w = panel_width_in * len(columns) + 0.8
    fig_h = (panel_width_in * h / w + 0.3) * len(rows) + (0.9 if title else 0.2)
    fig, axes = plt.subplots(len(rows), len(columns), figsize=(fig_w, fig_h), squeeze=False,
                             gridspec_kw={"left": 0.01, "right": 0.91, "bottom": 0.01,
                                          "top": 1 - (0.8 if title else 0.2) / fig_h, "wspace": 0.03, "hspace": 0.18})
    means, error_image, prob_image = [], None, None
    for r, row in enumerate(rows):
        angles = (normal_angle_map(row.pred_normals, row.true_normals)
                  if row.pred_normals is not None and row.true_normals is not None else None)
        mean = float(np.nanmean(angles)) if angles is not None and np.isfinite(angles).any() else float("nan")
        means.append(mean)
        panels = [row.color,
                  normals_to_rgb(row.true_normals) if row.true_normals is not None else None,
                  normals_to_rgb(row.pred_normals) if row.pred_normals is not None else None,
                  angles, row.true_boundary, row.pred_boundary]
        for c, (ax, data) in enumerate(zip(axes[r], panels)):
            ax.set_axis_off()
            label = columns[c] if r == 0 else ""
            if c == 0:
                label = f"{row.name}" if r else f"colour — {row.name}"
            if c == 3 and np.isfinite(mean):
                label = (f"{label} ({mean:.1f}° mean)" if label else f"{mean:.1f}° mean")
            ax.set_title(label, fontsize=8)
            if data is None:
                continue
            if c == 3:
                cmap = plt.colormaps["magma"].with_extremes(bad="black")
                error_image = ax.imshow(np.ma.masked_invalid(data), cmap=cmap, vmin=ERROR_RANGE_DEG[0],
                                        vmax=ERROR_RANGE_DEG[1], interpolation="nearest")
            elif c >= 4:
                prob_image = ax.imshow(np.asarray(data, dtype=np.float32), cmap="gray", vmin=0.0, vmax=1.0,
                                       interpolation="nearest")
            else:
                ax.imshow(data, interpolation="nearest")
    if error_image is not None:
        side_colorbar(fig, error_image, "angle error [deg]", [0.925, 0.55, 0.012, 0.35])
    if prob_image is not None:
        side_colorbar(fig, prob_image, "boundary probability", [0.925, 0.08, 0.012, 0.35])
    if title:
        fig.suptitle(title, fontsize=10)
    save_figure(fig, path)
    return means
